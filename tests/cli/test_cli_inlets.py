"""Several inlets from the command line: ``savo run --inlet``, ``--inlet-flow``, the files of a
forest's run directory, and ``savo occlude``."""

from __future__ import annotations

import csv
import json

import nibabel as nib
import numpy as np
import pytest
import tomllib

from savo_gui.cli import main
from savo_gui.core.annealer import Annealer, check_tree_invariants
from savo_gui.core.reference import full_cost
from savo_gui.io.initial_tree import INIT_TREE_FILE, read_initial_tree
from savo_gui.io.rundir import RunDirectory
from savo_gui.io.volumes import save_labels_nifti

INLETS = [
    *("--inlet", "L", "-10", "-6", "-4"),
    *("--inlet", "R", "7", "9", "3"),
    *("--inlet", "P", "1", "1", "9"),
]
SMALL = ["--n-end", "24", "--steps", "3e4", "--seed", "2", "--quiet"]


@pytest.fixture
def labels_file(small_tissue, tmp_path):
    return str(save_labels_nifti(small_tissue, tmp_path / "labels.nii.gz"))


def _run(args, capsys):
    code = main(args)
    out = capsys.readouterr()
    return code, out.err


@pytest.fixture
def forest_run(labels_file, tmp_path, capsys):
    out = tmp_path / "forest"
    code, err = _run(
        ["run", "--tissue", labels_file, *INLETS, "--inlet-flow", "P", "5", "--out", str(out),
         *SMALL],
        capsys,
    )  # fmt: skip
    assert code == 0, err
    return out


def test_a_forest_run_directory_lists_its_inlets_and_every_term_per_inlet(forest_run, small_tissue):
    doc = tomllib.loads((forest_run / "params.toml").read_text())
    assert [i["name"] for i in doc["inlets"]] == ["L", "R", "P"]
    assert doc["inlets"][2]["flow_mode"] == "prescribed"
    assert doc["inlets"][2]["flow_ml_per_min"] == 5.0
    with (forest_run / "tree.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    roots = [r for r in rows if r["parent"] == "-1"]
    assert [r["inlet"] for r in roots] == ["L", "R", "P"]
    assert [r["node"] for r in roots] == ["0", "1", "2"]
    # every row names its inlet, and that is the inlet its parents lead to
    by_node = {r["node"]: r for r in rows}
    for r in rows:
        x = r
        while x["parent"] != "-1":
            x = by_node[x["parent"]]
        assert r["inlet"] == x["inlet"]
    cost = json.loads((forest_run / "cost.json").read_text())
    per = cost["per_inlet"]
    assert [p["name"] for p in per] == ["L", "R", "P"]
    assert sum(p["n_terminals"] for p in per) == 24
    for term in ("C_w", "C_v", "C_o"):
        assert sum(p[term] for p in per) == pytest.approx(cost[term], rel=1e-12)
    # C_s by territory: each voxel's penalty goes to the inlet feeding it, exactly
    assert sum(p["C_s"] for p in per) == cost["C_s"]
    assert sum(p["territory_voxels"] for p in per) == cost["n_tissue_voxels"]
    assert sum(p["uncovered_voxels"] for p in per) == cost["uncovered_voxels"]
    # the prescribed inlet carries its flow to one terminal
    f_term = cost["per_inlet"][0]["flow_ml_per_min"] / per[0]["n_terminals"]
    assert abs(per[2]["flow_ml_per_min"] - 5.0) <= f_term
    # the totals are the reference's of the forest in tree.csv
    parent = np.array([int(r["parent"]) for r in rows])
    xyz = np.array([[float(r[c]) for c in ("x_mm", "y_mm", "z_mm")] for r in rows])
    params = RunDirectory.open(forest_run).params
    ref = full_cost(parent, xyz * 1e-3, small_tissue, params)
    assert ref.c_s == cost["C_s"]
    assert ref.c_w == pytest.approx(cost["C_w"], rel=1e-12)
    # territories: every tissue voxel labelled by one of the three inlets, with label tables
    lab = np.asarray(nib.load(forest_run / "territories.nii.gz").dataobj)
    assert set(np.unique(lab[small_tissue.labels > 0])) <= {1, 2, 3}
    assert np.all(lab[small_tissue.labels == 0] == 0)
    names = (forest_run / "territories_itksnap.txt").read_text()
    assert all(f'"{n}"' in names for n in ("L", "R", "P"))


def test_inlet_arguments_that_cannot_work_get_one_line(labels_file, tmp_path, capsys):
    base = ["run", "--tissue", labels_file, "--out", str(tmp_path / "x"), *SMALL]
    cases = [
        (["--inlet", "A", "0", "0", "0", "--inlet", "A", "1", "1", "1"], "share the name"),
        (["--inlet", "A", "0", "zero", "0"], "three numbers"),
        (["--inlet", "A", "0", "0", "0", "--inlet-flow", "B", "5"], "no inlet named B"),
        (["--inlet", "A", "0", "0", "0", "--inlet-flow", "A", "-1"], "positive"),
        (["--inlet", "A", "0", "0", "0", "--root", "0", "0", "0"], "not both"),
        ([*INLETS[:10], "--inlet-flow", "L", "900"], "leave no tissue"),
        (["--inlet", "A", "500", "0", "0"], "outside"),
    ]
    for extra, words in cases:
        code, err = _run([*base, *extra], capsys)
        assert code == 2, (extra, err)
        assert words in err, (extra, err)
        assert "Traceback" not in err
        assert not (tmp_path / "x" / "tree.csv").exists()


def test_occlude_starts_from_the_forest_without_the_inlet_and_writes_the_shift(
    forest_run, tmp_path, capsys, small_tissue
):
    out = tmp_path / "without-L"
    code, err = _run(
        ["occlude", str(forest_run), "--inlet", "L", "--out", str(out), "--steps", "2e4",
         "--quiet"],
        capsys,
    )  # fmt: skip
    assert code == 0, err
    rd = RunDirectory.open(out)
    assert [i.name for i in rd.inlets] == ["R", "P"]
    # the start: a valid two-inlet forest whose terminals are the first run's, where they were
    start = read_initial_tree(out / INIT_TREE_FILE)
    check_tree_invariants(start.parent, start.child, start.nterm, 24, 2)
    first = Annealer.from_checkpoint(
        forest_run / "checkpoint.npz", small_tissue, RunDirectory.open(forest_run).params
    ).best_arrays()
    assert np.array_equal(start.pos[24:], first.pos[24:])
    # P stays prescribed at its flow, so it keeps its terminals through the occlusion
    assert start.nterm[1] == first.nterm[2]
    before = np.asarray(nib.load(forest_run / "territories.nii.gz").dataobj)
    shift = np.asarray(nib.load(out / "territory_shift.nii.gz").dataobj)
    # every voxel L fed has a new supplier, named by its label in the new run (1 R, 2 P)
    assert np.all(shift[before == 1] > 0)
    with (out / "territory_shift.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    moved = sum(float(r["volume_ml"]) for r in rows if r["changed"] == "True")
    assert moved == pytest.approx(np.count_nonzero(shift) * small_tissue.voxel_volume_m3 * 1e6)
    assert {r["inlet_after"] for r in rows} <= {"R", "P"}
    path = np.asarray(nib.load(out / "feed_path_mm.nii.gz").dataobj)
    assert np.all(path[small_tissue.labels > 0] > 0)


def test_occlude_refuses_an_unknown_inlet_or_a_flow_above_the_inlets(forest_run, tmp_path, capsys):
    for extra, words in (
        (["--inlet", "X"], "no inlet named 'X'"),
        (["--inlet", "P", "--flow-ml-min", "1000"], "must be less"),
    ):
        code, err = _run(["occlude", str(forest_run), *extra, "--out", str(tmp_path / "o")],
                         capsys)  # fmt: skip
        assert code == 2 and words in err, err
