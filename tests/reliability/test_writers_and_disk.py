"""One writer per run directory; a full disk, a crash or a refused checkpoint is written down.

Two ``savo run`` on one ``--out`` had both run and interleaved progress.csv; ``savo run`` into
a member folder of a running ensemble had ignored its ``savo.lock``; status.json had stayed
``running`` after a full disk, a crash, a refused checkpoint or SIGTERM.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import shutil
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest

from savo_gui.cli import main
from savo_gui.core.annealer import Annealer
from savo_gui.io.lock import LOCK_FILE, DirectoryLock, LockOwner
from savo_gui.io.rundir import RunDirectory

ARGS = ["--demo", "--n-end", "64", "--steps", "1e5", "--seed", "2", "--quiet"]
ARGS += ["--set", "checkpoint_every_steps=25000"]


def _status(d: Path) -> dict:
    return json.loads((d / "status.json").read_text())


# ---------------------------------------------------------------------------- two writers
def test_a_second_savo_run_on_a_running_directory_is_refused(tmp_path, capsys):
    d = tmp_path / "run"
    cmd = [sys.executable, "-m", "savo_gui.cli", "run", *ARGS[:4], "5e7", *ARGS[5:]]
    proc = subprocess.Popen([*cmd, "--out", str(d)], stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while not (d / "progress.csv").exists():
            assert time.monotonic() < deadline and proc.poll() is None, "first run never started"
            time.sleep(0.05)
        rows_before = (d / "progress.csv").read_text().count("\n")
        code = main(["run", *ARGS[:4], "5e7", *ARGS[5:], "--out", str(d)])
        err = capsys.readouterr().err
        assert code == 2
        assert f"in use by savo run --out {d} (pid {proc.pid}" in err, err
        assert "Traceback" not in err
        assert proc.poll() is None, "the first run must go on"
    finally:
        proc.terminate()
        proc.communicate(timeout=60)
    steps = [int(r.split(",")[0]) for r in (d / "progress.csv").read_text().splitlines()[1:]]
    assert len(steps) >= rows_before - 1 and steps == sorted(set(steps)), "rows interleaved"
    assert not (d / LOCK_FILE).exists(), "the first run releases its lock when it stops"


def test_savo_run_into_a_member_folder_of_a_running_ensemble_is_refused(tmp_path, capsys):
    d = tmp_path / "ens" / "m0"
    lock = DirectoryLock(d, LockOwner.current(f"savo ensemble {tmp_path / 'ens'}"))
    lock.acquire()  # held by this (live) process, as a running ensemble holds its members
    try:
        assert main(["run", *ARGS, "--out", str(d)]) == 2
        err = capsys.readouterr().err
        assert f"in use by savo ensemble {tmp_path / 'ens'}" in err
        assert not (d / "params.toml").exists(), "nothing written into a locked folder"
    finally:
        lock.release()


def test_a_stale_lock_of_a_killed_run_is_removed_and_the_run_resumes(tmp_path, capsys):
    d = tmp_path / "run"
    assert main(["run", *ARGS, "--out", str(d)]) == 0
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    owner = LockOwner.current("savo run (killed)")
    owner = LockOwner(**{**owner.__dict__, "pid": dead.pid, "started": 1.0})
    (d / LOCK_FILE).write_text(owner.to_json())
    assert main(["run", *ARGS, "--out", str(d)]) == 0
    assert "removed a stale lock" in capsys.readouterr().err


def test_the_desktop_worker_refuses_a_directory_another_process_writes(tmp_path):
    from savo_gui.gui.anneal_worker import AnnealFailed, AnnealJob, anneal_updates
    from savo_gui.io.demo import load_demo

    demo = load_demo()
    from savo_gui.core.params import preset

    params = preset("savo-fast", n_end=64)
    rd = RunDirectory.create(tmp_path / "run", demo.tissue, demo.root_mm, params, 0)
    lock = DirectoryLock(rd.path, LockOwner.current("savo run --out elsewhere"))
    lock.acquire()
    try:
        job = AnnealJob(make_run=lambda: (rd.new_annealer(), rd), nice=0)
        gen = anneal_updates(job)
        assert next(gen).phase == "starting"
        with pytest.raises(AnnealFailed, match="in use by savo run --out elsewhere"):
            gen.send(None)
        assert not (rd.path / "progress.csv").exists()
    finally:
        lock.release()


# ---------------------------------------------------------------------------- full disk
@contextlib.contextmanager
def _small_disk(tmp_path: Path, size_kb: int):
    """A tmpfs of ``size_kb`` where the machine allows mounting one (root on Linux)."""
    mnt = tmp_path / "disk"
    mnt.mkdir()
    r = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={size_kb}k", "tmpfs", str(mnt)],
        capture_output=True,
    )
    if r.returncode != 0:
        yield None
        return
    try:
        yield mnt
    finally:
        subprocess.run(["umount", "-l", str(mnt)], check=False)


def _inject_enospc_after(monkeypatch, n_ok: int):
    """Every atomic write after the first ``n_ok`` fails as a full disk would."""
    import savo_gui.core.atomic as atomic

    orig = atomic.atomic_write
    n = {"calls": 0}

    def full(path, data, **k):
        n["calls"] += 1
        if n["calls"] > n_ok and Path(path).name == "checkpoint.npz":
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
        return orig(path, data, **k)

    monkeypatch.setattr(atomic, "atomic_write", full)
    monkeypatch.setattr("savo_gui.core.annealer.atomic_write", full)


def test_a_full_disk_fails_the_run_with_one_line_and_status_failed(tmp_path, monkeypatch, capsys):
    with _small_disk(tmp_path, 256) as mnt:
        if mnt is None:  # no tmpfs here: a full disk injected at the checkpoint's write
            _inject_enospc_after(monkeypatch, 0)
            d = tmp_path / "run"
        else:
            d = mnt / "run"
            filler = mnt / "filler"
            orig = RunDirectory.record

            def fill_disk(self, rep):  # after the first row, leave 8 kB: no checkpoint fits
                orig(self, rep)
                if not filler.exists():
                    free = shutil.disk_usage(mnt).free
                    filler.write_bytes(b"\0" * max(free - 8192, 0))

            monkeypatch.setattr(RunDirectory, "record", fill_disk)
        code = main(["run", *ARGS, "--out", str(d)])
        err = capsys.readouterr().err
        assert code == 2, err
        assert "Traceback" not in err
        line = [ln for ln in err.splitlines() if ln.startswith("savo: error:")]
        assert len(line) == 1 and "is full" in line[0] and "needs about" in line[0], err
        assert "checkpoint.npz" in line[0] or "progress.csv" in line[0] or "tree.csv" in line[0]
        st = _status(d)
        assert st["state"] == "failed" and "full" in st["message"], st
        assert not [p for p in d.iterdir() if p.name.endswith(".tmp")], "temporary files left"
        if mnt is not None:  # space freed: the same command resumes and finishes
            filler.unlink()
            monkeypatch.undo()
            assert main(["run", *ARGS, "--out", str(d)]) == 0, capsys.readouterr().err
            assert _status(d)["state"] == "finished"


# ---------------------------------------------------------------------------- status.json
def test_a_crash_in_the_engine_is_written_as_failed(tmp_path, monkeypatch, capsys):
    d = tmp_path / "run"

    def boom(self, n):
        raise RuntimeError("simulated engine fault")

    monkeypatch.setattr(Annealer, "run", boom)
    with pytest.raises(RuntimeError, match="simulated"):
        main(["run", *ARGS, "--out", str(d)])
    st = _status(d)
    assert st["state"] == "failed" and "simulated engine fault" in st["message"]
    assert not (d / LOCK_FILE).exists()


def test_a_killed_run_reads_as_interrupted_not_running(tmp_path):
    d = tmp_path / "run"
    assert main(["run", *ARGS, "--out", str(d)]) == 0
    rd = RunDirectory.open(d)
    rd.write_status("running", 50_000, "")  # what a SIGKILL leaves behind
    st = rd.status()
    assert st["state"] == "interrupted" and "rerun" in st["message"]


def _corrupt(path: Path):
    b = bytearray(path.read_bytes())
    b[len(b) // 2] ^= 0xFF
    path.write_bytes(bytes(b))


def _stopped_run(d: Path, steps: int) -> RunDirectory:
    """The run ``savo run ARGS --out d`` would make, stopped after ``steps`` steps."""
    from savo_gui.cli import build_parser
    from savo_gui.commands.run import params_from_args, tissue_and_root
    from savo_gui.io.rundir import execute

    args = build_parser().parse_args(["run", *ARGS, "--out", str(d)])
    tissue, root = tissue_and_root(args)
    rd = RunDirectory.create(d, tissue, root, params_from_args(args), args.seed)
    assert execute(rd, max_steps=steps)["state"] == "stopped"
    return rd


def test_a_refused_checkpoint_offers_the_previous_one_and_resume_from_previous_uses_it(
    tmp_path, capsys
):
    ref = tmp_path / "ref"
    assert main(["run", *ARGS, "--out", str(ref)]) == 0
    d = tmp_path / "run"
    _stopped_run(d, 60_000)  # checkpoints at 25,000, 50,000 (now .prev) and 60,000
    _corrupt(d / "checkpoint.npz")
    capsys.readouterr()
    assert main(["run", *ARGS, "--out", str(d)]) == 2
    err = capsys.readouterr().err
    assert "corrupt" in err and "--resume-from-previous" in err and "step 50,000" in err, err
    assert "Traceback" not in err
    st = _status(d)
    assert st["state"] == "failed" and "--resume-from-previous" in st["message"]
    assert main(["run", *ARGS, "--out", str(d), "--resume-from-previous"]) == 0
    err = capsys.readouterr().err
    assert "resumed from checkpoint.prev.npz at step 50,000" in err, err
    assert (d / "checkpoint.refused.npz").exists()
    assert (d / "tree.csv").read_bytes() == (ref / "tree.csv").read_bytes()


def test_a_missing_checkpoint_beside_a_previous_one_resumes_from_it_saying_so(tmp_path, capsys):
    ref = tmp_path / "ref"
    assert main(["run", *ARGS, "--out", str(ref)]) == 0
    d = tmp_path / "run"
    _stopped_run(d, 60_000)
    (d / "checkpoint.npz").unlink()  # a stop between the two renames of a checkpoint write
    capsys.readouterr()
    assert main(["run", *ARGS, "--out", str(d)]) == 0
    err = capsys.readouterr().err
    assert "checkpoint.npz is missing" in err and "step 50,000" in err, err
    assert (d / "tree.csv").read_bytes() == (ref / "tree.csv").read_bytes()


def test_a_finished_rerun_says_it_is_finished(tmp_path, capsys):
    d = tmp_path / "run"
    assert main(["run", *ARGS, "--out", str(d)]) == 0
    capsys.readouterr()
    assert main(["run", *ARGS, "--out", str(d)]) == 0
    assert "already finished at step 100,000" in capsys.readouterr().err


# ---------------------------------------------------------------------------- file modes
def test_every_file_of_a_run_follows_the_umask(tmp_path):
    old = os.umask(0o022)
    try:
        d = tmp_path / "run"
        assert main(["run", *ARGS, "--out", str(d)]) == 0
        modes = {p.name: stat.S_IMODE(p.stat().st_mode) for p in d.iterdir()}
        assert modes and all(m == 0o644 for m in modes.values()), modes
        os.umask(0o077)
        d2 = tmp_path / "private"
        assert main(["run", *ARGS, "--out", str(d2)]) == 0
        assert stat.S_IMODE((d2 / "checkpoint.npz").stat().st_mode) == 0o600
    finally:
        os.umask(old)
