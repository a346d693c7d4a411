"""The slice geometry (no Qt): orientation labels from the affine, pixel <-> voxel, colours."""

from __future__ import annotations

import numpy as np
import pytest

from savo_gui.gui.slicing import LABEL_COLOURS, compose_rgb, planes_for

RAS = np.diag([2.0, 2.0, 2.0, 1.0])
# voxel axes stored L->R flipped, with j and k swapped (i: R->L, j: I->S, k: P->A)
LSA = np.array([[-1.0, 0, 0, 10], [0, 0, 1.5, -5], [0, 1.2, 0, 3], [0, 0, 0, 1]])


@pytest.mark.parametrize("affine", [RAS, LSA], ids=["RAS", "flipped-permuted"])
def test_edge_labels_follow_the_affine_in_radiological_convention(affine):
    planes = planes_for((20, 30, 40), affine)
    want = {
        "axial": {"left": "R", "right": "L", "top": "A", "bottom": "P"},
        "coronal": {"left": "R", "right": "L", "top": "S", "bottom": "I"},
        "sagittal": {"left": "A", "right": "P", "top": "S", "bottom": "I"},
    }
    for name, pl in planes.items():
        assert pl.edge_labels(affine) == want[name], name


@pytest.mark.parametrize("affine", [RAS, LSA], ids=["RAS", "flipped-permuted"])
def test_moving_right_on_screen_moves_the_world_point_as_the_label_says(affine):
    shape = (20, 30, 40)
    for pl in planes_for(shape, affine).values():
        a = pl.pixel_to_voxel(5.0, 7.0, 3.0)
        b = pl.pixel_to_voxel(6.0, 7.0, 3.0)  # one pixel right
        c = pl.pixel_to_voxel(5.0, 8.0, 3.0)  # one pixel down
        d_right = affine[:3, :3] @ (b - a)
        d_down = affine[:3, :3] @ (c - a)
        letters = {"R": (0, 1), "L": (0, -1), "A": (1, 1), "P": (1, -1), "S": (2, 1), "I": (2, -1)}
        ax, sign = letters[pl.edge_labels(affine)["right"]]
        assert np.sign(d_right[ax]) == sign and abs(d_right[ax]) == np.abs(d_right).max()
        ax, sign = letters[pl.edge_labels(affine)["bottom"]]
        assert np.sign(d_down[ax]) == sign


def test_pixel_voxel_round_trip_and_image_agrees_with_volume():
    vol = np.random.default_rng(0).random((7, 9, 11))
    for pl in planes_for(vol.shape, LSA).values():
        img = pl.image(vol, 4)
        for col, row in [(0, 0), (3, 2), (img.shape[1] - 1, img.shape[0] - 1)]:
            ijk = pl.pixel_to_voxel(col, row, 4)
            assert img[row, col] == vol[tuple(ijk.astype(int))]
            assert pl.voxel_to_pixel(ijk) == (col, row)


def test_overlay_blends_label_colours_over_the_windowed_background():
    bg = np.array([[0.0, 50.0], [100.0, 200.0]])
    lab = np.array([[0, 1], [2, 0]])
    rgb = compose_rgb(bg, (0.0, 100.0), lab, opacity=0.5)
    assert tuple(rgb[0, 0]) == (0, 0, 0)
    assert tuple(rgb[1, 1]) == (255, 255, 255)  # clipped at the window's top
    np.testing.assert_allclose(rgb[0, 1], 0.5 * 127.5 + 0.5 * LABEL_COLOURS[1], atol=1)
    np.testing.assert_allclose(rgb[1, 0], 0.5 * 255 + 0.5 * LABEL_COLOURS[2], atol=1)
