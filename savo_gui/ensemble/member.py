"""One ensemble member, run on a Dask worker (or in this process): resume, anneal, report.

:func:`run_member` is the task the ensemble submits. Its arguments are plain (a path, a token,
numbers), so the scheduler can run it again on another worker when a worker dies: it then
resumes from the member's last checkpoint, and the engine makes the result bit-identical to an
undisturbed run. It never raises for the member's own failures (bad parameters, a corrupt
checkpoint, an engine error): those come back as ``state="failed"`` with the message, and are
written to the member's ``status.json``, so the other members go on.

While it runs, it checks between chunks that the member's lock still names the ensemble that
submitted it; if not (that ensemble was stopped and another took the folder over) it stops at
once, writing nothing more.
"""

from __future__ import annotations

import os
import socket
import time
from pathlib import Path

from ..io.lock import DirectoryLock, LockOwner, read_lock
from ..io.rundir import RunDirectory, execute

__all__ = ["run_member", "probe_worker", "LockLost"]

#: least time between two progress events from one member (s)
EVENT_INTERVAL_S = 0.5


class LockLost(RuntimeError):
    """The member's lock no longer belongs to the ensemble that submitted this task."""


def _emitter(topic: str | None):
    """A function sending progress events to the client (no-op outside a Dask worker)."""
    if not topic:
        return lambda msg: None
    try:
        from distributed import get_worker

        worker = get_worker()
    except (ImportError, ValueError):
        return lambda msg: None

    def emit(msg: dict):
        worker.log_event(topic, msg)

    return emit


def probe_worker(out_dir: str) -> dict:
    """What a worker sees: its host, pid, code version and whether ``out_dir`` is visible."""
    from .. import __version__

    p = Path(out_dir)
    return {
        "host": socket.gethostname(),
        "pid": os.getpid(),
        "version": __version__,
        "sees_out": p.is_dir() and (p / "ensemble.toml").exists(),
    }


def run_member(
    path: str,
    name: str,
    token: str,
    *,
    topic: str | None = None,
    chunk_steps: int | None = None,
    max_steps: int | None = None,
) -> dict:
    """Run (or resume) the member at ``path`` to its end; return its result (a plain dict).

    Parameters
    ----------
    path : str
        The member's run directory (created, with its lock, by the ensemble).
    name : str
        The member's name, echoed in events and the result.
    token : str
        The ensemble's lock token: the task works only while the member's lock carries it.
    topic : str, optional
        Dask event topic for progress (``Worker.log_event``).
    chunk_steps : int, optional
        Steps per progress row (default: the run directory's default).
    max_steps : int, optional
        Stop after this many steps of this call (for drills and tests).

    Returns
    -------
    dict
        ``name``, ``state`` (``finished``, ``stopped``, ``failed``, ``abandoned``), ``step``,
        ``steps``, ``message``, ``host``, ``pid``, ``seconds`` (wall time of this call).
    """
    t0 = time.perf_counter()
    emit = _emitter(topic)
    base = {"name": name, "host": socket.gethostname(), "pid": os.getpid()}

    def result(state, step, steps, message=""):
        out = dict(base, state=state, step=int(step), steps=int(steps), message=message)
        out["seconds"] = time.perf_counter() - t0
        emit(dict(out, kind="end"))
        return out

    def owned() -> bool:
        holder = read_lock(path)
        return holder is not None and holder.token == token

    if not owned():
        return result("abandoned", 0, 0, "the member's lock is not this ensemble's")
    rd = None
    try:
        rd = RunDirectory.open(path)
        steps_total = rd.params.steps
        emit(dict(base, kind="start", step=int(rd.status().get("step", 0)), steps=steps_total))
        last = [0.0]

        def on_report(rep, ann):
            if not owned():
                raise LockLost(path)
            now = time.monotonic()
            if now - last[0] >= EVENT_INTERVAL_S or rep.done:
                last[0] = now
                emit(
                    dict(
                        base,
                        kind="progress",
                        step=rep.step,
                        steps=rep.steps_total,
                        rate=rep.steps_per_second,
                    )
                )

        # the ensemble holds the member's lock with its token: this task writes under it
        held = DirectoryLock(path, LockOwner.current(f"ensemble member {name}", token=token))
        res = execute(
            rd, chunk_steps=chunk_steps, on_report=on_report, max_steps=max_steps, lock=held
        )
        return result(res["state"], res["step"], steps_total)
    except LockLost:
        return result(
            "abandoned",
            0,
            0,
            "the member's lock was released or taken over: stopped, writing nothing more",
        )
    except Exception as e:  # the member's own failure: report it, let the others finish
        msg = f"{type(e).__name__}: {e}"
        step = 0
        steps = 0
        if rd is not None:
            st = rd.status()
            step, steps = int(st.get("step", 0)), int(st.get("steps", rd.params.steps))
            if owned():
                try:
                    rd.write_status("failed", step, msg)
                except OSError:
                    pass
        return result("failed", step, steps, msg)
