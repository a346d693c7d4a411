"""Per-order tables, asymmetry ratios and the bifurcation exponent, by hand."""

from __future__ import annotations

import numpy as np
import pytest

from savo_gui.analysis.morphometry import (
    bifurcation_exponent,
    bifurcations,
    fit_lognormal,
    gamma_histogram,
    morphometry,
    order_table,
    pooled_order_table,
)
from savo_gui.analysis.strahler import strahler_order
from savo_gui.model.tree import VascularTree


def test_bifurcations_of_the_y_tree_have_the_hand_ratios(y_tree):
    b = bifurcations(y_tree.segments())
    np.testing.assert_array_equal(b.parent_segment, [0, 1])
    np.testing.assert_allclose(b.ratio_large, [2.0 / 1.5, 1.5])
    np.testing.assert_allclose(b.ratio_small, [2.0, 1.5])
    np.testing.assert_array_equal(b.n_daughters, [2, 2])


def test_order_table_of_the_y_tree_matches_the_hand_table(y_tree):
    s = y_tree.segments()
    tab = order_table(s, strahler_order(s), scheme="strahler")
    r1, r2 = tab.row(1), tab.row(2)
    # order 1: S_B (13 mm), S_C (4), S_D (5), all r 1.0; no branch point has an order-1 parent
    assert r1["count"] == 3 and r1["radius_mean_mm"] == pytest.approx(1.0)
    assert r1["length_mean_mm"] == pytest.approx(22 / 3)
    assert r1["length_p25_mm"] == pytest.approx(4.5) and r1["length_p75_mm"] == pytest.approx(9.0)
    assert r1["n_bifurcations"] == 0 and np.isnan(r1["ratio_large_mean"])
    # order 2: S0 (12 mm, r 2.0) and S_A (5 mm, r 1.5); branch points below both
    assert r2["count"] == 2 and r2["radius_mean_mm"] == pytest.approx(1.75)
    assert r2["radius_p25_mm"] == pytest.approx(1.625)
    assert r2["length_mean_mm"] == pytest.approx(8.5)
    assert r2["ratio_large_mean"] == pytest.approx((4 / 3 + 1.5) / 2)
    assert r2["ratio_small_mean"] == pytest.approx((2.0 + 1.5) / 2)
    assert "order" in tab.format()


def test_pooling_two_copies_doubles_counts_and_keeps_means(y_tree):
    s = y_tree.segments()
    o = strahler_order(s)
    one = order_table(s, o)
    two = pooled_order_table([(s, o), (s, o)])
    np.testing.assert_array_equal(two["count"], 2 * one["count"])
    np.testing.assert_allclose(two["radius_mean_mm"], one["radius_mean_mm"])
    np.testing.assert_allclose(two["ratio_small_mean"], one["ratio_small_mean"], equal_nan=True)
    assert two.n_trees == 2


@pytest.mark.parametrize("g", [1.0, 2.0, 3.0, 3.2, 5.0, 12.0])
def test_gamma_is_recovered_for_symmetric_daughters(g):
    x = 2.0 ** (-1.0 / g)  # r_p^g = 2 (x r_p)^g
    got = bifurcation_exponent([2.0], [[2.0 * x, 2.0 * x]])
    assert got[0] == pytest.approx(g, rel=1e-10)


def test_gamma_of_the_y_tree_solves_murrays_law_at_each_branch_point(y_tree):
    g = bifurcations(y_tree.segments()).gamma
    assert g[1] == pytest.approx(np.log(2) / np.log(1.5), rel=1e-12)  # 1.5^g = 1 + 1
    assert 2.0 ** g[0] == pytest.approx(1.5 ** g[0] + 1.0, rel=1e-12)


def test_murrays_law_with_gamma_3_2_holds_at_every_bifurcation_of_a_flow_tree(flow_tree):
    g = morphometry(flow_tree).gamma
    np.testing.assert_allclose(g, 3.2, rtol=1e-10)


def test_no_positive_root_gives_nan():
    g = bifurcation_exponent([1.0, 1.0, 1.0, 0.0], [[1.0, 0.5], [1.2, 0.3], [0.5, 0.0], [1, 1]])
    assert np.all(np.isnan(g))


def test_gamma_at_a_trifurcation_counts_all_three_daughters():
    x = 3.0 ** (-1 / 2.5)
    assert bifurcation_exponent([1.0], [[x, x, x]])[0] == pytest.approx(2.5, rel=1e-10)
    # rows of different length: NaN-padded
    g = bifurcation_exponent([1.0, 1.0], [[x, x, x], [2 ** (-1 / 3), 2 ** (-1 / 3), np.nan]])
    np.testing.assert_allclose(g, [2.5, 3.0], rtol=1e-10)


def test_lognormal_fits_recover_the_parameters_of_a_lognormal_sample():
    rng = np.random.default_rng(5)
    v = rng.lognormal(mean=1.1, sigma=0.4, size=20000)
    v = np.concatenate([v, [np.nan] * 7])
    mle = fit_lognormal(v, method="mle")
    assert mle.mu == pytest.approx(1.1, abs=0.01) and mle.sigma == pytest.approx(0.4, abs=0.01)
    assert mle.n_excluded == 7 and mle.mean == pytest.approx(np.exp(1.1 + 0.08), rel=0.01)
    hist = fit_lognormal(v, method="histogram", bins=60, range_=(0, 15))
    assert hist.mu == pytest.approx(1.1, abs=0.03) and hist.sigma == pytest.approx(0.4, abs=0.03)
    # the fitted curve, drawn as a density of the histogram, integrates to ~1 over the range
    x = np.linspace(0.125, 14.875, 60)
    assert np.sum(hist.density_in_range(x)) * 0.25 == pytest.approx(1.0, abs=0.02)


def test_gamma_histogram_counts_only_finite_values():
    c, e = gamma_histogram([1.0, 1.1, np.nan, 9.9], bins=10, range_=(0, 10))
    assert c.sum() == 3 and c[1] == 2 and c[9] == 1


def test_morphometry_flags_zero_radius_trees_out_of_the_comparison():
    xyz = np.array([[0, 0, 0], [0, 0, 1], [1, 0, 2], [-1, 0, 2]], float)
    t = VascularTree(xyz, [-1, 0, 1, 1], [1.0, 1.0, 0.0, 0.5])
    m = morphometry(t)
    ok, why = m.kept_for_comparison
    assert not ok and "zero radius" in why
    assert any("no positive gamma root" in n for n in m.notes)
