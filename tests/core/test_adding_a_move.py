"""Adding a move kind touches the registry and its kernel, nothing else.

``docs/examples/add-a-move.diff`` (shown in docs/architecture.md, "Adding a move") is applied
to a copy of the package; an anneal with the new kind's weight above 0 then proposes it,
reports its acceptance in progress.csv and leaves a valid tree. If the diff stops applying or
a new kind needs changes elsewhere, this fails.
"""

from __future__ import annotations

import csv
import os
import shutil
import subprocess
import sys
from pathlib import Path

from savo_gui.io.treecsv import read_tree_csv

ROOT = Path(__file__).resolve().parents[2]
DIFF = ROOT / "docs" / "examples" / "add-a-move.diff"


def test_the_documented_example_move_works_with_no_other_change(tmp_path):
    copy = tmp_path / "src"
    copy.mkdir()
    shutil.copytree(
        ROOT / "savo_gui", copy / "savo_gui", ignore=shutil.ignore_patterns("__pycache__")
    )
    (copy / "resources").symlink_to(ROOT / "resources")
    r = subprocess.run(
        ["git", "apply", "--verbose", str(DIFF)], cwd=copy, capture_output=True, text=True
    )
    assert r.returncode == 0, r.stderr
    touched = {ln.split()[2] for ln in r.stderr.splitlines() if ln.startswith("Applied patch")}
    assert touched <= {
        "savo_gui/core/registry.py",
        "savo_gui/core/proposals.py",
        "savo_gui/core/params.py",
    }, touched
    out = tmp_path / "run"
    env = {**os.environ, "PYTHONPATH": str(copy)}
    cmd = [sys.executable, "-m", "savo_gui.cli", "run", "--demo", "--n-end", "32"]
    cmd += ["--steps", "2e4", "--set", "w_bif_centroid=0.3", "--out", str(out), "--quiet"]
    r = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    with open(out / "progress.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    rates = [float(row["acc_bif_centroid"]) for row in rows]
    assert rates and all(0.0 <= a <= 1.0 for a in rates)
    assert any(a > 0 for a in rates), "the new kind was proposed but never accepted"
    tree = read_tree_csv(out / "tree.csv")  # one rooted tree, or TreeCSVError
    assert tree.n_nodes == 64 and int(tree.n_terminals[0]) == 32
