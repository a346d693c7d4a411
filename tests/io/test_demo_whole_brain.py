"""The whole-brain demo: what it holds, where its three inlets are, and that make_demo.py makes
exactly the files shipped."""

from __future__ import annotations

import hashlib
import importlib.util
import json
import warnings
from pathlib import Path

import numpy as np
import pytest

from savo_gui.io.demo import (
    DEMO_FILES,
    DEMO_NAMES,
    DEMO_ROOT_MM,
    WHOLE_BRAIN_INLET_PRIORS_MM,
    build_demo_tissue,
    demo_directory,
    demo_name_for,
    load_demo,
    locate_inlet,
)
from savo_gui.io.errors import InputError
from savo_gui.io.root import check_root

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def whole():
    return load_demo("whole-brain")


@pytest.fixture(scope="module")
def hemi():
    return load_demo()


def _world(t, mask):
    return t.voxel_to_world_mm(np.argwhere(mask))


def test_demo_names_and_the_default_is_still_the_left_hemisphere(hemi):
    assert DEMO_NAMES == ("left-hemisphere", "whole-brain")
    assert hemi.name == "left-hemisphere"
    assert hemi.inlets == (("root", DEMO_ROOT_MM),)
    np.testing.assert_allclose(hemi.root_mm, DEMO_ROOT_MM)
    assert hemi.tissue.name == "demo: MNI152 2009a sym, left, 2 mm"
    assert "whole-brain" in hemi.metadata  # the full demo.json, as before


def test_an_unknown_demo_name_is_refused_with_the_names():
    with pytest.raises(InputError, match="left-hemisphere, whole-brain"):
        load_demo("right-hemisphere")


def test_whole_brain_holds_both_hemispheres_at_2_mm(whole, hemi):
    t = whole.tissue
    assert t.voxel_size_mm == pytest.approx([2.0, 2.0, 2.0])
    x = _world(t, t.mask)[:, 0]
    left, right = np.count_nonzero(x < 0), np.count_nonzero(x > 0)
    assert left > 100_000 and right > 100_000
    assert right == pytest.approx(left, rel=0.02)  # a symmetric template
    assert x.min() < -60 and x.max() > 60
    # left of the midline it is the hemisphere demo, voxel for voxel (same grid, same rule)
    ijk = np.argwhere(t.mask)
    w = t.voxel_to_world_mm(ijk)
    far = w[:, 0] < 0
    h = hemi.tissue
    hijk = np.floor(h.world_mm_to_voxel(w[far]) + 0.5).astype(int)
    np.testing.assert_array_equal(h.labels[tuple(hijk.T)], t.labels[tuple(ijk[far].T)])
    hw = _world(h, h.mask)
    assert len(hw) == np.count_nonzero(far)  # and the hemisphere has nothing else


def test_whole_brain_holds_cerebellum_and_brain_stem_below_z_minus_30(whole):
    t = whole.tissue
    w = _world(t, t.mask)
    low = w[w[:, 2] < -30]
    assert len(low) * 8e-3 > 100  # ml: cerebellum and brain stem
    stem = low[(np.abs(low[:, 0]) < 6) & (low[:, 1] > -40) & (low[:, 1] < -15)]
    cerebellum = low[(np.abs(low[:, 0]) > 20) & (low[:, 1] < -45)]
    assert len(stem) * 8e-3 > 5 and len(cerebellum) * 8e-3 > 50
    assert w[:, 2].min() < -60


def test_whole_brain_volumes_are_an_mni_whole_brain(whole, hemi):
    t = whole.tissue
    total = t.grey_ml + t.white_ml
    # MNI152 is larger than an average head (1711 ml at 1 mm, PROVENANCE.md), so above 1500
    assert 1500 < total < 1900
    assert total == pytest.approx(2 * (hemi.tissue.grey_ml + hemi.tissue.white_ml), rel=0.02)
    assert 1.5 < t.grey_ml / t.white_ml < 2.2
    meta = whole.metadata["tissue"]
    assert meta["volumes_ml"]["downscaled"]["grey_ml"] == pytest.approx(t.grey_ml, abs=1e-3)


def test_whole_brain_angiogram_covers_the_tissue_box_at_1_mm(whole):
    a = whole.angiogram
    assert a.voxel_size_mm == pytest.approx([1.0, 1.0, 1.0])
    for got, want in zip(a.bounds_mm, whole.tissue.bounds_mm):
        np.testing.assert_allclose(got, want)
    assert 0.0 <= a.data.min() and a.data.max() <= 1.0


def test_three_named_inlets_the_first_is_the_root(whole):
    assert [n for n, _ in whole.inlets] == ["ICA-L", "ICA-R", "BA"]
    np.testing.assert_allclose(whole.root_mm, whole.inlets[0][1])
    recorded = {i["name"]: i["xyz_mm"] for i in whole.metadata["inlets"]}
    assert {n: list(p) for n, p in whole.inlets} == recorded


def test_each_inlet_lies_on_a_bright_vessel_voxel(whole):
    a = whole.angiogram
    p99 = float(np.percentile(a.data, 99))
    cube = np.indices((5, 5, 5)).reshape(3, -1).T - 2
    for name, xyz in whole.inlets:
        near = np.floor(a.world_mm_to_voxel(xyz) + 0.5).astype(int) + cube
        near = near[np.linalg.norm(a.voxel_to_world_mm(near) - xyz, axis=1) <= 2.0]
        assert a.data[tuple(near.T)].max() > p99, name
        assert a.value_at_world_mm(xyz) > 0.9, name  # the voxel itself: nearly every subject


def test_inlets_sit_where_the_anatomy_puts_them(whole):
    p = {n: np.asarray(xyz) for n, xyz in whole.inlets}
    assert p["ICA-L"][0] < -8 and p["ICA-R"][0] > 8
    assert abs(p["BA"][0]) <= 2
    assert p["BA"][1] < min(p["ICA-L"][1], p["ICA-R"][1]) - 5  # posterior to both ICAs
    # within a voxel or two of the hand-measured positions (PROVENANCE.md) and the
    # hemisphere demo's root
    for name, prior in WHOLE_BRAIN_INLET_PRIORS_MM:
        assert np.linalg.norm(p[name] - prior) <= 4.0, name
    assert np.linalg.norm(p["ICA-L"] - DEMO_ROOT_MM) <= 2.0


def test_each_inlet_is_a_valid_root_just_outside_tissue(whole):
    for name, xyz in whole.inlets:
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # not deep inside tissue either
            res = check_root(whole.tissue, xyz)
        assert res.label == "outside" or res.depth_mm < 2.0, name
        assert res.distance_mm < 4.0, name


def test_locating_an_inlet_does_not_hinge_on_the_exact_prior(whole):
    """A prior off by 3 mm along any axis (its stated uncertainty) finds the same place."""
    a = whole.angiogram
    for name, prior in WHOLE_BRAIN_INLET_PRIORS_MM:
        base, _ = locate_inlet(a, prior)
        for axis in range(3):
            for sign in (-3.0, 3.0):
                moved = np.asarray(prior, dtype=float)
                moved[axis] += sign
                got, _ = locate_inlet(a, moved)
                assert np.linalg.norm(got - base) <= 1.5, (name, axis, sign)


def test_locate_inlet_finds_the_brightest_blob_of_a_synthetic_angiogram():
    from savo_gui.io.image import Volume

    data = np.zeros((30, 30, 30), np.float32)
    data[10:13, 14:17, 14:17] = 1.0  # the vessel, 5 mm from the prior
    data[15, 15, 15] = 0.5  # dimmer, at the prior
    data[25:28, 15, 15] = 1.0  # as bright but beyond the ball
    affine = np.diag([1.0, 1.0, 1.0, 1.0])
    xyz, value = locate_inlet(Volume(data, affine, "synthetic"), (15.0, 15.0, 15.0), 6.0)
    np.testing.assert_allclose(xyz, [11.0, 15.0, 15.0])
    assert value == 1.0
    with pytest.raises(InputError, match="off the angiogram"):
        locate_inlet(Volume(data, affine, "synthetic"), (100.0, 15.0, 15.0), 6.0)


def test_demo_name_for_recognises_each_demo_tissue(whole, hemi):
    assert demo_name_for(whole.tissue) == "whole-brain"
    assert demo_name_for(hemi.tissue) == "left-hemisphere"


def test_whole_brain_files_match_their_checksums_and_licences_name_them():
    d = demo_directory()
    meta = json.loads((d / DEMO_FILES["metadata"]).read_text())["whole-brain"]
    for key in ("tissue", "angiogram"):
        data = (d / meta[key]["file"]).read_bytes()
        assert hashlib.sha256(data).hexdigest() == meta[key]["sha256"], key
    assert meta["tissue"]["file"] == DEMO_FILES["tissue_whole_brain"]
    assert meta["angiogram"]["file"] == DEMO_FILES["angiogram_whole_brain"]
    assert DEMO_FILES["tissue_whole_brain"] in (d / DEMO_FILES["notice_tissue"]).read_text()
    assert DEMO_FILES["angiogram_whole_brain"] in (d / DEMO_FILES["notice_angiogram"]).read_text()


def test_the_shipped_whole_brain_is_what_the_builder_makes_from_nilearn(whole, mni_templates):
    tissue, vols = build_demo_tissue(mni_templates["gm"], mni_templates["wm"], side=None)
    np.testing.assert_array_equal(tissue.labels, whole.tissue.labels)
    np.testing.assert_array_equal(tissue.affine, whole.tissue.affine)
    assert "hemisphere_1mm" not in vols


@pytest.mark.slow
def test_make_demo_regenerates_identical_files(tmp_path, mni_templates, vessel_map_path):
    """resources/make_demo.py run into a temporary folder writes byte-identical data files
    and the same inlets: it is deterministic and the shipped demo is its output."""
    spec = importlib.util.spec_from_file_location("make_demo", REPO / "resources" / "make_demo.py")
    make_demo = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(make_demo)
    assert make_demo.main(["--out", str(tmp_path), "--vessels", str(vessel_map_path)]) == 0
    d = demo_directory()
    for key in ("tissue", "angiogram", "tissue_whole_brain", "angiogram_whole_brain"):
        name = DEMO_FILES[key]
        assert (tmp_path / name).read_bytes() == (d / name).read_bytes(), name
    ours = json.loads((tmp_path / DEMO_FILES["metadata"]).read_text())
    shipped = json.loads((d / DEMO_FILES["metadata"]).read_text())
    assert ours == shipped
