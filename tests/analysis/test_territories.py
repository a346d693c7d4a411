"""Perfusion territories: the k-way split, voxel labelling by supply spheres, NIfTI, mirror."""

from __future__ import annotations

import nibabel as nib
import numpy as np
import pytest

from savo_gui.analysis.territories import (
    _assign_voxels,
    label_tissue,
    mirror_label_volume,
    mirrored_labels,
    split_territories,
    supply_radius_mm,
)
from savo_gui.core.tissue import Tissue
from savo_gui.io.trees import write_label_nifti
from savo_gui.model.tree import VascularTree

# T4's segments (one per node k >= 1, segment k - 1): 0 root (100), 1 A (60), 2 B (40),
# 3 A1 (35), 4 A2 (25), 5 B1 (20), 6 B2 (20), 7 (20), 8 (15)


def test_three_territories_are_found_by_splitting_the_highest_flow_branch(flow_tree):
    t = split_territories(flow_tree.segments(), 3)
    # root splits into A (60) and B (40); A is split next: A1 (35), A2 (25) and B (40) remain
    np.testing.assert_array_equal(t.top_segment, [2, 3, 4])  # by flow: B 40, A1 35, A2 25
    np.testing.assert_array_equal(t.segment_label, [0, 0, 1, 2, 3, 1, 1, 2, 2])
    assert t.key == "flow"
    np.testing.assert_array_equal(t.terminal_label, [3, 1, 1, 2, 2])  # nodes 5, 6, 7, 8, 9


def test_two_territories_stop_at_the_first_bifurcation(flow_tree):
    t = split_territories(flow_tree.segments(), 2)
    np.testing.assert_array_equal(t.top_segment, [1, 2])
    np.testing.assert_array_equal(t.node_label, [0, 0, 1, 2, 1, 1, 2, 2, 1, 1])


def test_without_flows_the_radius_decides_the_split(y_tree):
    t = split_territories(y_tree.segments(), 2)
    assert t.key == "radius"
    np.testing.assert_array_equal(t.top_segment, [1, 2])  # S_A (1.5) before S_B (1.0)


def test_supply_radius_solves_four_thirds_pi_r_cubed_equals_f_over_q():
    # 0.06 ml/min = 1 mm^3/s
    r = supply_radius_mm(0.06, 10.9e-3)
    assert 4 / 3 * np.pi * r**3 == pytest.approx(1.0 / 10.9e-3)


def brute_force_assign(centres, term, r):
    d = np.linalg.norm(centres[:, None, :] - term[None, :, :], axis=2)
    inside = d <= r[None, :]
    dd = np.where(inside, d, np.inf)
    best_in = np.argmin(dd, axis=1)
    return np.where(inside.any(axis=1), best_in, np.argmin(d, axis=1)), inside.any(axis=1)


def test_voxel_assignment_equals_brute_force_including_ties_and_uncovered_voxels():
    rng = np.random.default_rng(2)
    for _ in range(5):
        term = rng.uniform(0, 30, size=(40, 3))
        r = rng.choice([2.0, 4.5], size=40)
        centres = rng.uniform(-2, 32, size=(3000, 3))
        got, cov = _assign_voxels(centres, term, r, k0=2)
        want, wcov = brute_force_assign(centres, term, r)
        np.testing.assert_array_equal(got, want)
        np.testing.assert_array_equal(cov, wcov)


def line_tissue() -> Tissue:
    """1 x 1 x 21 voxels of 1 mm along z, grey for z < 10 mm, white from 10 mm."""
    lab = np.ones((1, 1, 21), np.int8)
    lab[0, 0, 10:] = 2
    return Tissue(lab, np.eye(4), name="line")


def test_voxels_go_to_the_sphere_holding_them_or_the_nearest_terminal():
    # inlet at z = -5, bifurcation at z = 0 into terminals at z = 2 (grey) and 17.5 (white)
    xyz = np.array([[0, 0, -5], [0, 0, 0], [0, 0, 2], [0, 0, 17.5]], float)
    flow = np.array([0.12, 0.12, 0.06, 0.06])  # f_term = 0.06 ml/min = 1 mm^3/s
    tree = VascularTree(xyz, [-1, 0, 1, 1], np.ones(4), flow)
    terr = split_territories(tree.segments(), 2)
    tm = label_tissue(terr, line_tissue())
    rg = (3 / (4 * np.pi * 10.9e-3)) ** (1 / 3)  # 2.80 mm (grey terminal)
    rw = (3 / (4 * np.pi * 3.57e-3)) ** (1 / 3)  # 4.06 mm (white terminal)
    np.testing.assert_allclose(tm.terminal_radius_mm, [rg, rw])
    z = np.arange(21)
    lab = tm.labels[0, 0]
    near_grey = np.abs(z - 2) < np.abs(z - 17.5)
    # which territory is the grey terminal's? the one whose top segment ends at node 2
    tg = 1 + int(np.flatnonzero(terr.segments.end_node[terr.top_segment] == 2)[0])
    tw = 3 - tg
    np.testing.assert_array_equal(lab, np.where(near_grey, tg, tw))
    np.testing.assert_array_equal(
        tm.covered[0, 0], (np.abs(z - 2) <= rg) | (np.abs(z - 17.5) <= rw)
    )
    rows = {r["territory"]: r for r in tm.table}
    assert rows[tg]["volume_ml"] == pytest.approx(10 * 1e-3)  # z = 0..9, 1 mm^3 each
    assert rows[tg]["grey_ml"] == pytest.approx(10e-3) and rows[tg]["white_ml"] == 0
    assert rows[tw]["white_ml"] == pytest.approx(11e-3)
    assert rows[tg]["flow_ml_per_min"] == pytest.approx(0.06)
    assert rows[tw]["demand_ml_per_min"] == pytest.approx(3.57e-3 * 11e-3 * 60)


def test_overlapping_spheres_give_the_voxel_to_the_nearer_centre():
    term = np.array([[0.0, 0, 0], [3.0, 0, 0]])
    r = np.array([5.0, 5.0])
    got, cov = _assign_voxels(np.array([[1.0, 0, 0], [2.0, 0, 0], [20.0, 0, 0]]), term, r)
    np.testing.assert_array_equal(got, [0, 1, 1])
    np.testing.assert_array_equal(cov, [True, True, False])


def test_label_volume_is_saved_as_nifti_with_the_tissue_affine(tmp_path):
    aff = np.diag([2.0, 2.0, 2.0, 1.0])
    aff[:3, 3] = (-10, 5, 7)
    lab = np.zeros((4, 5, 6), np.int64)
    lab[1, 2, 3] = 3
    p = write_label_nifti(tmp_path / "t.nii.gz", lab, aff)
    img = nib.load(p)
    np.testing.assert_array_equal(np.asarray(img.dataobj), lab)
    np.testing.assert_allclose(img.affine, aff)
    assert img.get_data_dtype() == np.uint8


def test_mirrored_territories_take_labels_k_plus_one_to_two_k():
    np.testing.assert_array_equal(mirrored_labels([0, 1, 2, 3], 3), [0, 4, 5, 6])


def test_mirroring_a_hemisphere_volume_fills_the_other_side_with_offset_labels():
    # hemisphere voxels at x = -7, -5, -3, -1 mm (2 mm voxels), one row
    lab = np.array([1, 2, 0, 3]).reshape(4, 1, 1)
    aff = np.diag([2.0, 1.0, 1.0, 1.0])
    aff[0, 3] = -7.0
    out, aff2 = mirror_label_volume(lab, aff, k=3, plane_x_mm=0.0)
    assert out.shape == (8, 1, 1)
    assert aff2[0, 3] == pytest.approx(-7.0)
    # x = -7..-1 as before, x = 1, 3, 5, 7 mirror x = -1, -3, -5, -7
    np.testing.assert_array_equal(out[:, 0, 0], [1, 2, 0, 3, 6, 0, 5, 4])


def test_mirror_of_a_grid_a_quarter_voxel_off_the_plane_is_exact():
    """The demo's 2 mm MNI grid has voxel centres at x = ..., -3.5, -1.5, 0.5 mm: the mirror
    about x = 0 must put the voxel at x = -1.5 (-2.5..-0.5) at +0.5..+2.5 (it was put at
    +1.5..+3.5, leaving an empty 2 mm column at x = +0.5 beside the midline)."""
    lab = np.array([1, 2, 3, 3, 0]).reshape(5, 1, 1)  # x = -7.5, -5.5, -3.5, -1.5, 0.5
    aff = np.diag([2.0, 2.0, 2.0, 1.0])
    aff[0, 3] = -7.5
    out, aff2 = mirror_label_volume(lab, aff, k=3, plane_x_mm=0.0)
    x = aff2[0, 0] * np.arange(out.shape[0]) + aff2[0, 3]
    col = out[:, 0, 0]
    own = col[(col >= 1) & (col <= 3)]
    mirrored = col[col > 3]
    # the hemisphere is where it was: every original voxel's extent carries its label
    for xc, v in zip(-7.5 + 2 * np.arange(4), [1, 2, 3, 3]):
        assert np.all(col[np.abs(x - xc) < 1.0] == v)
    # every labelled point has its reflection labelled + k, and the two halves meet at 0
    for xi, v in zip(x, col):
        if 1 <= v <= 3:
            j = np.flatnonzero(np.abs(x + xi) < 1e-9)
            assert j.size == 1 and col[j[0]] == v + 3, (xi, v)
    assert own.size == mirrored.size
    # the halves are as far from the plane as the hemisphere is (0.5 mm): the empty voxels
    # (1 mm wide here) are those centred within 0.5 mm of the plane, no more
    width = aff2[0, 0]
    empty = (col == 0) & (x > x[col > 0].min()) & (x < x[col > 0].max())
    assert width == pytest.approx(1.0)
    np.testing.assert_allclose(x[empty], [0.0])


def test_mirror_of_the_demo_hemisphere_is_symmetric_about_the_midline():
    from savo_gui.io.demo import load_demo

    tissue = load_demo().tissue
    lab = (tissue.labels > 0).astype(np.int64)
    out, aff2 = mirror_label_volume(lab, tissue.affine, k=1, plane_x_mm=0.0)
    x = aff2[0, 0] * np.arange(out.shape[0]) + aff2[0, 3]
    # column by column the right half is the left half reflected, and no column is empty
    left = out == 1
    right = out == 2
    for i in np.flatnonzero(x < 0):
        j = np.flatnonzero(np.abs(x + x[i]) < 1e-9)
        assert j.size == 1
        np.testing.assert_array_equal(left[i], right[j[0]])
    # the left half's tissue ends 0.5 mm from the midline and the mirror starts 0.5 mm from it
    counts = (out > 0).sum(axis=(1, 2))
    edge = aff2[0, 0] / 2
    assert x[(x < 0) & (counts > 0)].max() + edge == pytest.approx(-0.5)
    assert x[(x > 0) & (counts > 0)].min() - edge == pytest.approx(0.5)
