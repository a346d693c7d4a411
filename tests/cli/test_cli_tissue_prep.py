"""``savo run`` prepares the tissue as the paper does (one hemisphere, majority downscaling)
from a label map, probability maps or a T1 with its mask, records how in params.toml, and
answers a wrong choice of files or flags with one line."""

from __future__ import annotations

import nibabel as nib
import numpy as np
import pytest
import tomllib
from scipy import ndimage

from savo_gui.cli import build_parser, main
from savo_gui.commands.ensemble import spec_from_args
from savo_gui.io.volumes import load_labels_nifti

TINY = ["--n-end", "16", "--steps", "2000", "--quiet"]
ROOT_LEFT = ["--root", "-8", "0", "4"]
SHAPE = (40, 30, 28)  # 1 mm voxels; x centres -19.5 .. 19.5: x = 0 falls between two voxels


def _affine(voxel_mm=1.0) -> np.ndarray:
    aff = np.diag([voxel_mm, voxel_mm, voxel_mm, 1.0])
    aff[:3, 3] = -(np.asarray(SHAPE) - 1) / 2 * voxel_mm
    return aff


def _brain() -> np.ndarray:
    """A whole 'brain' at 1 mm: a grey shell over a white core, symmetric about x = 0, with
    a grey lump on the right only (so the two hemispheres differ)."""
    idx = np.indices(SHAPE).astype(float)
    c = (np.asarray(SHAPE) - 1) / 2
    rho = np.sqrt(sum(((idx[a] - c[a]) / (c[a] - 0.5)) ** 2 for a in range(3)))
    lab = np.zeros(SHAPE, np.uint8)
    lab[rho <= 1.0] = 1
    lab[rho <= 0.6] = 2
    lab[30:36, 12:18, 12:18] = 1
    return lab


@pytest.fixture
def brain_file(tmp_path):
    p = tmp_path / "aseg-like.nii.gz"
    nib.save(nib.Nifti1Image(_brain(), _affine()), str(p))
    return p


def _run(argv, capsys):
    code = main(argv)
    out = capsys.readouterr()
    return code, out.err


def _majority_2mm(lab: np.ndarray) -> np.ndarray:
    """The paper's downscaling by hand: each 2x2x2 block is tissue when at least 4 of its 8
    voxels are, then the more frequent of grey and white (grey on a tie)."""
    blocks = lab.reshape(SHAPE[0] // 2, 2, SHAPE[1] // 2, 2, SHAPE[2] // 2, 2)
    g = (blocks == 1).sum(axis=(1, 3, 5))
    w = (blocks == 2).sum(axis=(1, 3, 5))
    out = np.zeros(g.shape, np.uint8)
    out[(g + w >= 4) & (g >= w)] = 1
    out[(g + w >= 4) & (g < w)] = 2
    return out


def test_a_1mm_label_map_at_2mm_keeping_the_left_hemisphere(brain_file, tmp_path, capsys):
    out = tmp_path / "run"
    argv = ["run", "--tissue", str(brain_file), "--voxel-mm", "2", "--hemisphere", "left"]
    code, err = _run([*argv, *ROOT_LEFT, "--out", str(out), *TINY], capsys)
    assert code == 0, err
    t = load_labels_nifti(out / "tissue.nii.gz")
    np.testing.assert_allclose(t.voxel_size_mm, [2.0, 2.0, 2.0])
    # only the left hemisphere: every tissue voxel centre at x < 0
    xyz = t.voxel_to_world_mm(np.argwhere(t.labels > 0))
    assert xyz[:, 0].max() < 0
    # exactly the majority rule on the left half (x < 0: the first 20 of 40 columns)
    left = _brain()
    left[SHAPE[0] // 2 :] = 0
    want = _majority_2mm(left)
    for label in (1, 2):
        assert np.count_nonzero(t.labels == label) == np.count_nonzero(want == label)
    # the same world places: the tissue's grid is cropped, not moved
    got = {tuple(np.round(p, 6)) for p in t.voxel_to_world_mm(np.argwhere(t.labels == 1))}
    ijk = np.argwhere(want == 1)
    assert got == {tuple(np.round(p, 6)) for p in ijk * 2.0 + _affine()[:3, 3] + 0.5}
    # the summary is told before the run starts, in mm and ml
    lines = err.splitlines()
    tissue_line = next(i for i, ln in enumerate(lines) if ln.startswith("savo: tissue "))
    assert tissue_line < next(i for i, ln in enumerate(lines) if "N_end 16" in ln)
    assert "(left, 2 mm)" in lines[tissue_line] and "2 mm voxels" in lines[tissue_line]
    assert f"{int(np.count_nonzero(want)):,} tissue voxels" in lines[tissue_line]
    # and params.toml says how the tissue was made
    source = tomllib.loads((out / "params.toml").read_text())["source"]
    assert source["tissue_kind"] == "labels"
    assert source["tissue_files"] == [str(brain_file.resolve())]
    assert source["voxel_mm"] == 2.0 and source["hemisphere"] == "left"
    assert source["midline"] == 0.0


def test_the_right_hemisphere_keeps_what_is_only_on_the_right(brain_file, tmp_path, capsys):
    kept = {}
    for side, root in (("left", ["-8", "0", "4"]), ("right", ["8", "0", "4"])):
        out = tmp_path / side
        argv = ["run", "--tissue", str(brain_file), "--hemisphere", side, "--root", *root]
        code, err = _run([*argv, "--out", str(out), *TINY], capsys)
        assert code == 0, err
        t = load_labels_nifti(out / "tissue.nii.gz")
        np.testing.assert_allclose(t.voxel_size_mm, [1.0, 1.0, 1.0])  # kept
        xs = t.voxel_to_world_mm(np.argwhere(t.labels > 0))[:, 0]
        assert (xs < 0).all() if side == "left" else (xs > 0).all()
        kept[side] = np.count_nonzero(t.labels == 1)
    assert kept["right"] > kept["left"]  # the lump of grey on the right


def test_probability_maps_with_a_threshold(tmp_path, capsys):
    rng = np.random.default_rng(4)
    pg = rng.random(SHAPE).astype(np.float32) * 0.7
    pw = rng.random(SHAPE).astype(np.float32) * 0.7
    c1, c2 = tmp_path / "c1.nii.gz", tmp_path / "c2.nii.gz"
    nib.save(nib.Nifti1Image(pg, _affine()), str(c1))
    nib.save(nib.Nifti1Image(pw, _affine()), str(c2))
    out = tmp_path / "run"
    argv = ["run", "--grey", str(c1), "--white", str(c2), "--threshold", "0.4"]
    code, err = _run([*argv, *ROOT_LEFT, "--out", str(out), *TINY], capsys)
    assert code == 0, err
    t = load_labels_nifti(out / "tissue.nii.gz")
    assert np.count_nonzero(t.labels == 1) == np.count_nonzero((pg >= 0.4) & (pg >= pw))
    assert np.count_nonzero(t.labels == 2) == np.count_nonzero((pw >= 0.4) & (pw > pg))
    source = tomllib.loads((out / "params.toml").read_text())["source"]
    assert source["tissue_kind"] == "probabilities" and source["threshold"] == 0.4
    assert source["tissue_files"] == [str(c1.resolve()), str(c2.resolve())]
    assert source["voxel_mm"] == "keep" and source["hemisphere"] == "both"


def test_a_t1_with_its_mask_at_2mm(tmp_path, capsys):
    lab = _brain()
    rng = np.random.default_rng(5)
    brain = ndimage.binary_dilation(lab > 0, iterations=2)  # a rim of CSF inside the mask
    t1 = np.where(lab == 2, 110.0, np.where(lab == 1, 70.0, 25.0)) + rng.normal(0, 3, SHAPE)
    t1[~brain] = 0.0
    t1f, maskf = tmp_path / "t1.nii.gz", tmp_path / "mask.nii.gz"
    nib.save(nib.Nifti1Image(t1.astype(np.float32), _affine()), str(t1f))
    nib.save(nib.Nifti1Image(brain.astype(np.uint8), _affine()), str(maskf))
    out = tmp_path / "run"
    argv = ["run", "--t1", str(t1f), "--mask", str(maskf), "--voxel-mm", "2"]
    code, err = _run([*argv, *ROOT_LEFT, "--out", str(out), *TINY], capsys)
    assert code == 0, err
    t = load_labels_nifti(out / "tissue.nii.gz")
    np.testing.assert_allclose(t.voxel_size_mm, [2.0, 2.0, 2.0])
    want = _majority_2mm(lab)
    for label in (1, 2):  # the mixture model finds the two classes the intensities hold
        n, m = np.count_nonzero(t.labels == label), np.count_nonzero(want == label)
        assert abs(n - m) <= 0.05 * m, (label, n, m)
    source = tomllib.loads((out / "params.toml").read_text())["source"]
    assert source["tissue_kind"] == "t1" and source["voxel_mm"] == 2.0


def _files(tmp_path) -> dict:
    f = {}
    f["series"] = tmp_path / "series.nii.gz"
    nib.save(nib.Nifti1Image(np.zeros((*SHAPE, 3), np.uint8), _affine()), str(f["series"]))
    p = np.random.default_rng(0).random(SHAPE).astype(np.float32)
    f["c1"] = tmp_path / "c1.nii.gz"
    nib.save(nib.Nifti1Image(p, _affine()), str(f["c1"]))
    moved = _affine()
    moved[0, 3] += 5.0
    f["c2"] = tmp_path / "c2-moved.nii.gz"
    nib.save(nib.Nifti1Image(1 - p, moved), str(f["c2"]))
    return f


@pytest.mark.parametrize(
    "flags, words",
    [
        (["--tissue", "{brain}", "--grey", "{c1}", "--white", "{c1}"], "one tissue source"),
        (["--tissue", "{brain}", "--demo"], "not --tissue and --demo"),
        (["--t1", "{brain}", "--tissue", "{brain}"], "keep one of them"),
        (["--grey", "{c1}"], "--grey needs --white"),
        (["--mask", "{brain}"], "--mask needs --t1"),
        (["--tissue", "{series}"], "series of 3 volumes"),
        (["--grey", "{c1}", "--white", "{c2}"], "different affines"),
        (["--tissue", "{brain}", "--hemisphere", "left", "--midline", "-30"], "--midline estimate"),
        (["--tissue", "{brain}", "--voxel-mm", "0.5"], "choose 1 mm or more"),
        (["--tissue", "{brain}", "--voxel-mm", "0"], "positive"),
        (["--tissue", "{brain}", "--threshold", "0.3"], "--threshold applies"),
        (["--tissue", "{brain}", "--midline", "3"], "give --hemisphere"),
        (["--demo", "--voxel-mm", "3"], "demo is prepared already"),
    ],
)
def test_a_wrong_tissue_is_one_line_naming_the_fix(brain_file, tmp_path, capsys, flags, words):
    names = {"brain": brain_file, **_files(tmp_path)}
    argv = ["run", *(f.format(**names) for f in flags), *ROOT_LEFT]
    out = tmp_path / "out"
    code, err = _run([*argv, "--out", str(out), *TINY], capsys)
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert code == 2 and len(lines) == 1, err
    assert lines[0].startswith("savo: error: ") and words in lines[0], err
    assert not out.exists()  # nothing written


def test_savo_ensemble_prepares_its_tissue_with_the_same_flags(brain_file, tmp_path):
    args = build_parser().parse_args(
        [
            "ensemble",
            "--tissue",
            str(brain_file),
            "--voxel-mm",
            "2",
            "--hemisphere",
            "left",
            *ROOT_LEFT,
            "--seeds",
            "0-1",
            "--out",
            str(tmp_path / "ens"),
        ]
    )
    spec = spec_from_args(args)
    np.testing.assert_allclose(spec.tissue.voxel_size_mm, [2.0, 2.0, 2.0])
    assert spec.tissue.voxel_to_world_mm(np.argwhere(spec.tissue.labels > 0))[:, 0].max() < 0
    assert "left hemisphere" in spec.tissue_source and "2 mm voxels" in spec.tissue_source
