"""The embedded demo: what it holds, where it came from, and that it is what it claims."""

from __future__ import annotations

import hashlib
import json
import warnings

import nibabel as nib
import numpy as np
import pytest

from savo_gui.core.tissue import Tissue
from savo_gui.io.demo import DEMO_FILES, build_demo_tissue, demo_directory, load_demo
from savo_gui.io.image import Volume
from savo_gui.io.root import check_root


@pytest.fixture(scope="module")
def demo():
    return load_demo()


def _nilearn_left_2mm_counts(gm_path, wm_path):
    """Independent twin of the demo's rule, straight from nilearn's files in plain numpy:
    (grey, white) voxel counts at 2 mm and the 2 mm voxel centres' world coordinates."""
    g_img, w_img = nib.load(gm_path), nib.load(wm_path)
    pg = np.asarray(g_img.dataobj, dtype=np.float64) / 255.0
    pw = np.asarray(w_img.dataobj, dtype=np.float64) / 255.0
    grey = (pg >= 0.5) & (pg >= pw)
    white = (pw >= 0.5) & (pw > pg)
    aff = g_img.affine
    x = aff[0, 0] * np.arange(pg.shape[0]) + aff[0, 3]
    grey[x >= 0] = False
    white[x >= 0] = False
    n = [s // 2 for s in pg.shape]  # the last odd slab is empty in these templates

    def blocks(m):
        m = m[: 2 * n[0], : 2 * n[1], : 2 * n[2]]
        return m.reshape(n[0], 2, n[1], 2, n[2], 2).sum(axis=(1, 3, 5))

    gb, wb = blocks(grey), blocks(white)
    tissue = (gb + wb) >= 4
    labels = np.zeros(gb.shape, np.uint8)
    labels[tissue & (gb >= wb)] = 1
    labels[tissue & (wb > gb)] = 2
    aff2 = aff @ np.array([[2, 0, 0, 0.5], [0, 2, 0, 0.5], [0, 0, 2, 0.5], [0, 0, 0, 1]])
    return labels, aff2


def _world_label_map(labels, affine):
    """{rounded world centre: label} of every tissue voxel."""
    ijk = np.argwhere(labels > 0)
    w = ijk @ affine[:3, :3].T + affine[:3, 3]
    return {tuple(np.round(p, 3)): int(labels[tuple(i)]) for p, i in zip(w, ijk)}


def test_load_demo_gives_tissue_root_angiogram_and_notices(demo):
    assert isinstance(demo.tissue, Tissue)
    assert demo.tissue.voxel_size_mm == pytest.approx([2.0, 2.0, 2.0])
    np.testing.assert_allclose(demo.root_mm, [-14.0, 3.0, -21.0])
    assert isinstance(demo.angiogram, Volume)
    assert demo.angiogram.voxel_size_mm == pytest.approx([1.0, 1.0, 1.0])
    assert 0.0 <= demo.angiogram.data.min() and demo.angiogram.data.max() <= 1.0
    assert "McGill University" in demo.notices["tissue"]
    assert "GPL" in demo.notices["angiogram"] and "Bernier" in demo.notices["angiogram"]
    assert "GNU GENERAL PUBLIC LICENSE" in demo.notices["angiogram"]


def test_demo_tissue_is_the_left_hemisphere_only(demo):
    ijk = np.argwhere(demo.tissue.mask)
    assert np.all(demo.tissue.voxel_to_world_mm(ijk)[:, 0] < 0)


def test_demo_volumes_are_within_2_percent_of_nilearn_templates_at_the_same_rule(
    demo, mni_templates
):
    labels, _ = _nilearn_left_2mm_counts(mni_templates["gm"], mni_templates["wm"])
    grey_ml = np.count_nonzero(labels == 1) * 8e-3
    white_ml = np.count_nonzero(labels == 2) * 8e-3
    assert demo.tissue.grey_ml == pytest.approx(grey_ml, rel=0.02)
    assert demo.tissue.white_ml == pytest.approx(white_ml, rel=0.02)
    # in fact the counts are identical
    assert np.count_nonzero(demo.tissue.labels == 1) == np.count_nonzero(labels == 1)
    assert np.count_nonzero(demo.tissue.labels == 2) == np.count_nonzero(labels == 2)


def test_demo_tissue_matches_the_svv_peer_tissue_voxel_for_voxel_in_world_space(
    demo, svv_tissue_path
):
    svv = nib.load(svv_tissue_path)
    theirs = _world_label_map(np.asarray(svv.dataobj), svv.affine)
    ours = _world_label_map(demo.tissue.labels, demo.tissue.affine)
    assert ours == theirs
    assert demo.tissue.grey_ml == pytest.approx(565.8, abs=0.05)
    assert demo.tissue.white_ml == pytest.approx(303.5, abs=0.05)


def test_the_shipped_demo_is_what_make_demo_builds_from_nilearn(demo, mni_templates):
    tissue, vols = build_demo_tissue(mni_templates["gm"], mni_templates["wm"])
    np.testing.assert_array_equal(tissue.labels, demo.tissue.labels)
    np.testing.assert_array_equal(tissue.affine, demo.tissue.affine)
    assert vols["downscaled"]["grey_ml"] == pytest.approx(demo.tissue.grey_ml, abs=1e-3)


def test_demo_files_match_their_recorded_checksums_and_stay_small():
    d = demo_directory()
    meta = json.loads((d / DEMO_FILES["metadata"]).read_text())
    for key in ("tissue", "angiogram"):
        data = (d / meta[key]["file"]).read_bytes()
        assert hashlib.sha256(data).hexdigest() == meta[key]["sha256"], key
    total = sum(p.stat().st_size for p in d.rglob("*") if p.is_file())
    assert total < 5_000_000
    for f in ("LICENSE-MNI.txt", "LICENSE-angiogram.txt", "README.md"):
        assert (d / f).is_file()


def test_demo_root_sits_just_outside_tissue_on_a_vessel(demo):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        res = check_root(demo.tissue, demo.root_mm)
    assert res.label == "outside"
    assert 1.0 < res.distance_mm < 5.0  # PROVENANCE: 2-3 mm from tissue
    assert demo.angiogram.value_at_world_mm(demo.root_mm) > 0.9


def test_demo_angiogram_covers_the_tissue_box_in_the_same_world_space(demo):
    lo_t, hi_t = demo.tissue.bounds_mm
    lo_a, hi_a = demo.angiogram.bounds_mm
    np.testing.assert_allclose(lo_a, lo_t)
    np.testing.assert_allclose(hi_a, hi_t)


def test_a_demo_run_directory_tissue_file_is_within_2_percent_of_nilearn(
    demo, mni_templates, tmp_path
):
    """What `savo run --demo` writes as tissue.nii.gz (through the run directory's own writer)
    against the volumes computed straight from nilearn's templates."""
    from savo_gui.core.params import Params
    from savo_gui.io.rundir import RunDirectory
    from savo_gui.io.volumes import load_labels_nifti

    params = Params(n_end=256, steps=2_000_000)
    RunDirectory.create(tmp_path / "run", demo.tissue, demo.root_mm, params, seed=0)
    written = load_labels_nifti(tmp_path / "run" / "tissue.nii.gz")
    labels, _ = _nilearn_left_2mm_counts(mni_templates["gm"], mni_templates["wm"])
    assert written.grey_ml == pytest.approx(np.count_nonzero(labels == 1) * 8e-3, rel=0.02)
    assert written.white_ml == pytest.approx(np.count_nonzero(labels == 2) * 8e-3, rel=0.02)


def test_load_tissue_with_the_papers_preparation_reproduces_the_demo(demo, mni_templates):
    from savo_gui.io.volumes import load_tissue

    t = load_tissue(
        (mni_templates["gm"], mni_templates["wm"]),
        threshold=0.5,
        hemisphere="left",
        voxel_mm=2.0,
        crop=True,
    )
    np.testing.assert_array_equal(t.labels, demo.tissue.labels)
    np.testing.assert_array_equal(t.affine, demo.tissue.affine)
