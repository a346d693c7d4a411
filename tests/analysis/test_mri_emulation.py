"""MRI-resolution emulation: pruning below R_C, rounding down, seeded aliasing."""

from __future__ import annotations

import numpy as np
import pytest

from savo_gui.analysis.mri_emulation import R_C_MM, discretise_radii, emulate_mri, prune_below
from savo_gui.model.tree import VascularTree


def test_default_cutoff_is_the_papers():
    assert R_C_MM == 0.228


def test_radii_round_down_to_multiples_of_r_c():
    r = np.array([0.228, 0.3, 0.456, 0.684, 0.7, 1.5])
    np.testing.assert_allclose(
        discretise_radii(r, 0.228), [0.228, 0.228, 0.456, 0.684, 0.684, 6 * 0.228]
    )


def test_pruning_drops_thin_vessels_with_their_subtrees_and_merges_the_chain(y_tree):
    thin = y_tree.with_radii(np.where(np.arange(9) == 4, 0.2, y_tree.radius_mm))  # S_A thin
    p = prune_below(thin, 0.228)
    assert p.n_nodes == 6  # S_A and its daughters C, D are gone
    s = p.segments()
    assert s.n == 1 and s.length_mm[0] == pytest.approx(12 + 13)


def test_without_aliasing_every_radius_is_floored_and_nothing_thin_remains(flow_tree):
    t = flow_tree.with_radii(flow_tree.radius_mm * 0.3)  # radii 0.45 .. 0.24 mm
    e = emulate_mri(t, 0.228, alias_fraction=0.0, rng=0)
    kept = t.radius_mm >= 0.228
    assert e.n_nodes == int(np.count_nonzero(kept))
    np.testing.assert_allclose(e.radius_mm, np.floor(t.radius_mm[kept] / 0.228) * 0.228)
    assert e.meta["mri_emulation"]["points_dropped"] == 0
    assert np.all(e.radius_mm >= 0.228)


def test_aliasing_adds_one_r_c_to_about_a_fifth_of_radii_reproducibly():
    n = 5001
    xyz = np.c_[np.arange(n, dtype=float), np.zeros(n), np.zeros(n)]
    t = VascularTree(xyz, np.arange(-1, n - 1), np.full(n, 0.5))  # one long chain
    a = emulate_mri(t, 0.228, rng=np.random.default_rng(42))
    b = emulate_mri(t, 0.228, rng=42)
    np.testing.assert_array_equal(a.radius_mm, b.radius_mm)
    widened = np.isclose(a.radius_mm, 3 * 0.228)
    assert np.all(widened | np.isclose(a.radius_mm, 2 * 0.228))
    # binomial(5001, 0.2): mean 1000, sd 28
    assert 900 < np.count_nonzero(widened) < 1100
    assert a.meta["mri_emulation"]["radii_widened"] == np.count_nonzero(widened)
    c = emulate_mri(t, 0.228, rng=43)
    assert not np.array_equal(a.radius_mm, c.radius_mm)


def test_every_radius_gets_r_c_when_the_fraction_is_one(flow_tree):
    e = emulate_mri(flow_tree, 0.228, alias_fraction=1.0, rng=0)
    np.testing.assert_allclose(e.radius_mm, discretise_radii(flow_tree.radius_mm) + 0.228)


def test_the_random_generator_must_be_given(flow_tree):
    with pytest.raises(TypeError, match="rng is required"):
        emulate_mri(flow_tree, rng=None)
