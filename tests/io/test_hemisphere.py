"""Splitting by the mid-sagittal plane, given or estimated from left-right symmetry."""

from __future__ import annotations

import numpy as np
import pytest

from savo_gui.core.tissue import Tissue
from savo_gui.io.errors import InputError, SegmentationError
from savo_gui.io.hemisphere import Plane, estimate_midsagittal_plane, split_hemisphere
from savo_gui.io.image import Volume
from savo_gui.io.resample import resample_to_grid


def _world_x(t: Tissue) -> np.ndarray:
    """World x of every voxel centre (the affine's first row applied to the indices)."""
    i, j, k = np.ogrid[: t.shape[0], : t.shape[1], : t.shape[2]]
    a = t.affine
    return a[0, 0] * i + a[0, 1] * j + a[0, 2] * k + a[0, 3]


def test_left_keeps_only_voxels_with_world_x_below_zero(mni_tissue_1mm):
    left = split_hemisphere(mni_tissue_1mm, "left")
    x = _world_x(left)
    assert np.all(x[left.mask] < 0)
    # and every tissue voxel with x < 0 is kept, unchanged
    keep = x < 0
    np.testing.assert_array_equal(left.labels[keep], mni_tissue_1mm.labels[keep])


def test_the_symmetric_mni_template_has_mirror_image_halves(mni_tissue_1mm):
    left = split_hemisphere(mni_tissue_1mm, "left")
    right = split_hemisphere(mni_tissue_1mm, "right")
    assert left.grey_ml == pytest.approx(right.grey_ml, abs=1e-9)
    assert left.white_ml == pytest.approx(right.white_ml, abs=1e-9)
    # the two halves plus the x = 0 slab are the whole brain
    x = _world_x(mni_tissue_1mm)
    mid = mni_tissue_1mm.labels[np.isclose(x, 0.0)]
    whole_grey = left.grey_ml + right.grey_ml + np.count_nonzero(mid == 1) * 1e-3
    assert whole_grey == pytest.approx(mni_tissue_1mm.grey_ml, abs=1e-6)


def test_a_plane_at_another_x_moves_the_cut():
    lab = np.ones((10, 4, 4), np.int8)
    lab[:, :2] = 2
    t = Tissue(lab, np.eye(4), "bar")  # x = 0 .. 9
    left = split_hemisphere(t, "left", 4.0)
    assert np.all(_world_x(left)[left.mask] < 4.0) and left.mask[:4].all()
    right = split_hemisphere(t, "right", Plane((2.0, 0.0, 0.0), 8.0))  # x = 4, normalised
    assert right.mask[5:].all() and not right.mask[:5].any()


def test_a_plane_that_leaves_no_tissue_on_the_chosen_side_is_refused():
    lab = np.ones((10, 4, 4), np.int8)
    lab[:, :2] = 2
    t = Tissue(lab, np.eye(4), "bar")
    with pytest.raises(SegmentationError, match="bar: no tissue lies on the left"):
        split_hemisphere(t, "left", -3.0)
    with pytest.raises(InputError, match="side must be"):
        split_hemisphere(t, "middle")


def test_the_estimated_plane_of_the_symmetric_template_is_x_equals_zero(mni_tissue_2mm):
    p = estimate_midsagittal_plane(mni_tissue_2mm)
    assert abs(p.offset_mm) < 0.5
    assert p.tilt_deg() < 0.5


def _rot(axis: int, deg: float) -> np.ndarray:
    c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    m = np.eye(4)
    m[i, i] = m[j, j] = c
    m[i, j], m[j, i] = -s, s
    return m


def test_the_plane_of_a_turned_and_shifted_brain_is_found(mni_tissue_2mm):
    """Move the symmetric brain by a known rigid motion; the mirror plane moves with it."""
    t = mni_tissue_2mm
    motion = _rot(2, 7.0) @ _rot(1, -4.0)
    motion[:3, 3] = (9.0, -4.0, 6.0)
    moved_src = Volume(t.labels, motion @ t.affine, "moved")  # world' = motion @ world
    aff = t.affine.copy()
    aff[:3, 3] -= 12.0
    out = resample_to_grid(moved_src, tuple(np.asarray(t.shape) + 12), aff, order=0)
    moved = Tissue(out.data, aff, "moved brain")
    n_true = motion[:3, :3] @ [1.0, 0.0, 0.0]
    d_true = float(n_true @ motion[:3, 3])
    p = estimate_midsagittal_plane(moved)
    angle = np.degrees(np.arccos(np.clip(np.dot(p.normal, n_true), -1, 1)))
    assert angle < 1.0
    assert abs(p.offset_mm - d_true) < 1.0
    # splitting by it gives halves of equal volume
    left, right = split_hemisphere(moved, "left", p), split_hemisphere(moved, "right", p)
    total = lambda h: h.grey_ml + h.white_ml  # noqa: E731
    assert total(left) == pytest.approx(total(right), rel=0.02)


def test_plane_normals_are_normalised_and_point_right():
    p = Plane((-3.0, 0.0, 0.0), 6.0)
    assert p.normal == (1.0, 0.0, 0.0) and p.offset_mm == -2.0
    with pytest.raises(InputError, match="not a left-right split"):
        Plane((0.0, 1.0, 0.0), 0.0)
