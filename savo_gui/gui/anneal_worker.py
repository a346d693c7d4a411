"""The anneal loop the GUI runs in a worker thread: the CLI's loop, plus yields.

:func:`anneal_updates` is a plain generator (no Qt), wrapped by
:class:`~savo_gui.gui.controller.AnnealController` in a superqt ``thread_worker``. It builds or
resumes the annealer, then alternates ``annealer.run(chunk)`` (numba, GIL released) with a
``yield`` of an :class:`AnnealUpdate` holding copies only: the chunk report, and a few times a
second the best tree and its tube mesh (built here, off the GUI thread). The chunk length
adapts so that each chunk takes about ``chunk_seconds``, which bounds how long Pause and
Stop take.

The generator never raises for a failing write (a full disk, a read-only folder): the
annealer's state stays in memory, the update carries a ``note``, and the next checkpoint
tries again. Sending ``"stop"`` (``worker.send("stop")``) makes it write a final checkpoint
and return at the next yield.
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from savo_gui.io.lock import DirectoryLock, LockHeld, LockOwner
from savo_gui.io.rundir import RunService, run_chunks

from .threads import background_priority

__all__ = ["AnnealJob", "AnnealUpdate", "AnnealFailed", "anneal_updates"]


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
    build_mesh: Callable | None = None  # (model tree, live=bool) -> (mesh, extras dict)
    chunk_seconds: float = 0.1
    mesh_seconds: float = 0.2  # at most 5 live meshes a second (or build_mesh.min_interval_s)
    checkpoint_seconds: float = 60.0
    first_chunk_steps: int = 2000
    #: niceness of the worker thread above the GUI thread's (None: :data:`WORKER_NICE`)
    nice: int | None = None
    #: after sending a live mesh, wait up to this long for the GUI to say it is drawn
    #: (:attr:`AnnealUpdate.drawn`) before the next chunk; 0: never wait
    draw_wait_s: float = 0.0
    #: how many of those waits ran out (the GUI took longer than ``draw_wait_s``)
    n_draw_timeouts: int = 0


@dataclass
class AnnealUpdate:
    """One message from the worker to the GUI thread (copies only)."""

    phase: str  # "starting", "running", "saving" (after Stop), "stopped", "finished"
    report: object | None = None  # ChunkReport
    tree: object | None = None  # the best tree (model VascularTree)
    mesh: object | None = None  # pyvista.PolyData of the best tree
    extras: dict = field(default_factory=dict)  # e.g. per-node territory labels
    notes: list[str] = field(default_factory=list)  # problems the user should hear about
    run_dir: object | None = None  # path of the run directory
    saved: bool = True  # whether the last checkpoint attempt succeeded
    #: when the run ends: the final tree's cost.json (None if it could not be written)
    cost: dict | None = None
    #: set by the GUI once it has drawn ``mesh`` (the worker waits for it: see AnnealJob)
    drawn: threading.Event | None = None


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
    every ensemble member) with the GUI's yields: live meshes, notes, Stop."""
    run_path = getattr(rundir, "path", None)
    last_mesh = -1.0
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
    try:
        for got in service:
            report = got.report
            upd = AnnealUpdate(
                "running", report=report, notes=got.notes, run_dir=run_path, saved=got.saved
            )
            now = time.perf_counter()
            interval = max(job.mesh_seconds, getattr(job.build_mesh, "min_interval_s", 0.0))
            if report.done or (now - last_mesh >= interval and report.best_step != last_best_step):
                upd.tree = annealer.best_tree()
                if job.build_mesh is not None:
                    upd.mesh, upd.extras = job.build_mesh(upd.tree, live=not report.done)
                    if job.draw_wait_s > 0:
                        upd.drawn = threading.Event()
                last_mesh, last_best_step = now, report.best_step
            reply = yield upd
            if upd.drawn is not None:
                # the GUI draws while the anneal waits: a software rasteriser then has the
                # cores (and their caches) to itself, and the window's renders stay short
                if not upd.drawn.wait(job.draw_wait_s):
                    job.n_draw_timeouts += 1
            if reply == "stop":
                yield AnnealUpdate("saving", report=report, run_dir=run_path)
                service.stop()
        result = service.result
        phase = "finished" if result["state"] == "finished" else "stopped"
        tree = annealer.best_tree()
        mesh, extras = job.build_mesh(tree) if job.build_mesh else (None, {})
        yield AnnealUpdate(
            phase,
            report=report if phase == "stopped" else None,
            tree=tree,
            mesh=mesh,
            extras=extras,
            notes=result["notes"],
            run_dir=run_path,
            saved=result["saved"],
            cost=result["cost"],
        )
        return annealer
    except RuntimeError as e:
        raise AnnealFailed(f"the anneal stopped: {e}") from e
