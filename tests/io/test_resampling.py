"""Resampling through affines keeps world positions; downscaling keeps labels and volumes."""

from __future__ import annotations

import numpy as np
import pytest
from mri_synth import oblique_affine, two_class_labels

from savo_gui.core.tissue import Tissue
from savo_gui.io.image import Volume, grid_bounds_mm
from savo_gui.io.resample import (
    crop_to_tissue,
    downscale_labels,
    downscaled_grid,
    refined_grid,
    resample_to_grid,
)


def _naive_block_majority(labels: np.ndarray, f: int) -> np.ndarray:
    """Slow, obvious twin: loop over f x f x f blocks, count, apply the rule."""
    n = [int(np.ceil(s / f)) for s in labels.shape]
    out = np.zeros(n, np.int8)
    for a in range(n[0]):
        for b in range(n[1]):
            for c in range(n[2]):
                blk = labels[a * f : (a + 1) * f, b * f : (b + 1) * f, c * f : (c + 1) * f]
                g, w = np.count_nonzero(blk == 1), np.count_nonzero(blk == 2)
                if 2 * (g + w) >= f**3:
                    out[a, b, c] = 1 if g >= w else 2
    return out


@pytest.mark.parametrize("f", [2, 3])
def test_whole_factor_downscaling_equals_the_naive_block_majority(f):
    rng = np.random.default_rng(f)
    lab = rng.choice([0, 1, 2], (13, 11, 10), p=[0.3, 0.4, 0.3]).astype(np.int8)
    aff = oblique_affine(rng, voxel_mm=(1.0, 1.0, 1.0))
    t = Tissue(lab, aff, "random")
    small = downscale_labels(t, float(f))
    np.testing.assert_array_equal(small.labels, _naive_block_majority(lab, f))


def test_downscaled_grid_shares_the_outer_corner_and_orientation():
    rng = np.random.default_rng(5)
    aff = oblique_affine(rng, voxel_mm=(0.5, 0.7, 1.0))
    shape, new = downscaled_grid((40, 30, 20), aff, 2.0)
    np.testing.assert_allclose(np.sqrt((new[:3, :3] ** 2).sum(axis=0)), 2.0)
    # index -0.5 of both grids is the same world point
    c_old = aff[:3, :3] @ np.full(3, -0.5) + aff[:3, 3]
    c_new = new[:3, :3] @ np.full(3, -0.5) + new[:3, 3]
    np.testing.assert_allclose(c_old, c_new, atol=1e-9)
    # the new box holds the old one
    lo0, hi0 = grid_bounds_mm((40, 30, 20), aff)
    lo1, hi1 = grid_bounds_mm(shape, new)
    assert np.all(lo1 <= lo0 + 1e-9) and np.all(hi1 >= hi0 - 1e-9)


def test_downscaling_to_the_same_voxel_size_is_the_identity():
    lab, aff = two_class_labels()
    t = Tissue(lab, aff, "phantom")
    same = downscale_labels(t, 2.0)
    np.testing.assert_array_equal(same.labels, t.labels)
    np.testing.assert_allclose(same.affine, t.affine)


def test_non_integer_downscaling_keeps_grey_and_white_volumes_within_a_few_percent():
    lab, aff = two_class_labels((60, 64, 56), voxel_mm=1.0)
    t = Tissue(lab, aff, "phantom 1 mm")
    for vox in (1.5, 2.5, (1.7, 2.2, 3.0)):
        s = downscale_labels(t, vox)
        assert set(np.unique(s.labels)) <= {0, 1, 2}
        assert s.grey_ml == pytest.approx(t.grey_ml, rel=0.06)
        assert s.white_ml == pytest.approx(t.white_ml, rel=0.06)
        assert (s.grey_ml + s.white_ml) == pytest.approx(t.grey_ml + t.white_ml, rel=0.03)


def test_downscaled_mni_volumes_are_reported_close_to_the_1mm_volumes(
    mni_tissue_1mm, mni_tissue_2mm
):
    t1, t2 = mni_tissue_1mm, mni_tissue_2mm
    assert t2.voxel_size_mm == pytest.approx([2.0, 2.0, 2.0])
    total1, total2 = t1.grey_ml + t1.white_ml, t2.grey_ml + t2.white_ml
    assert total2 == pytest.approx(total1, rel=0.03)
    assert t2.grey_ml == pytest.approx(t1.grey_ml, rel=0.08)


def test_a_bright_point_lands_at_the_same_world_place_after_resampling_an_oblique_volume():
    rng = np.random.default_rng(7)
    aff = oblique_affine(rng, voxel_mm=(0.6, 0.6, 0.9))
    data = np.zeros((40, 40, 30), np.float32)
    data[20, 17, 12] = 1000.0
    vol = Volume(data, aff, "oblique")
    world = vol.voxel_to_world_mm([20, 17, 12])
    # target: an RAS-aligned 0.5 mm grid around that point
    tgt = np.diag([0.5, 0.5, 0.5, 1.0])
    tgt[:3, 3] = world - 0.5 * np.array([15.3, 14.7, 16.2])
    out = resample_to_grid(vol, (32, 32, 32), tgt, order=1)
    peak = np.unravel_index(np.argmax(out.data), out.shape)
    assert np.linalg.norm(out.voxel_to_world_mm(peak) - world) < 0.5
    # value-weighted centroid of the blob is the point itself
    idx = np.argwhere(out.data > 0)
    w = out.data[out.data > 0]
    centroid = out.voxel_to_world_mm((idx * w[:, None]).sum(axis=0) / w.sum())
    assert np.linalg.norm(centroid - world) < 0.35


def test_resampling_onto_its_own_grid_returns_the_same_values():
    rng = np.random.default_rng(8)
    aff = oblique_affine(rng)
    data = rng.random((9, 8, 7)).astype(np.float32)
    out = resample_to_grid(Volume(data, aff, "v"), data.shape, aff)
    np.testing.assert_allclose(out.data, data, atol=1e-5)
    assert out.meta["coverage"] == 1.0


def test_refined_voxels_have_their_coarse_voxel_centre_as_mean_centre():
    rng = np.random.default_rng(9)
    aff = oblique_affine(rng)
    shape, fine = refined_grid((5, 4, 3), aff, 2)
    assert shape == (10, 8, 6)
    sub = np.array([[a, b, c] for a in (2, 3) for b in (4, 5) for c in (0, 1)], dtype=float)
    centre_fine = (sub @ fine[:3, :3].T + fine[:3, 3]).mean(axis=0)
    np.testing.assert_allclose(centre_fine, aff[:3, :3] @ [1, 2, 0] + aff[:3, 3], atol=1e-9)
    np.testing.assert_allclose(grid_bounds_mm(shape, fine), grid_bounds_mm((5, 4, 3), aff))


def test_cropping_keeps_every_tissue_voxel_at_its_world_position():
    lab, aff = two_class_labels()
    big = np.zeros((50, 50, 50), np.uint8)
    big[5:35, 8:40, 11:39] = lab
    t = Tissue(big, aff, "padded")
    c = crop_to_tissue(t, 2)
    assert c.grey_ml == t.grey_ml and c.white_ml == t.white_ml
    assert max(c.shape) < 50
    ijk_old = np.argwhere(t.mask)
    ijk_new = np.argwhere(c.mask)
    np.testing.assert_allclose(t.voxel_to_world_mm(ijk_old), c.voxel_to_world_mm(ijk_new))
    # margin of 2 empty voxels on every side (where the grid allows)
    assert not c.labels[:2].any() and not c.labels[-2:].any()


def test_downscaling_reports_grey_and_white_volumes_before_and_after(caplog):
    from savo_gui.io.resample import describe_volume_change

    lab, aff = two_class_labels((40, 40, 40), voxel_mm=1.0)
    t = Tissue(lab, aff, "phantom")
    with caplog.at_level("INFO", logger="savo_gui.io.resample"):
        s = downscale_labels(t, 2.0)
    line = describe_volume_change(t, s)
    assert f"grey {t.grey_ml:.1f} -> {s.grey_ml:.1f} ml" in line
    assert f"white {t.white_ml:.1f} -> {s.white_ml:.1f} ml" in line
    assert line in caplog.text
