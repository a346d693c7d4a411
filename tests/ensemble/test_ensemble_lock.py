"""Two writers never share a folder; stale locks of dead processes are detected and removed."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import textwrap
import time

import pytest

from savo_gui.io.lock import LOCK_FILE, DirectoryLock, LockHeld, LockOwner, read_lock

HOLD = textwrap.dedent(
    """
    import sys, time
    from savo_gui.io.lock import DirectoryLock, LockOwner
    lock = DirectoryLock(sys.argv[1], LockOwner.current("test holder"))
    lock.acquire()
    print("locked", flush=True)
    time.sleep(60)
    """
)


def _holder(path):
    p = subprocess.Popen([sys.executable, "-c", HOLD, str(path)], stdout=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "locked"
    return p


def _end(p):
    p.kill()
    p.wait()
    p.stdout.close()


def test_a_live_holder_is_named_and_not_disturbed(tmp_path):
    p = _holder(tmp_path)
    try:
        with pytest.raises(LockHeld) as e:
            DirectoryLock(tmp_path, LockOwner.current("me")).acquire()
        msg = str(e.value)
        assert f"pid {p.pid} on host {socket.gethostname()}" in msg
        assert "test holder" in msg and str(tmp_path / LOCK_FILE) in msg
        assert read_lock(tmp_path).pid == p.pid
    finally:
        _end(p)


def test_the_lock_of_a_killed_process_is_stale_and_taken_over(tmp_path):
    p = _holder(tmp_path)
    _end(p)
    me = LockOwner.current("me")
    lock = DirectoryLock(tmp_path, me)
    notes = lock.acquire()
    assert any("stale lock" in n and f"pid {p.pid}" in n for n in notes)
    assert read_lock(tmp_path).token == me.token
    lock.release()
    assert not (tmp_path / LOCK_FILE).exists()


def _write_lock(path, **kw):
    d = dict(
        host=socket.gethostname(),
        pid=os.getpid(),
        started=LockOwner.current("x").started,
        token="abc",
        what="someone",
        since_utc="2026-01-01T00:00:00+00:00",
    )
    d.update(kw)
    (path / LOCK_FILE).write_text(json.dumps(d))


def test_a_reused_pid_does_not_keep_a_stale_lock_alive(tmp_path):
    _write_lock(tmp_path, started=1.0)  # our pid, but a process that started in 1970
    notes = DirectoryLock(tmp_path, LockOwner.current("me")).acquire()
    assert notes and "no longer runs" in notes[0]


def test_a_lock_from_another_host_is_never_broken(tmp_path):
    _write_lock(tmp_path, host="some-other-node")
    with pytest.raises(LockHeld, match="another machine.*delete"):
        DirectoryLock(tmp_path, LockOwner.current("me")).acquire()
    assert read_lock(tmp_path).token == "abc"


def test_release_leaves_a_lock_that_is_not_ours(tmp_path):
    lock = DirectoryLock(tmp_path, LockOwner.current("me"))
    lock.acquire()
    _write_lock(tmp_path, token="other")  # someone replaced it (e.g. by hand)
    lock.release()
    assert read_lock(tmp_path).token == "other"


RACE = textwrap.dedent(
    """
    import sys, time, pathlib
    from savo_gui.io.lock import DirectoryLock, LockHeld, LockOwner
    go = pathlib.Path(sys.argv[2])
    print("ready", flush=True)
    while not go.exists():
        time.sleep(0.005)
    try:
        DirectoryLock(sys.argv[1], LockOwner.current("racer")).acquire()
        print("won", flush=True)
        time.sleep(1)
    except LockHeld:
        print("lost", flush=True)
    """
)


def test_of_processes_racing_for_a_stale_lock_exactly_one_wins(tmp_path):
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    _write_lock(tmp_path, pid=dead.pid, started=time.time() - 5)
    go = tmp_path / "go"
    racers = [
        subprocess.Popen(
            [sys.executable, "-c", RACE, str(tmp_path), str(go)], stdout=subprocess.PIPE, text=True
        )
        for _ in range(4)
    ]
    for r in racers:  # all started and waiting for the signal
        assert r.stdout.readline().strip() == "ready"
    go.write_text("")
    out = [r.communicate(timeout=30)[0].strip() for r in racers]
    assert sorted(out) == ["lost", "lost", "lost", "won"]
