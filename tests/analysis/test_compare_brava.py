"""The comparison with reference trees; on the real BraVa set, the paper's figures."""

from __future__ import annotations

import numpy as np
import pytest

from savo_gui.analysis.compare import ReferenceSet, analyse_reference_set, compare
from savo_gui.analysis.morphometry import morphometry
from savo_gui.io.swc import read_swc


@pytest.fixture(scope="module")
def brava_set(brava_cng) -> ReferenceSet:
    return analyse_reference_set([read_swc(f) for f in sorted(brava_cng.glob("*.swc"))])


def test_reference_filter_drops_zero_radius_and_non_converging_trees(y_tree, cycle_tree):
    zero = y_tree.with_radii(np.where(np.arange(9) == 7, 0.0, y_tree.radius_mm), name="zero")
    ref = analyse_reference_set([y_tree, zero, cycle_tree])
    assert ref.n_read == 3 and [m.tree.name for m in ref.kept] == ["T1"]
    reasons = dict(ref.discarded)
    assert "zero radius" in reasons["zero"] and "did not converge" in reasons["T3"]
    assert ref.order_counts == {2: 1}


def test_comparison_puts_raw_emulated_and_reference_groups_side_by_side(flow_tree, y_tree):
    ref = ReferenceSet.from_analyses([morphometry(y_tree)])
    cmp = compare(flow_tree, ref, rng=0, groups=(2, 5), r_c_mm=0.85)
    labels = list(cmp.tables)
    assert labels[0] == "generated" and "MRI-emulated (R_C 0.85 mm)" in labels[1]
    assert labels[2] == "BraVa 2-order trees" and len(labels) == 3  # no 5-order reference
    # the emulated tree lost node 9 (r 0.83 mm < R_C) and its radii are multiples of R_C
    assert cmp.emulated.tree.n_nodes == flow_tree.n_nodes - 1
    q = cmp.emulated.tree.radius_mm / 0.85
    np.testing.assert_allclose(q, np.round(q))
    assert cmp.reference_fit is None  # two bifurcations are too few to fit
    assert "MDDSO" in cmp.format()
    raw_only = compare(flow_tree, ref, rng=0, emulate=False, groups=(2,))
    assert raw_only.emulated is None and len(raw_only.tables) == 2


def test_brava_gives_mostly_five_order_trees_after_the_papers_filter(brava_set):
    assert brava_set.n_read == 62
    assert len(brava_set.kept) == 52
    assert brava_set.order_counts == {5: 44, 6: 8}
    reasons = [why for _, why in brava_set.discarded]
    assert sum("zero radius" in r for r in reasons) == 8
    assert sum("did not converge" in r for r in reasons) == 2


def test_brava_five_order_table_has_radii_rising_with_order(brava_set):
    tab = brava_set.table(5)
    np.testing.assert_array_equal(tab.orders, [1, 2, 3, 4, 5])
    assert np.all(np.diff(tab["radius_mean_mm"]) > 0)
    assert np.all(tab["radius_p25_mm"] <= tab["radius_mean_mm"])
    assert tab["count"].sum() == sum(m.segments.n for m in brava_set.group(5))
    # lengths fall with order in BraVa (long thin vessels, short segments on the big ones)
    assert tab["length_mean_mm"][0] > tab["length_mean_mm"][-1]


def test_brava_gamma_lognormal_mean_is_near_the_papers_3_2(brava_set):
    fit = brava_set.gamma_fit("kept", "histogram")
    assert 3.0 < fit.mean < 3.5
    assert fit.n + fit.n_excluded == sum(m.bifurcations.n for m in brava_set.kept)
