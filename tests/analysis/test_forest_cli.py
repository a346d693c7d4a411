"""savo analyse and savo export on forests: per-inlet and per-named-territory tables (volume,
% of tissue, flow, grey/white share) in the printed table and summary.json, each inlet's tree
analysed, the territory volumes by inlet; old one-inlet run directories still analysed."""

from __future__ import annotations

import argparse
import json

import nibabel as nib
import numpy as np
import pytest
from forest_helpers import box_tissue, three_inlet_forest

from savo_gui.commands import analyse, export
from savo_gui.io.morphometry_csv import read_csv_table
from savo_gui.io.treecsv import write_forest, write_tree_csv
from savo_gui.io.trees import write_label_nifti


def main(argv) -> int:
    ap = argparse.ArgumentParser(prog="savo")
    sub = ap.add_subparsers(dest="command", required=True)
    analyse.register(sub)
    export.register(sub)
    args = ap.parse_args([str(a) for a in argv])
    return args.func(args)


def make_run(d, forest, tissue):
    d.mkdir()
    write_forest(d / "tree.csv", forest)
    lab = tissue.labels.copy()
    lab[:, :, :4] = 2  # some white matter at the bottom
    write_label_nifti(d / "tissue.nii.gz", lab, tissue.affine)
    inlets = "".join(
        f'[[inlets]]\nname = "{i.name}"\nxyz_mm = {list(i.xyz_mm)}\nflow_mode = "free"\n\n'
        for i in forest.inlets
    )
    (d / "params.toml").write_text(
        "[params]\nq_grey_per_s = 0.0109\nq_white_per_s = 0.00357\n\n" + inlets
    )
    return d


@pytest.fixture
def forest_run(tmp_path):
    return make_run(tmp_path / "brain", three_inlet_forest(jitter_mm=0.3), box_tissue())


def test_analyse_a_forest_reports_each_inlet_and_named_territory(tmp_path, forest_run, capsys):
    out = tmp_path / "out"
    assert main(["analyse", forest_run, "--out", out, "--reference", "none"]) == 0
    d = out / "brain"
    summary = json.loads((d / "summary.json").read_text())
    assert summary["n_inlets"] == 3
    rows = {r["inlet"]: r for r in summary["inlets"]}
    assert list(rows) == ["ICA-L", "ICA-R", "BA"]
    tissue_ml = box_tissue().n_tissue_voxels * 8e-3
    assert sum(r["volume_ml"] for r in rows.values()) == pytest.approx(tissue_ml)
    assert sum(r["percent_of_tissue"] for r in rows.values()) == pytest.approx(100.0)
    assert sum(r["flow_ml_per_min"] for r in rows.values()) == pytest.approx(6.0)
    for r in rows.values():
        assert 0 < r["grey_share"] < 1 and r["grey_share"] + r["white_share"] == pytest.approx(1)
    named = summary["named_territories"]
    assert sum(r["volume_ml"] for r in named) == pytest.approx(tissue_ml)
    assert summary["territory_naming"]["rule"] == "rank"  # a box is not MNI space
    lab = np.asarray(nib.load(d / "territories.nii.gz").dataobj)
    assert set(np.unique(lab)) == {1, 2, 3}
    for r in rows.values():
        assert np.count_nonzero(lab == r["label"]) * 8e-3 == pytest.approx(r["volume_ml"])
    files = ("territories.lut", "territories.ctbl", "territories_itksnap.txt")
    files += ("named_territories.nii.gz", "inlet_territories.csv", "named_territories.csv")
    for f in files:
        assert (d / f).is_file(), f
    # each inlet's tree analysed in its own folder
    for name in rows:
        seg = read_csv_table(d / name / "segments.csv")
        assert len(seg["segment"]) > 0 and (d / name / "tree.vtp").is_file()
    csv_rows = read_csv_table(d / "inlet_territories.csv")
    assert list(csv_rows["inlet"]) == ["ICA-L", "ICA-R", "BA"]
    text = capsys.readouterr().out
    assert "per inlet:" in text and "per named territory" in text
    assert all(name in text for name in rows)


def test_user_names_reach_the_table_and_summary(tmp_path, forest_run, capsys):
    out = tmp_path / "out"
    argv = ["analyse", forest_run, "--out", out, "--reference", "none"]
    argv += ["--name-territory", "ICA-L:1=left front", "--name-territory", "ICA-L:2=left front"]
    assert main(argv) == 0
    summary = json.loads((out / "brain" / "summary.json").read_text())
    names = [r["territory"] for r in summary["named_territories"]]
    assert names[0] == "left front" and summary["territory_naming"]["rule"] == "rank+user"
    assert "left front" in capsys.readouterr().out
    assert main([*argv[:5], "--name-territory", "ICA-L:1"]) == 2


def test_an_old_one_inlet_run_gains_the_named_tables_and_keeps_its_files(tmp_path, flow_tree):
    d = tmp_path / "run"
    d.mkdir()
    write_tree_csv(flow_tree, d / "tree.csv")  # an old file: no inlet column
    lab = np.ones((25, 8, 25), np.uint8)
    aff = np.diag([2.0, 2.0, 2.0, 1.0])
    aff[:3, 3] = (-24.0, -8.0, -4.0)
    write_label_nifti(d / "tissue.nii.gz", lab, aff)
    out = tmp_path / "out"
    assert main(["analyse", d, "--out", out, "--reference", "none"]) == 0
    r = out / "run"
    summary = json.loads((r / "summary.json").read_text())
    assert [x["inlet"] for x in summary["inlets"]] == ["root"]
    assert summary["inlets"][0]["percent_of_tissue"] == pytest.approx(100.0)
    names = [x["territory"] for x in summary["named_territories"]]
    assert names == ["territory 1", "territory 2", "territory 3"]
    # the flow-rank territory volume as before: labels 1..3
    old = np.asarray(nib.load(r / "territories.nii.gz").dataobj)
    assert set(np.unique(old)) == {1, 2, 3}
    assert summary["territories"]["k"] == 3 and "table" in summary["territories"]


def test_export_a_forest_run_writes_one_swc_per_inlet_and_inlet_volumes(tmp_path, forest_run):
    out = tmp_path / "x"
    assert main(["export", forest_run, "--out", out, "--formats", "swc,nifti,pov"]) == 0
    names = {p.name for p in out.iterdir()}
    assert {"brain_ICA-L.swc", "brain_ICA-R.swc", "brain_BA.swc"} <= names
    assert {"brain_territories.nii.gz", "brain_territories.lut"} <= names
    pov = (out / "brain.pov").read_text()
    assert "3 inlets (ICA-L, ICA-R, BA)" in pov.splitlines()[0]
