"""``savo run --init-tree`` and ``--fixed-terminals``: a run starts from another tool's tree
(its terminal count and root), keeps it in the run directory, resumes from it, and with fixed
terminals leaves every terminal exactly where it was; the suite benchmark in a tiny run."""

from __future__ import annotations

import json

import numpy as np
import pytest

from savo_gui.cli import main
from savo_gui.commands import suite as S
from savo_gui.core.annealer import Annealer
from savo_gui.core.params import Params
from savo_gui.io.initial_tree import INIT_TREE_FILE, read_initial_tree
from savo_gui.io.rundir import RunDirectory
from savo_gui.io.swc import write_swc
from savo_gui.io.treecsv import read_tree_csv, write_tree_csv
from savo_gui.io.volumes import save_labels_nifti
from savo_gui.model.tree import VascularTree

ROOT = (-9.863, -5.709, -3.827)


@pytest.fixture
def other_tree(small_tissue, tmp_path):
    """A 12-terminal tree grown elsewhere, with a trifurcation and a chain point, as SWC."""
    ann = Annealer(small_tissue, ROOT, Params(n_end=12, steps=2000), seed=3)
    ann.run(2000)
    nodes = ann.best_tree().node_table()
    parent = nodes.parent.copy()
    # a terminal hung from its grandparent: a trifurcation, and its parent a chain point
    v = next(v for v in range(12, 24) if parent[parent[v]] > 0)
    parent[v] = parent[parent[v]]
    t = VascularTree(nodes.xyz_mm, parent, nodes.radius_mm, ids=nodes.node, name="other")
    assert t.n_children.max() == 3 and np.count_nonzero(t.n_children[1:] == 1) == 1
    return write_swc(t, tmp_path / "other.swc"), t


def _terminals(path):
    nodes = read_tree_csv(path).node_table()
    n = len(nodes.node) // 2
    return nodes.xyz_mm[n:]


@pytest.mark.parametrize("fixed", [True, False])
def test_a_run_from_another_tree_keeps_its_terminals_fixed_or_moves_them(
    small_tissue, other_tree, tmp_path, capsys, fixed
):
    labels = save_labels_nifti(small_tissue, tmp_path / "labels.nii.gz")
    src, tree = other_tree
    out = tmp_path / "run"
    args = ["run", "--tissue", str(labels), "--init-tree", str(src), "--steps", "20000",
            "--seed", "2", "--out", str(out), "--quiet"]  # fmt: skip
    assert main(args + (["--fixed-terminals"] if fixed else [])) == 0
    err = capsys.readouterr().err
    assert "12 terminals kept" in err and "1 point along unbranched vessels removed" in err
    rd = RunDirectory.open(out)
    assert rd.params.n_end == 12 and np.allclose(rd.root_mm, ROOT)
    assert rd.params.terminal_positions == ("fixed" if fixed else "free")
    init = read_initial_tree(out / INIT_TREE_FILE)
    ck = Annealer.read_checkpoint(out / "checkpoint.npz")
    for kind in ("tree", "best"):  # the engine's own arrays (metres): bit for bit
        same = np.array_equal(ck[f"{kind}_pos"][12:], init.pos[12:])
        assert same == fixed
    assert np.array_equal(ck["tree_pos"][0], init.pos[0])
    got = _terminals(out / "tree.csv")
    assert np.allclose(got, tree.xyz_mm[tree.is_terminal], rtol=0, atol=1e-12) == fixed


def test_a_warm_started_run_resumes_from_its_own_copy_of_the_tree(
    small_tissue, other_tree, tmp_path, capsys
):
    labels = save_labels_nifti(small_tissue, tmp_path / "labels.nii.gz")
    src, _ = other_tree
    a, b = tmp_path / "a", tmp_path / "b"
    base = ["run", "--tissue", str(labels), "--init-tree", str(src), "--steps", "6000",
            "--seed", "4", "--fixed-terminals", "--quiet", "--set",
            "checkpoint_every_steps=3000"]  # fmt: skip
    assert main([*base, "--out", str(a)]) == 0
    # b: stopped after the first checkpoint, the source file gone, then resumed
    rd = RunDirectory.create(b, small_tissue, ROOT, RunDirectory.open(a).params, 4)
    (b / INIT_TREE_FILE).write_bytes((a / INIT_TREE_FILE).read_bytes())
    ann = rd.new_annealer()
    ann.run(3000)
    ann.save_checkpoint(rd.checkpoint_path)
    src.unlink()
    assert main(["run", "--tissue", str(labels), "--root", *map(str, ROOT), "--n-end", "12",
                 "--steps", "6000", "--seed", "4", "--fixed-terminals", "--quiet", "--set",
                 "checkpoint_every_steps=3000", "--out", str(b)]) == 0  # fmt: skip
    assert (a / "tree.csv").read_text() == (b / "tree.csv").read_text()


def test_init_tree_with_another_n_end_is_refused(small_tissue, other_tree, tmp_path, capsys):
    labels = save_labels_nifti(small_tissue, tmp_path / "labels.nii.gz")
    src, _ = other_tree
    code = main(["run", "--tissue", str(labels), "--init-tree", str(src), "--n-end", "30",
                 "--out", str(tmp_path / "r"), "--quiet"])  # fmt: skip
    assert code == 2
    assert "has 12 terminals" in capsys.readouterr().err


def test_the_suite_benchmark_judges_each_claim_in_a_tiny_run(tmp_path):
    tissue = S.make_tissue("white-slab")
    root = np.asarray(S.SUITE["white-slab"].root_mm)
    base = Annealer(tissue, root, Params(n_end=16, steps=3000), seed=9)
    base.run(3000)
    csv = write_tree_csv(base.best_tree(), tmp_path / "cco.csv")
    res = S.suite_benchmark(["white-slab"], budget_s=30, seed=1, n_end=16, steps=4000,
                            n_points=3, baselines={"white-slab": csv})  # fmt: skip
    rec = res["tissues"]["white-slab"]
    b = rec["baseline"]
    assert set(rec["methods"]) == set(S.suite_methods())
    for r in rec["methods"].values():
        assert r["steps_done"] == 4000
        assert r["rescored"]["C_s"] == r["best"]["C_s"]
        assert r["rescored"]["A_wv(C_w+C_v)"] == pytest.approx(r["best"]["A_wv(C_w+C_v)"])
    # the warm starts begin at the baseline tree, scored alike by the engine and the reference
    for m in ("cco-fixed", "cco-free"):
        first = rec["methods"][m]["curve"][0]
        assert first["C_s"] == b["C_s"]
        assert first["A_wv(C_w+C_v)"] == pytest.approx(b["A_wv(C_w+C_v)"], rel=1e-9)
    # fixed terminals: the supply never changes
    assert {p["C_s"] for p in rec["methods"]["cco-fixed"]["curve"]} == {b["C_s"]}
    c = rec["claims"]
    assert c["a"] == (rec["methods"]["savo-fast"]["rescored"]["C_s"] < b["C_s"])
    assert c["b"] == (
        rec["methods"]["cco-fixed"]["rescored"]["A_wv(C_w+C_v)"] < b["A_wv(C_w+C_v)"] * S._BELOW
    )
    # the exclusion ceiling: the same supply, C_o never above CCO's, so "every term" is judged
    ceil = rec["methods"]["cco-fixed-ceiling"]
    assert {p["C_s"] for p in ceil["curve"]} == {b["C_s"]}
    assert ceil["rescored"]["C_o"] <= b["C_o"] * (1 + 1e-9)
    assert c["b_every_term"] == (ceil["rescored"]["A_wv(C_w+C_v)"] < b["A_wv(C_w+C_v)"] * S._BELOW)
    table = S.suite_tissue_table("white-slab", rec)
    assert table.count("\n|") == 3 + len(rec["methods"])  # header, rule, CCO, methods
    # a suite run in parts: a second part's methods lay over the first's, claims judged again
    part = S.suite_benchmark(["white-slab"], budget_s=30, seed=2, n_end=16, steps=2000,
                             n_points=3, baselines={"white-slab": csv},
                             methods=["savo-fast"])  # fmt: skip
    merged = S.merge_suite(res, part)
    m = merged["tissues"]["white-slab"]
    assert m["methods"]["savo-fast"]["steps_done"] == 2000
    assert m["methods"]["cco-fixed"] == rec["methods"]["cco-fixed"]
    assert m["claims"]["a"] == (m["methods"]["savo-fast"]["rescored"]["C_s"] < b["C_s"])
    claims = S.suite_claims_table(merged)
    assert claims.count("\n") == 2 and "| white-slab | 16 |" in claims


def test_the_suite_refuses_an_unknown_method(capsys):
    code = main(["bench", "--quality", "--suite", "--suite-methods", "savo-fast,nonsense"])
    assert code == 2
    err = capsys.readouterr().err
    assert "unknown suite method(s) nonsense" in err and "cco-fixed-ceiling" in err


def test_the_suite_grows_a_missing_baseline_with_its_script(tmp_path, monkeypatch, capsys):
    # the script's contract, without svv: it is called with the tissue's name and writes
    # $SAVO_SUITE_RESULTS/NAME/svv-tree.csv
    tissue = S.make_tissue("white-slab")
    base = Annealer(tissue, np.asarray(S.SUITE["white-slab"].root_mm), Params(n_end=16, steps=2000))
    base.run(2000)
    made = write_tree_csv(base.best_tree(), tmp_path / "made.csv")
    fake = tmp_path / "fake_svv.sh"
    fake.write_text(
        'mkdir -p "$SAVO_SUITE_RESULTS/$1"\n'
        f'cp {made} "$SAVO_SUITE_RESULTS/$1/svv-tree.csv"\n'
        'echo "grew $1 with $SAVO_PYTHON"\n'
    )
    monkeypatch.setattr(S, "SVV_SCRIPT", fake)
    results = tmp_path / "results"
    res = S.suite_benchmark(["white-slab"], budget_s=30, seed=1, n_end=16, steps=1000,
                            n_points=2, results=results, methods=["savo-fast"],
                            grow_missing=True)  # fmt: skip
    assert (results / "white-slab" / "svv-tree.csv").read_bytes() == made.read_bytes()
    assert res["tissues"]["white-slab"]["baseline"]["n_end"] == 16
    # a script that fails: one clear line from the command, its last lines, no traceback
    fake.write_text('echo "pip: no matching distribution for svv"; exit 1\n')
    code = main(["bench", "--quality", "--suite", "--suite-tissues", "torus", "--grow-missing",
                 "--suite-results", str(results), "--out", str(tmp_path / "o")])  # fmt: skip
    assert code == 1
    err = capsys.readouterr().err
    assert "growing torus's CCO baseline failed" in err and "no matching distribution" in err


def test_savo_bench_suite_in_two_parts_merges_them(tmp_path):
    out = tmp_path / "suite"
    args = ["bench", "--quality", "--suite", "--suite-tissues", "white-slab", "--n-end", "16",
            "--steps", "2000", "--budget-s", "30", "--points", "2", "--out", str(out)]  # fmt: skip
    assert main([*args, "--suite-methods", "savo-fast"]) == 0
    assert main([*args, "--suite-methods", "savo-fast-no-exclusion", "--merge"]) == 0
    res = json.loads((out / "suite.json").read_text())
    methods = res["tissues"]["white-slab"]["methods"]
    assert set(methods) == {"savo-fast", "savo-fast-no-exclusion"}
    assert all("commit" in m and "load_average" in m for m in methods.values())
    md = (out / "suite.md").read_text()
    assert "### The claims" in md and "| white-slab | 256 |" in md
    # without --merge a part replaces the file
    assert main([*args, "--suite-methods", "savo-fast"]) == 0
    res = json.loads((out / "suite.json").read_text())
    assert set(res["tissues"]["white-slab"]["methods"]) == {"savo-fast"}
