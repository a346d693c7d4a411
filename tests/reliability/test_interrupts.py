"""A stop, wherever it lands, loses nothing and changes nothing.

The way it failed: ``savo run --demo --n-end 64`` stopped by Ctrl-C while a chunk crossed a
neighbour-table rebuild, then rerun, gave another tree than the uninterrupted run (7 of 7
such stops). Here SIGINT (and SIGTERM) is delivered *inside* every kind of boundary of the
engine's bookkeeping (the constructive initial tree, the schedule probes, a resync, a
neighbour-table rebuild, a progress row, a checkpoint write, between chunks), the command is
rerun, and the final files must equal the uninterrupted run's byte for byte.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest

import savo_gui.core.annealer as annealer_mod
from savo_gui.cli import main
from savo_gui.core.annealer import Annealer
from savo_gui.io.rundir import RunDirectory

#: the default preset (local swaps: a neighbour table rebuilt every 250 N_end = 16,000 steps),
#: checkpoints (and resyncs) every 25,000 steps, chunks of 10,000: every boundary is crossed
ARGS = ["--demo", "--n-end", "64", "--steps", "1e5", "--seed", "1", "--quiet"]
ARGS += ["--set", "checkpoint_every_steps=25000"]


def _files(d):
    return {f: (d / f).read_bytes() for f in ("tree.csv", "cost.json")}


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The uninterrupted run's final files."""
    d = tmp_path_factory.mktemp("ref") / "run"
    assert main(["run", *ARGS, "--out", str(d)]) == 0
    return _files(d), d


def _signal_inside(monkeypatch, owner, name, call, signum=signal.SIGINT):
    """Make the ``call``-th call of ``owner.name`` deliver ``signum`` to this process as it
    starts (the handler runs in the middle of that function's work)."""
    orig = getattr(owner, name)
    n = {"calls": 0}

    def wrapped(*a, **k):
        n["calls"] += 1
        if n["calls"] == call:
            os.kill(os.getpid(), signum)
        return orig(*a, **k)

    monkeypatch.setattr(owner, name, wrapped)
    return n


BOUNDARIES = {
    # (object, attribute, which call): the first _neighbours / _resync is the initial one
    "constructive initial tree": (annealer_mod, "constructive_tree", 1),
    "schedule probes": (Annealer, "_measure_schedule", 1),
    "neighbour-table rebuild": (Annealer, "_neighbours", 2),
    "second rebuild": (Annealer, "_neighbours", 4),
    "resync of the cost sums": (Annealer, "_resync", 2),
    "progress row": (RunDirectory, "record", 3),
    "checkpoint write": (Annealer, "save_checkpoint", 1),
    "between chunks": (Annealer, "run", 5),
}


@pytest.mark.parametrize("where", list(BOUNDARIES))
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_stop_at_any_boundary_resumes_to_the_uninterrupted_tree(
    where, signum, reference, tmp_path, monkeypatch, capsys
):
    ref_files, _ = reference
    d = tmp_path / "run"
    owner, name, call = BOUNDARIES[where]
    hits = _signal_inside(monkeypatch, owner, name, call, signum)
    code = main(["run", *ARGS, "--out", str(d)])
    err = capsys.readouterr().err
    assert hits["calls"] >= call, f"the {where} was never reached"
    assert code == (130 if signum == signal.SIGINT else 143), err
    assert "Traceback" not in err
    st = json.loads((d / "status.json").read_text())
    assert st["state"] == "stopped", st
    assert signal.Signals(signum).name in st["message"]
    stopped_at = st["step"]
    if stopped_at > 0:  # the interrupted chunk's row is there
        rows = (d / "progress.csv").read_text().splitlines()[1:]
        assert int(rows[-1].split(",")[0]) == stopped_at
    monkeypatch.undo()
    assert main(["run", *ARGS, "--out", str(d)]) == 0
    err = capsys.readouterr().err
    if stopped_at > 0:
        assert f"resuming {d} from step {stopped_at:,}" in err
    assert _files(d) == ref_files, f"a stop in the {where} changed the result"
    steps = [int(r.split(",")[0]) for r in (d / "progress.csv").read_text().splitlines()[1:]]
    assert steps == sorted(set(steps)) and steps[-1] == 100_000


def test_a_second_signal_quits_at_once_and_the_last_checkpoint_still_resumes_exactly(
    reference, tmp_path, monkeypatch, capsys
):
    ref_files, _ = reference
    d = tmp_path / "run"
    orig = Annealer._neighbours
    n = {"calls": 0}

    def twice(self):  # two Ctrl-C during the second rebuild
        n["calls"] += 1
        if n["calls"] == 3:
            os.kill(os.getpid(), signal.SIGINT)
            os.kill(os.getpid(), signal.SIGINT)
        return orig(self)

    monkeypatch.setattr(Annealer, "_neighbours", twice)
    assert main(["run", *ARGS, "--out", str(d)]) == 130
    assert "stopped at once" in capsys.readouterr().err
    assert json.loads((d / "status.json").read_text())["state"] == "stopped"
    monkeypatch.undo()
    assert main(["run", *ARGS, "--out", str(d)]) == 0
    assert _files(d) == ref_files


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_real_signal_to_savo_run_stops_gracefully(signum, reference, tmp_path):
    """The signal from outside, as a shell (Ctrl-C) or a batch system (SIGTERM) sends it."""
    _, ref_dir = reference
    d = tmp_path / "run"
    cmd = [sys.executable, "-m", "savo_gui.cli", "run", *ARGS[:4], "2e7", *ARGS[5:]]
    cmd += ["--out", str(d)]
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            p = d / "progress.csv"
            if p.exists() and len(p.read_text().splitlines()) >= 3:
                break
            time.sleep(0.05)
        else:
            pytest.fail("savo run wrote no progress")
        os.kill(proc.pid, signum)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 128 + signum, err
    assert "Traceback" not in err and "checkpoint saved" in err
    st = json.loads((d / "status.json").read_text())
    assert st["state"] == "stopped" and signal.Signals(signum).name in st["message"]
    assert (d / "checkpoint.npz").exists() and (d / "tree.csv").exists()


def test_sigterm_to_savo_ensemble_stops_its_members_gracefully(tmp_path):
    out = tmp_path / "ens"
    cmd = [sys.executable, "-m", "savo_gui.cli", "ensemble", "--demo", "--seeds", "0-1"]
    cmd += ["--n-end", "64", "--steps", "3e7", "--workers", "1", "--dashboard", "none"]
    cmd += ["--quiet", "--out", str(out)]
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        deadline = time.monotonic() + 180
        while not any(p.stat().st_size > 300 for p in out.rglob("progress.csv")):
            assert time.monotonic() < deadline and proc.poll() is None, "no member started"
            time.sleep(0.1)
        os.kill(proc.pid, signal.SIGTERM)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 143, err
    assert "stopped by SIGTERM" in err and "Traceback" not in err
    states = {
        json.loads(p.read_text())["state"] for p in out.rglob("status.json") if p.parent != out
    }
    assert "stopped" in states and states <= {"stopped", "created"}, states
    assert not list(out.rglob("savo.lock"))
