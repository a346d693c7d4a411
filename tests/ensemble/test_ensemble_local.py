"""An ensemble on a LocalCluster of 2 workers: ordinary run directories, bit-identical to
``savo run``; reruns resume; failing members fail alone; folders are locked."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from conftest import tiny_spec

from savo_gui.ensemble import EnsembleError, LockHeld, run_ensemble
from savo_gui.ensemble.member import run_member
from savo_gui.io.lock import DirectoryLock, LockOwner
from savo_gui.io.rundir import RunDirectory, execute

pytestmark = pytest.mark.timeout(180)


def _reference(tmp_path, spec):
    """Every member run alone in this process, as ``savo run`` would: name -> tree.csv."""
    out = {}
    for m in spec.members():
        if m.params is None:
            continue
        rd = RunDirectory.create(
            tmp_path / "ref" / m.name, spec.tissue, spec.root_mm, m.params, m.seed
        )
        execute(rd)
        out[m.name] = (rd.path / "tree.csv").read_bytes()
    return out


def _trees(out, spec):
    return {
        m.name: (out / m.relpath / "tree.csv").read_bytes()
        for m in spec.members()
        if (out / m.relpath / "tree.csv").exists()
    }


def test_members_are_run_directories_bit_identical_to_savo_run(
    small_tissue, tmp_path, local_client
):
    spec = tiny_spec(small_tissue, seeds=[0, 1], sweep={"gamma": [3.0, 3.2]})
    seen = []
    out = run_ensemble(spec, tmp_path / "ens", local_client, on_progress=seen.append)
    assert out.complete and out.finished == 4 and not out.notes
    assert _trees(tmp_path / "ens", spec) == _reference(tmp_path, spec)
    for m in spec.members():
        rd = RunDirectory.open(tmp_path / "ens" / m.relpath)
        assert rd.params.gamma == m.overrides["gamma"] and rd.seed == m.seed
        assert rd.status()["state"] == "finished"
        assert rd.read_tree().n_nodes == 2 * 24
    assert seen[-1].finished == 4 and seen[-1].steps_done == seen[-1].steps_total == 400_000
    summary = (tmp_path / "ens" / "summary.csv").read_text().splitlines()
    assert len(summary) == 5 and all(",finished," in row for row in summary[1:])
    assert (tmp_path / "ens" / "ensemble.toml").exists()
    assert (tmp_path / "ens" / "best.csv").read_text().count("\n") == 3
    assert not list((tmp_path / "ens").rglob("savo.lock")), "locks are released at the end"


def test_a_rerun_skips_finished_members_and_resumes_the_others_bit_identical(
    small_tissue, tmp_path, local_client
):
    spec = tiny_spec(small_tissue, seeds=[0, 1, 2])
    ens = tmp_path / "ens"
    first = run_ensemble(spec, ens, local_client, max_member_steps=30_000)
    assert [r.state for r in first.rows] == ["stopped"] * 3 and not first.complete
    assert all(r.step == 30_000 for r in first.rows)
    done = spec.members()[1]  # one member runs to its end elsewhere meanwhile
    execute(RunDirectory.open(ens / done.relpath))
    stamp = (ens / done.relpath / "checkpoint.npz").stat().st_mtime_ns

    second = run_ensemble(spec, ens, local_client)
    assert second.complete and second.skipped == [done.name]
    assert (ens / done.relpath / "checkpoint.npz").stat().st_mtime_ns == stamp
    assert _trees(ens, spec) == _reference(tmp_path, spec)

    third = run_ensemble(spec, ens, local_client)
    assert third.complete and len(third.skipped) == 3


def test_a_member_failing_for_its_own_reason_fails_alone(small_tissue, tmp_path, local_client):
    spec = tiny_spec(small_tissue, seeds=[0, 1], sweep={"gamma": [3.0, 9.0]})
    ens = tmp_path / "ens"
    first = run_ensemble(spec, ens, local_client, max_member_steps=20_000)
    assert [r.state for r in first.rows] == ["stopped", "stopped", "failed", "failed"]
    assert all("gamma must be at most 6" in r.message for r in first.rows[2:])
    assert not (ens / "members" / "gamma=9.0").exists()
    broken = ens / spec.members()[0].relpath / "checkpoint.npz"
    broken.write_bytes(broken.read_bytes()[:-100])  # a truncated checkpoint

    notes = []
    second = run_ensemble(spec, ens, local_client, on_note=notes.append)
    rows = {r.member.name: r for r in second.rows}
    bad = rows["gamma=3.0/seed-0000"]
    assert bad.state == "failed" and "checksum mismatch" in bad.message
    assert json.loads((broken.parent / "status.json").read_text())["state"] == "failed"
    assert rows["gamma=3.0/seed-0001"].finished
    assert any("gamma=3.0/seed-0000: failed" in n for n in notes)
    summary = (ens / "summary.csv").read_text()
    assert "checksum mismatch" in summary and summary.count(",failed,") == 3


HOLD = """
import sys, time
from savo_gui.io.lock import DirectoryLock, LockOwner
DirectoryLock(sys.argv[1], LockOwner.current("savo ensemble (another one)")).acquire()
print("locked", flush=True)
time.sleep(60)
"""


@pytest.mark.parametrize("held", [".", "members/base/seed-0001"])
def test_a_second_ensemble_on_a_folder_in_use_is_refused(
    small_tissue, tmp_path, local_client, held
):
    ens = tmp_path / "ens"
    (ens / held).mkdir(parents=True)
    p = subprocess.Popen(
        [sys.executable, "-c", HOLD, str(ens / held)], stdout=subprocess.PIPE, text=True
    )
    try:
        assert p.stdout.readline().strip() == "locked"
        with pytest.raises(
            LockHeld, match=rf"in use by savo ensemble \(another one\) \(pid {p.pid}"
        ):
            run_ensemble(tiny_spec(small_tissue, seeds=[0, 1, 2]), ens, local_client)
        assert [x.parent for x in ens.rglob("savo.lock")] == [ens / held], "ours released"
    finally:
        p.kill()
        p.wait()
        p.stdout.close()
    assert not list(ens.rglob("checkpoint.npz")), "nothing was run"


def test_a_folder_holding_another_ensemble_is_refused(small_tissue, tmp_path, local_client):
    ens = tmp_path / "ens"
    run_ensemble(tiny_spec(small_tissue, seeds=[0]), ens, local_client, max_member_steps=1)
    with pytest.raises(EnsembleError, match="holds a different ensemble.*seeds"):
        run_ensemble(tiny_spec(small_tissue, seeds=[0, 1]), ens, local_client)


def test_a_task_whose_lock_was_taken_over_writes_nothing(small_tissue, tmp_path):
    m = tiny_spec(small_tissue).members()[0]
    rd = RunDirectory.create(tmp_path / "m", small_tissue, (-10.0, -6.0, -4.0), m.params, 0)
    DirectoryLock(rd.path, LockOwner.current("the new ensemble")).acquire()
    res = run_member(str(rd.path), m.name, token="the-old-ensemble")
    assert res["state"] == "abandoned"
    assert not (rd.path / "checkpoint.npz").exists() and rd.status()["state"] == "created"


def test_an_interrupted_ensemble_says_stopped_and_resumes_bit_identical(
    small_tissue, tmp_path, local_client
):
    spec = tiny_spec(small_tissue, seeds=[5, 6, 7, 8], steps=400_000)
    ens = tmp_path / "ens"

    def interrupt(progress):
        if progress.steps_done >= 100_000:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_ensemble(spec, ens, local_client, on_progress=interrupt)
    states = [RunDirectory.open(ens / m.relpath).status() for m in spec.members()]
    assert {s["state"] for s in states} <= {"stopped", "finished"}
    assert any(s["state"] == "stopped" and "rerun" in s["message"] for s in states)
    assert not list(ens.rglob("savo.lock"))
    local_client.cancel(list(local_client.futures.values()))
    again = run_ensemble(spec, ens, local_client)
    assert again.complete
    assert _trees(ens, spec) == _reference(tmp_path, spec)


def test_local_workers_ignore_ctrl_c(local_client):
    import os
    import signal
    import time

    before = local_client.run(os.getpid)
    for pid in before.values():
        os.kill(pid, signal.SIGINT)
    time.sleep(0.5)
    assert local_client.run(os.getpid) == before
    assert local_client.submit(sum, [1, 2], pure=False).result() == 3
