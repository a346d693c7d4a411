"""The angiogram on the tissue grid, and picking on its maximum-intensity projections."""

from __future__ import annotations

import numpy as np
import pytest
from mri_synth import oblique_affine, two_class_labels

from savo_gui.core.tissue import Tissue
from savo_gui.io.angiogram import (
    angiogram_on_tissue,
    load_angiogram,
    maximum_intensity_projection,
)
from savo_gui.io.errors import InputError
from savo_gui.io.image import Volume, read_volume


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_picking_the_brightest_pixel_of_a_projection_returns_the_vessel_world_point(axis):
    rng = np.random.default_rng(axis)
    aff = oblique_affine(rng)
    data = rng.random((20, 18, 16)).astype(np.float32)
    data[12, 5, 9] = 50.0  # the vessel
    vol = Volume(data, aff, "tof")
    proj = maximum_intensity_projection(vol, axis)
    assert proj.image.shape == tuple(np.delete(vol.shape, axis))
    u, v = np.unravel_index(np.argmax(proj.image), proj.image.shape)
    np.testing.assert_array_equal(proj.voxel_of(u, v), [12, 5, 9])
    np.testing.assert_allclose(proj.world_mm(u, v), vol.voxel_to_world_mm([12, 5, 9]))


def test_a_pixel_outside_the_projection_is_refused():
    proj = maximum_intensity_projection(Volume(np.ones((4, 5, 6)), np.eye(4), "v"), 2)
    with pytest.raises(InputError, match="outside the projection"):
        proj.world_mm(4, 0)


def test_the_tof_crop_on_a_tissue_grid_keeps_its_vessels_at_their_world_positions(
    tof_crop_path,
):
    tof = read_volume(tof_crop_path)
    lab, _ = two_class_labels((30, 28, 14), voxel_mm=1.5)
    aff = np.diag([1.5, 1.5, 1.5, 1.0])
    lo, _hi = tof.bounds_mm
    aff[:3, 3] = lo  # a 1.5 mm RAS grid over the crop's box
    tissue = Tissue(lab, aff, "tissue grid")
    on = load_angiogram(tof_crop_path, tissue, refine=3)  # 0.5 mm view
    assert on.shape == (90, 84, 42)
    np.testing.assert_allclose(on.voxel_size_mm, 0.5)
    # the brightest voxels of the crop and of the resampled view are at the same world place
    top = np.argsort(tof.data, axis=None)[-200:]
    w_src = tof.voxel_to_world_mm(np.column_stack(np.unravel_index(top, tof.shape)))
    for p in w_src[::20]:
        q = np.floor(on.world_mm_to_voxel(p) + 0.5).astype(int)
        if np.all(q >= 1) and np.all(q < np.asarray(on.shape) - 1):
            nb = on.data[q[0] - 1 : q[0] + 2, q[1] - 1 : q[1] + 2, q[2] - 1 : q[2] + 2]
            assert nb.max() > np.percentile(tof.data, 99)
    assert 0.5 < on.meta["coverage"] <= 1.0


def test_the_vessel_map_on_the_demo_grid_is_saturated_at_the_demo_root(vessel_map):
    from savo_gui.io.demo import load_demo

    demo = load_demo()
    on = angiogram_on_tissue(vessel_map, demo.tissue, refine=2)
    assert on.value_at_world_mm(demo.root_mm) > 0.9
    # and the shipped demo angiogram is that resampling, to 8-bit precision
    np.testing.assert_allclose(demo.angiogram.affine, on.affine)
    assert np.abs(demo.angiogram.data - on.data).max() <= 0.5 / 255 + 1e-6
    assert on.meta["tissue_coverage"] > 0.95
