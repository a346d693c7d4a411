"""``savo bench --quality``: curves and tables of every method, the baseline scored by the
project's own cost code, files written; a tiny tree and budget (a benchmark is never timed in
a test)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from savo_gui.cli import main
from savo_gui.commands import quality as Q
from savo_gui.core.annealer import Annealer
from savo_gui.core.params import Params
from savo_gui.io.rundir import score_tree
from savo_gui.io.treecsv import write_tree_csv

ROOT = (-10.0, -6.0, -4.0)


def test_quality_benchmark_records_each_methods_best_terms_and_scores_the_baseline(
    small_tissue, tmp_path
):
    # a "baseline" tree of the same size, scored by the same reference code
    base = Annealer(small_tissue, ROOT, Params(n_end=16, steps=2000), seed=9)
    base.run(2000)
    csv = tmp_path / "base.csv"
    write_tree_csv(base.best_tree(), csv)
    res = Q.quality_benchmark(
        small_tissue, np.asarray(ROOT), 16, 3000, ["paper", "savo-fast"], 30.0, "cpu", 1, csv,
        n_points=4, tree_dir=tmp_path,
    )  # fmt: skip
    want = score_tree(base.best_tree(), small_tissue, Params(n_end=16))
    assert res["baseline"]["C_s"] == want["C_s"]
    assert res["baseline"]["A_wv(C_w+C_v)"] == want["weighted"]["A_wv(C_w+C_v)"]
    for name in ("paper", "savo-fast"):
        r = res["methods"][name]
        assert r["finished_schedule"] and r["steps_done"] == 3000
        assert len(r["curve"]) >= 2
        wall = [p["wall_s"] for p in r["curve"]]
        assert wall == sorted(wall)
        # the engine's running best equals the reference scoring of the written tree
        assert r["rescored"]["C_s"] == r["best"]["C_s"]
        assert r["rescored"]["uncovered_voxels"] == r["best"]["uncovered_voxels"]
        assert r["rescored"]["A_wv(C_w+C_v)"] == pytest.approx(r["best"]["A_wv(C_w+C_v)"])
        assert (tmp_path / f"tree-{name}.csv").exists()
    png = Q.plot(res, tmp_path / "q.png")
    assert png.stat().st_size > 10_000


def test_savo_bench_quality_prints_a_table_and_writes_json_and_png(tmp_path, capsys):
    rc = main([
        "bench", "--quality", "--demo", "--n-end", "24", "--steps", "4000",
        "--methods", "paper,savo-fast", "--budget-s", "20", "--clock", "cpu",
        "--points", "3", "--no-rescore", "--out", str(tmp_path),
    ])  # fmt: skip
    assert rc == 0
    out = capsys.readouterr().out
    assert "savo-fast" in out and "A_wv(Cw+Cv)" in out
    res = json.loads((tmp_path / "quality.json").read_text())
    assert set(res["methods"]) == {"paper", "savo-fast"}
    assert (tmp_path / "quality.png").exists()


def test_an_unknown_method_is_refused(tmp_path, capsys):
    rc = main(["bench", "--quality", "--demo", "--methods", "magic", "--out", str(tmp_path)])
    assert rc == 2
    assert "unknown method" in capsys.readouterr().err


def test_a_run_shorter_than_its_budget_still_gets_its_points_and_the_same_tree(small_tissue):
    # 300,000 steps take well under a second; a 600 s budget must not leave the curve with a
    # start and an end only (the time to beat is read off it)
    p = Params(n_end=16, steps=300_000)
    r = Q.run_method(small_tissue, np.asarray(ROOT), p, 3, 600.0, "cpu", 20, False)
    assert r["finished_schedule"] and len(r["curve"]) >= 8  # three before the horizon
    steps = [q["step"] for q in r["curve"]]
    assert steps == sorted(set(steps))
    # however the run is cut into chunks, the anneal is the same
    ann = Annealer(small_tissue, ROOT, p, seed=3)
    ann.run(300_000)
    best = ann.best_costs()
    assert r["best"]["C_s"] == best.c_s
    assert r["best"]["A_wv(C_w+C_v)"] == pytest.approx(p.a_wv * (best.c_w + best.c_v), rel=1e-12)
