"""The anneal loop the GUI runs in a worker thread: the CLI's loop, plus yields.

:func:`anneal_updates` is a plain generator (no Qt), wrapped by
:class:`~savo_gui.gui.controller.AnnealController` in a superqt ``thread_worker``. It builds or
resumes the annealer, then alternates ``annealer.run(chunk)`` (numba, GIL released) with a
``yield`` of an :class:`AnnealUpdate` holding copies only: the chunk report, and a few times a
second the best tree (its mesh is built by the window's :class:`~.mesh_builder.MeshBuilder`,
on another core: the anneal goes straight on). The chunk length adapts so that each chunk
takes about ``chunk_seconds``, which bounds how long Pause and Stop take. Each chunk is a unit
of work of the job's :class:`~.threads.RenderGate`: a 3-D render waits for the chunk under way
to end (at most ``GATE_WAIT_MS``) and no chunk starts while the view renders, so a software
rasteriser has the cores to itself.

The generator never raises for a failing write (a full disk, a read-only folder): the
annealer's state stays in memory, the update carries a ``note``, and the next checkpoint
tries again. Sending ``"stop"`` (``worker.send("stop")``) makes it write a final checkpoint
and return at the next yield.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from savo_gui.io.lock import DirectoryLock, LockHeld, LockOwner
from savo_gui.io.rundir import RunService, run_chunks

from .threads import RenderGate, background_priority

__all__ = ["AnnealJob", "AnnealUpdate", "AnnealFailed", "anneal_updates", "best_of"]


#: the worker thread runs this much nicer than the GUI thread (Linux: per thread), and in the
#: batch scheduling class, so that the GUI thread and the OpenGL rasteriser win the cores when
#: they need them; the anneal loses only what they use (not the idle class: it would starve
#: while another program, an ensemble say, keeps the cores busy)
WORKER_NICE = 10
WORKER_POLICY = "batch"


class AnnealFailed(Exception):
    """The anneal could not start or go on; ``str()`` says why.

    (superqt silently drops a RuntimeError escaping a generator worker, and the engine's
    CheckpointError is one, so every failure is re-raised as this.)
    """


@dataclass
class AnnealJob:
    """What to run: ``make_run()`` -> (annealer, run_directory or None), called in the worker.

    ``make_run`` creates the run directory and the annealer (building the initial tree takes
    seconds for large trees), or reopens a run directory and resumes its annealer.
    """

    make_run: Callable[[], tuple]
    #: seconds a chunk aims at: a render waits for the chunk under way (``gate``)
    chunk_seconds: float = 0.04
    #: at most this many best trees a second for the live view (or ``live.min_interval_s``)
    tree_seconds: float = 0.2
    #: an object whose ``min_interval_s`` the window adapts to its render times (optional)
    live: object | None = None
    checkpoint_seconds: float = 60.0
    first_chunk_steps: int = 2000
    #: niceness of the worker thread above the GUI thread's (None: :data:`WORKER_NICE`)
    nice: int | None = None
    #: keeps the chunks out of the 3-D view's renders (None: chunks never wait)
    gate: RenderGate | None = None


@dataclass
class AnnealUpdate:
    """One message from the worker to the GUI thread (copies only)."""

    phase: str  # "starting", "running", "saving" (after Stop), "stopped", "finished"
    report: object | None = None  # ChunkReport
    tree: object | None = None  # the best tree (model VascularTree), a few times a second
    notes: list[str] = field(default_factory=list)  # problems the user should hear about
    run_dir: object | None = None  # path of the run directory
    saved: bool = True  # whether the last checkpoint attempt succeeded
    #: when the run ends: the final tree's cost.json (None if it could not be written)
    cost: dict | None = None


def best_of(annealer):
    """The annealer's best: its forest (``best_forest()``) when it grows several trees, else
    its one tree (as before inlets, coloured by its sub-territories)."""
    if len(getattr(annealer, "inlets", None) or ()) > 1:
        return annealer.best_forest()
    return annealer.best_tree()


def anneal_updates(job: AnnealJob):
    """Generator of :class:`AnnealUpdate`; see the module notes for the protocol."""
    with background_priority(WORKER_NICE if job.nice is None else job.nice, WORKER_POLICY):
        return (yield from _updates(job))


def _updates(job: AnnealJob):
    try:
        if (yield AnnealUpdate("starting")) == "stop":
            return None
        annealer, rundir = job.make_run()
    except RuntimeError as e:  # e.g. CheckpointError when resuming
        raise AnnealFailed(str(e)) from e
    lock = None
    if rundir is not None:  # one writer per run directory (docs/run-directory.md)
        lock = DirectoryLock(rundir.path, LockOwner.current("SAVO Studio (desktop application)"))
        try:
            lock.acquire()
        except LockHeld as e:
            raise AnnealFailed(str(e)) from e
    try:
        return (yield from _run(job, annealer, rundir))
    except AnnealFailed as e:
        if rundir is not None:
            with contextlib.suppress(OSError):  # the disk that failed may refuse this too
                rundir.write_status("failed", annealer.step, str(e))
        raise
    finally:
        if lock is not None:
            lock.release()


def _run(job: AnnealJob, annealer, rundir):
    """The run service (:func:`savo_gui.io.rundir.run_chunks`, the loop of ``savo run`` and
    every ensemble member) with the GUI's yields: live trees, notes, Stop."""
    run_path = getattr(rundir, "path", None)
    gate = job.gate if job.gate is not None else RenderGate()
    last_tree = -1.0
    last_best_step = None
    service = RunService(
        run_chunks(
            annealer,
            rundir,
            chunk_steps=max(1, int(job.first_chunk_steps)),
            target_seconds=job.chunk_seconds,
            checkpoint_seconds=job.checkpoint_seconds,
            keep_going=True,  # a full disk: the anneal goes on in memory, the user is told
        )
    )
    chunks = iter(service)
    report = None
    try:
        while True:
            with gate.work():  # not while the 3-D view renders (see the module notes)
                got = next(chunks, None)
            if got is None:
                break
            report = got.report
            upd = AnnealUpdate(
                "running", report=report, notes=got.notes, run_dir=run_path, saved=got.saved
            )
            now = time.perf_counter()
            interval = max(job.tree_seconds, getattr(job.live, "min_interval_s", 0.0))
            if report.done or (now - last_tree >= interval and report.best_step != last_best_step):
                upd.tree = best_of(annealer)
                last_tree, last_best_step = now, report.best_step
            if (yield upd) == "stop":
                yield AnnealUpdate("saving", report=report, run_dir=run_path)
                service.stop()
        result = service.result
        phase = "finished" if result["state"] == "finished" else "stopped"
        yield AnnealUpdate(
            phase,
            report=report if phase == "stopped" else None,
            tree=best_of(annealer),
            notes=result["notes"],
            run_dir=run_path,
            saved=result["saved"],
            cost=result["cost"],
        )
        return annealer
    except RuntimeError as e:
        raise AnnealFailed(f"the anneal stopped: {e}") from e
