"""territories.nii.gz of a forest: voxels labelled by inlet (k + 1, 0 outside), with the label
tables ITK-SNAP, FSLeyes and 3D Slicer read (each parsed here by its documented grammar)."""

from __future__ import annotations

import shlex

import nibabel as nib
import numpy as np
import pytest
from forest_helpers import box_tissue, three_inlet_forest

from savo_gui.analysis.territories_forest import forest_territories, name_territories
from savo_gui.io.territories import (
    label_table_paths,
    write_forest_territories,
    write_territories,
)
from savo_gui.model.forest import inlet_colour


def itksnap_rows(path):
    rows = {}
    for line in path.read_text().splitlines():
        if line.startswith("#") or not line.strip():
            continue
        tok = shlex.split(line)  # IDX R G B A VIS MSH "LABEL"
        assert len(tok) == 8, line
        rows[int(tok[0])] = ((int(tok[1]), int(tok[2]), int(tok[3])), float(tok[4]), tok[7])
    return rows


def fsleyes_rows(path):
    rows = []
    for line in path.read_text().splitlines():
        tok = line.split()
        rows.append((int(tok[0]), tuple(float(v) for v in tok[1:4]), " ".join(tok[4:])))
    return rows


def slicer_rows(path):
    lines = path.read_text().splitlines()
    assert lines[0].startswith("# Color table file")
    body = [ln.split() for ln in lines if not ln.startswith("#")]
    assert lines[1] == f"# {len(body)} values"
    return {int(t[0]): (t[1], tuple(int(v) for v in t[2:6])) for t in body}


def test_the_run_directory_volume_labels_each_voxel_by_its_inlet(tmp_path):
    forest = three_inlet_forest(jitter_mm=0.3)
    tissue = box_tissue()
    out = write_territories(tmp_path, tissue, forest)
    vol = tmp_path / "territories.nii.gz"
    assert out.paths[0] == vol
    img = nib.load(vol)
    lab = np.asarray(img.dataobj)
    np.testing.assert_allclose(img.affine, tissue.affine)
    assert img.get_data_dtype() == np.uint8
    assert set(np.unique(lab)) == {1, 2, 3}  # the box is all tissue
    # label k + 1 is where a terminal of inlet k feeds the voxel
    node_inlet = {}
    for k, t in enumerate(forest.trees):
        node_inlet.update({int(i): k + 1 for i in t.ids})
    vt = out.territories.voxel_terminal
    want = np.vectorize(lambda n: node_inlet.get(int(n), 0))(vt)
    np.testing.assert_array_equal(lab, want)


def test_the_label_tables_name_and_colour_every_inlet_in_three_viewers_formats(tmp_path):
    out = write_territories(tmp_path, box_tissue(), three_inlet_forest())
    paths = label_table_paths(tmp_path / "territories.nii.gz")
    assert sorted(p.name for p in out.paths[1:]) == sorted(p.name for p in paths.values())
    assert paths["itksnap"].name == "territories_itksnap.txt"
    names = ["ICA-L", "ICA-R", "BA"]
    rgb = [tuple(round(255 * c) for c in inlet_colour(k)) for k in range(3)]
    snap = itksnap_rows(paths["itksnap"])
    assert snap[0][2] == "Clear Label" and snap[0][1] == 0
    assert [snap[v][2] for v in (1, 2, 3)] == names
    assert [snap[v][0] for v in (1, 2, 3)] == rgb and all(snap[v][1] == 1 for v in (1, 2, 3))
    lut = fsleyes_rows(paths["fsleyes"])
    assert [r[0] for r in lut] == [1, 2, 3]  # ascending, no background
    assert [r[2] for r in lut] == names
    np.testing.assert_allclose([r[1] for r in lut], [inlet_colour(k) for k in range(3)], atol=1e-6)
    ctbl = slicer_rows(paths["slicer"])
    assert ctbl[0] == ("Background", (0, 0, 0, 0))
    assert [ctbl[v] for v in (1, 2, 3)] == [(n, (*c, 255)) for n, c in zip(names, rgb)]


def test_named_territories_volume_uses_user_names_with_slicer_underscores(tmp_path):
    ft = forest_territories(three_inlet_forest(), box_tissue(), k=2)
    ft = name_territories(ft, {"ICA-L:1": "left front", "ICA-L:2": "left front"})
    paths = write_forest_territories(tmp_path / "named.nii.gz", ft, named=True)
    lab = np.asarray(nib.load(paths[0]).dataobj)
    assert ft.names[0] == "left front"
    np.testing.assert_array_equal(lab == 1, ft.inlet_labels == 1)
    assert slicer_rows(tmp_path / "named.ctbl")[1][0] == "left_front"
    assert itksnap_rows(tmp_path / "named_itksnap.txt")[1][2] == "left front"
    assert lab.max() == len(ft.names)


def test_a_failed_write_leaves_the_old_volume_and_tables(tmp_path, monkeypatch):
    write_territories(tmp_path, box_tissue(), three_inlet_forest())
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    import savo_gui.io.territories as terr_io

    def full_disk(*a, **k):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(terr_io, "write_label_nifti", full_disk)
    with pytest.raises(OSError):
        write_territories(tmp_path, box_tissue(), three_inlet_forest(jitter_mm=1.0))
    # the tables are rewritten identically (same names, colours); the volume is the old one
    after = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    assert after == before
