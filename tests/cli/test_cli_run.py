"""``savo run`` writes the run-directory contract; bad arguments get one clear line."""

from __future__ import annotations

import json

import numpy as np
import pytest
import tomllib

from savo_gui.cli import main
from savo_gui.core.params import Params
from savo_gui.core.reference import full_cost
from savo_gui.io.rundir import RunDirectory, execute
from savo_gui.io.treecsv import read_tree_csv
from savo_gui.io.volumes import load_labels_nifti, save_labels_nifti

ROOT = ["--root", "-10", "-6", "-4"]


@pytest.fixture
def labels_file(small_tissue, tmp_path):
    return str(save_labels_nifti(small_tissue, tmp_path / "labels.nii.gz"))


def _run(args, capsys):
    code = main(args)
    out = capsys.readouterr()
    return code, out.out, out.err


def test_savo_run_writes_every_file_of_the_contract(labels_file, tmp_path, capsys):
    out = tmp_path / "run"
    code, _, err = _run(
        [
            "run",
            "--tissue",
            labels_file,
            *ROOT,
            "--out",
            str(out),
            "--n-end",
            "16",
            "--steps",
            "2e4",
            "--seed",
            "3",
            "--quiet",
            "--set",
            "init_swaps_per_node=20",
        ],
        capsys,
    )
    assert code == 0, err
    for f in (
        "params.toml",
        "tissue.nii.gz",
        "tree.csv",
        "cost.json",
        "progress.csv",
        "checkpoint.npz",
        "status.json",
    ):
        assert (out / f).exists(), f
    doc = tomllib.loads((out / "params.toml").read_text())
    assert doc["params"]["n_end"] == 16 and doc["run"]["seed"] == 3
    assert doc["run"]["root_mm"] == [-10.0, -6.0, -4.0]
    params = Params.from_dict(doc["params"])
    # a reviewer recomputes every term from tree.csv + tissue.nii.gz + params.toml alone
    tissue = load_labels_nifti(out / "tissue.nii.gz")
    tree = read_tree_csv(out / "tree.csv")
    ref = full_cost(tree.parent, tree.xyz_mm * 1e-3, tissue, params)
    cost = json.loads((out / "cost.json").read_text())
    assert cost["C_s"] == ref.c_s
    for k, v in (("C_w", ref.c_w), ("C_v", ref.c_v), ("C_o", ref.c_o)):
        assert cost[k] == pytest.approx(v, rel=1e-12)
    # tree invariants from the file: binary, flows conserved, radii law
    n = len(tree.parent)
    assert n == 32 and tree.parent[0] == -1 and tree.n_terminals[0] == 16
    kids = {i: np.flatnonzero(tree.parent == i) for i in range(n)}
    for i in range(1, n):
        if len(kids[i]):
            assert len(kids[i]) == 2
            assert tree.n_terminals[i] == tree.n_terminals[kids[i]].sum()
            assert tree.radius_mm[i] ** 3.2 == pytest.approx((tree.radius_mm[kids[i]] ** 3.2).sum())
    rows = (out / "progress.csv").read_text().splitlines()
    assert rows[0].startswith("step,temperature,cost_total,best_total")
    assert int(rows[-1].split(",")[0]) == 20000
    assert json.loads((out / "status.json").read_text())["state"] == "finished"


def test_an_interrupted_run_resumed_by_rerunning_ends_bit_identical(small_tissue, tmp_path):
    p = Params(
        n_end=16,
        steps=30_000,
        checkpoint_every_steps=4_000,
        init_swaps_per_node=20,
        t_init=1e3,
        t_final=1e-6,
    )
    whole = RunDirectory.create(tmp_path / "whole", small_tissue, (-10, -6, -4), p, 1)
    execute(whole, chunk_steps=1500)
    cut = RunDirectory.create(tmp_path / "cut", small_tissue, (-10, -6, -4), p, 1)
    res = execute(cut, chunk_steps=1500, max_steps=9_000)  # stopped between checkpoints
    assert res["state"] == "stopped"
    again = RunDirectory.open(tmp_path / "cut")
    execute(again, chunk_steps=700)
    assert (tmp_path / "whole" / "tree.csv").read_bytes() == (
        tmp_path / "cut" / "tree.csv"
    ).read_bytes()
    assert json.loads((tmp_path / "whole" / "cost.json").read_text()) == json.loads(
        (tmp_path / "cut" / "cost.json").read_text()
    )


def _params_of(argv):
    import argparse

    from savo_gui.commands.run import add_param_arguments, params_from_args

    ap = argparse.ArgumentParser()
    add_param_arguments(ap)
    return params_from_args(ap.parse_args(argv))


def test_the_default_preset_is_the_benchmarks_winner_and_paper_is_one_flag_away():
    from savo_gui.core.params import DEFAULT_PRESET, preset

    assert DEFAULT_PRESET == "savo-fast"
    assert _params_of([]) == preset("savo-fast")
    assert _params_of(["--preset", "paper"]) == Params()
    # savo-fast's schedule is per terminal: another N_end scales the steps, --steps wins
    p = _params_of(["--n-end", "1000"])
    assert (p.n_end, p.steps, p.init_tree) == (1000, 42_500_000, "constructive")
    assert _params_of(["--n-end", "1000", "--steps", "3e6"]).steps == 3_000_000
    # the paper's S is fixed whatever N_end
    assert _params_of(["--preset", "paper", "--n-end", "1000"]).steps == Params().steps


def test_a_run_directory_holding_another_run_is_not_overwritten(small_tissue, tmp_path):
    p = Params(n_end=8, steps=100, init_swaps_per_node=5)
    RunDirectory.create(tmp_path / "r", small_tissue, (-10, -6, -4), p, 1)
    from savo_gui.io.rundir import RunDirError

    with pytest.raises(RunDirError, match="different run"):
        RunDirectory.create(tmp_path / "r", small_tissue, (-10, -6, -4), p.replace(gamma=3.0), 1)


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--n-end", "1"], "n_end must be at least 2"),
        (["--set", "gamma=-3"], "gamma must be at least"),
        (["--root", "500", "0", "0"], "outside"),
        (["--config", "/nonexistent/p.toml"], "no such parameter file"),
    ],
)
def test_bad_arguments_get_one_clear_line_and_a_nonzero_exit(
    labels_file, tmp_path, capsys, extra, message
):
    args = ["run", "--tissue", labels_file, "--out", str(tmp_path / "o"), "--steps", "100"]
    if "--root" not in extra:
        args += ROOT
    code, _, err = _run(args + extra, capsys)
    assert code != 0
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and "error" in lines[0] and message in lines[0], err


def test_a_file_that_is_not_an_image_is_named_in_the_error(tmp_path, capsys):
    bad = tmp_path / "notes.nii.gz"
    bad.write_text("hello")
    code, _, err = _run(["run", "--tissue", str(bad), *ROOT, "--out", str(tmp_path / "o")], capsys)
    assert code == 2 and "notes.nii.gz" in err and "Traceback" not in err


def test_missing_out_is_refused_by_the_parser(capsys):
    with pytest.raises(SystemExit) as e:
        main(["run", "--demo"])
    assert e.value.code == 2
    assert "--out" in capsys.readouterr().err


def test_savo_version_prints_the_version(capsys):
    with pytest.raises(SystemExit):
        main(["--version"])
    assert "savo 0.1.0" in capsys.readouterr().out
