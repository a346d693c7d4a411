"""``savo analyse`` and ``savo export`` run headless and write what they promise."""

from __future__ import annotations

import argparse
import json

import nibabel as nib
import numpy as np
import pytest

from savo_gui.commands import analyse, export
from savo_gui.io.morphometry_csv import read_csv_table
from savo_gui.io.swc import read_swc, write_swc
from savo_gui.io.treecsv import read_tree_csv, write_tree_csv
from savo_gui.io.trees import write_label_nifti


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="savo")
    sub = ap.add_subparsers(dest="command", required=True)
    analyse.register(sub)
    export.register(sub)
    return ap


def main(argv) -> int:
    args = parser().parse_args([str(a) for a in argv])
    return args.func(args)


@pytest.fixture
def run_dir(tmp_path, flow_tree):
    """A run directory: T4's tree.csv, a tissue box around it (grey, white core), params."""
    d = tmp_path / "run"
    d.mkdir()
    write_tree_csv(flow_tree, d / "tree.csv")
    lab = np.ones((25, 8, 25), np.uint8)
    lab[8:17, 2:6, 8:17] = 2
    aff = np.diag([2.0, 2.0, 2.0, 1.0])
    aff[:3, 3] = (-24.0, -8.0, -4.0)
    write_label_nifti(d / "tissue.nii.gz", lab, aff)
    (d / "params.toml").write_text("[params]\nq_grey_per_s = 0.0109\nq_white_per_s = 0.00357\n")
    return d


@pytest.fixture
def reference_dir(tmp_path, y_tree, demotion_tree):
    d = tmp_path / "ref"
    d.mkdir()
    write_swc(y_tree, d / "T1.swc")
    write_swc(demotion_tree, d / "T2.swc")
    return d


def test_analyse_a_run_directory_writes_tables_territories_and_the_comparison(
    tmp_path, run_dir, reference_dir, capsys
):
    out = tmp_path / "out"
    assert (
        main(["analyse", run_dir, "--out", out, "--reference", reference_dir, "--groups", "2", "3"])
        == 0
    )
    d = out / "run"
    for f in (
        "segments.csv",
        "orders.csv",
        "orders_strahler.csv",
        "bifurcations.csv",
        "tree.vtp",
        "territories.csv",
        "territories.nii.gz",
        "summary.json",
        "compare_orders.csv",
        "compare_radius.png",
        "compare_gamma.png",
    ):
        assert (d / f).is_file(), f
    seg = read_csv_table(d / "segments.csv")
    assert len(seg["segment"]) == 9 and set(seg["territory"]) == {0.0, 1.0, 2.0, 3.0}
    summary = json.loads((d / "summary.json").read_text())
    assert summary["mddso"]["converged"] and summary["n_terminals"] == 5
    vol = sum(r["volume_ml"] for r in summary["territories"]["table"])
    assert vol == pytest.approx(25 * 8 * 25 * 8e-3)
    lab = nib.load(d / "territories.nii.gz")
    assert set(np.unique(np.asarray(lab.dataobj))) == {1, 2, 3}
    text = capsys.readouterr().out
    assert "per-MDDSO-order table" in text and "MRI-emulated" in text
    assert "BraVa 2-order trees" in text  # T1 (two orders) and T2 (three) are the reference


def test_analyse_several_swc_files_prints_the_cohort_table(tmp_path, reference_dir, capsys):
    out = tmp_path / "o"
    assert (
        main(
            [
                "analyse",
                reference_dir,
                "--out",
                out,
                "--reference",
                "none",
                "--groups",
                "2",
                "3",
                "--no-figures",
            ]
        )
        == 0
    )
    text = capsys.readouterr().out
    assert "reference trees: 2 read, 2 kept (1 with 2 orders, 1 with 3 orders)" in text
    assert (out / "cohort" / "orders_3order.csv").is_file()
    trees = (out / "cohort" / "trees.csv").read_text()
    assert "T1" in trees and "T2" in trees


def test_analyse_reports_an_unreadable_input_and_fails(tmp_path, capsys):
    bad = tmp_path / "bad.swc"
    bad.write_text("1 1 0 0\n")
    assert main(["analyse", bad, "--out", tmp_path / "o", "--reference", "none"]) == 1
    assert "expected 7 columns" in capsys.readouterr().err


def test_export_writes_every_format_and_they_read_back(tmp_path, run_dir):
    out = tmp_path / "ex"
    # the test tissue straddles x = 0, so mirror about x = 30 mm, clear of it
    argv = ["export", run_dir, "--out", out, "--mirror", "--mirror-plane-x-mm", "30"]
    assert main(argv + ["--radius-scale", "2"]) == 0
    t = read_tree_csv(out / "run.tree.csv")
    assert t.n_nodes == 10
    assert read_swc(out / "run.swc").n_nodes == 10
    orders = read_csv_table(out / "run_orders.csv")
    raw = orders["mri_emulated"] == 0
    assert orders["count"][raw].sum() == 9
    # the MRI-emulated tree's table is there too (a generated tree), and has fewer segments
    assert 0 < orders["count"][~raw].sum() <= 9
    # --mirror reflects the one-tree formats too, as second files
    for name, reader in (("run_mirrored.swc", read_swc), ("run_mirrored.tree.csv", read_tree_csv)):
        m = reader(out / name)
        assert m.n_nodes == 10
        np.testing.assert_allclose(np.sort(m.xyz_mm[:, 0]), np.sort(60.0 - t.xyz_mm[:, 0]))
    seg = read_csv_table(out / "run_segments.csv")
    mseg = read_csv_table(out / "run_mirrored_segments.csv")
    np.testing.assert_allclose(mseg["x1_mm"], 60.0 - seg["x1_mm"])
    np.testing.assert_allclose(mseg["y1_mm"], seg["y1_mm"])
    np.testing.assert_array_equal(
        mseg["territory"], np.where(seg["territory"] > 0, seg["territory"] + 3, 0)
    )
    pov = (out / "run.pov").read_text()
    assert pov.count("cylinder {") == 2 * 9  # mirrored: both copies
    assert "Width=1600" in (out / "run.ini").read_text()
    lab = np.asarray(nib.load(out / "run_territories.nii.gz").dataobj)
    assert set(np.unique(lab)) == {0, 1, 2, 3, 4, 5, 6}  # both sides, a gap between
    assert (out / "run.vtp").is_file()


def test_export_of_a_traced_swc_has_no_emulated_table_and_render_draws_a_legend(
    tmp_path, y_tree, povray_exe, capsys
):
    write_swc(y_tree, tmp_path / "T1.swc")
    out = tmp_path / "ex"
    argv = ["export", tmp_path / "T1.swc", "--out", out, "--formats", "csv,pov"]
    assert main(argv + ["--render", "--width", "320", "--height", "240"]) == 0
    orders = read_csv_table(out / "T1_orders.csv")
    assert np.all(orders["mri_emulated"] == 0)
    assert "// legend" in (out / "T1.pov").read_text()  # on by default with --render
    assert (out / "T1.png").is_file()
    assert main(argv + ["--render", "--no-legend", "--name", "bare"]) == 0
    assert "// legend" not in (out / "bare.pov").read_text()
    assert main(argv + ["--name", "scene-only"]) == 0  # without --render: off unless asked
    assert "// legend" not in (out / "scene-only.pov").read_text()


def test_export_refuses_an_unknown_format(tmp_path, run_dir, capsys):
    assert main(["export", run_dir, "--out", tmp_path / "x", "--formats", "swc,obj"]) == 2
    assert "unknown format" in capsys.readouterr().err


def test_analyse_all_brava_trees_prints_the_five_order_table_and_gamma(tmp_path, brava_cng, capsys):
    assert main(["analyse", brava_cng, "--out", tmp_path / "b", "--no-figures"]) == 0
    text = capsys.readouterr().out
    assert "62 read, 52 kept (44 with 5 orders, 8 with 6 orders)" in text
    assert "per-MDDSO-order table, 5-order trees (44)" in text
    assert "log-normal fitted to the histogram: mean 3." in text
