"""Start / Pause / Resume / Stop of one anneal in a superqt generator worker.

The controller lives in the GUI thread; every worker signal is connected to one of its bound
slots (never a lambda, which would run in the worker thread), and it re-emits what the
window needs. States: ``idle`` -> ``starting`` -> ``running`` <-> ``paused`` ->
``stopping`` -> ``stopped`` | ``finished`` | ``failed``.

Anneals run in a thread pool of their own, not Qt's global one: the worker thread lowers its
own priority (batch scheduling class, niceness +10), which an unprivileged process cannot
undo, so that thread must never be handed another task (a file load, an export).
"""

from __future__ import annotations

import logging
import time

from PySide6.QtCore import QCoreApplication, QObject, QThreadPool, Signal
from superqt.utils import WorkerBase, create_worker

from .anneal_worker import AnnealJob, AnnealUpdate, anneal_updates

__all__ = ["AnnealController", "ACTIVE_STATES"]

log = logging.getLogger("savo_gui.gui")

#: states in which a worker exists and the window must not start another run
ACTIVE_STATES = ("starting", "running", "pausing", "paused", "stopping")


class AnnealController(QObject):
    stateChanged = Signal(str)
    updated = Signal(object)  # AnnealUpdate
    failed = Signal(object)  # the exception

    def __init__(self, parent=None):
        super().__init__(parent)
        self.state = "idle"
        self.worker = None
        self.job: AnnealJob | None = None  # the last one started
        #: the annealer the last worker returned (kept so unsaved work can still be saved)
        self.annealer = None
        self.last_update: AnnealUpdate | None = None
        self.last_report = None
        #: the anneal worker's threads (see the module notes)
        self.pool = QThreadPool(self)
        self.pool.setMaxThreadCount(1)

    @property
    def active(self) -> bool:
        return self.state in ACTIVE_STATES

    def _set_state(self, state: str) -> None:
        if state != self.state:
            self.state = state
            self.stateChanged.emit(state)

    # --- commands ---
    def start(self, job: AnnealJob) -> None:
        if self.active:
            raise RuntimeError("an anneal is already running")
        self.annealer = None
        self.last_update = None
        self.last_report = None
        self.job = job
        w = create_worker(anneal_updates, job, _start_thread=False, _ignore_errors=True)
        w.yielded.connect(self._on_yielded)
        w.errored.connect(self._on_errored)
        w.returned.connect(self._on_returned)
        w.finished.connect(self._on_finished)
        w.paused.connect(self._on_paused)
        w.resumed.connect(self._on_resumed)
        w.warned.connect(self._on_warned)
        self.worker = w
        self._set_state("starting")
        # as WorkerBase.start, in this controller's pool: WorkerBase.await_workers() knows it
        WorkerBase._worker_set.add(w)
        w._finished.connect(w._set_discard)
        self.pool.start(w)

    def pause(self) -> None:
        if self.worker is not None and self.state == "running":
            self._set_state("pausing")
            self.worker.pause()

    def resume(self) -> None:
        if self.worker is not None and self.state in ("paused", "pausing"):
            self.worker.resume()

    def stop(self) -> None:
        """Ask the worker to checkpoint and end at its next yield."""
        if self.worker is None or not self.active:
            return
        self.worker.send("stop")
        if self.state in ("paused", "pausing"):
            self.worker.resume()
        self._set_state("stopping")

    def abort(self) -> None:
        """Quit at the next yield without a final checkpoint (application teardown)."""
        if self.worker is not None:
            self.worker.quit()
            if self.worker.is_paused:
                self.worker.resume()

    def wait(self, timeout_s: float = 30.0) -> bool:
        """Process events until the worker has finished and its thread has left it; False on
        timeout.

        ``finished`` reaches this thread before the worker has sent its last signal
        (superqt's ``_finished``), so the pool is waited for too: a window that closes (and
        an application that ends, when PySide deletes every QObject Python owns, the
        worker's signal source among them) must find no worker still emitting.
        """
        t0 = time.perf_counter()
        while self.worker is not None and time.perf_counter() - t0 < timeout_s:
            QCoreApplication.processEvents()
            time.sleep(0.005)
        if self.worker is not None:
            return False
        left_ms = max(0, int(1000 * (timeout_s - (time.perf_counter() - t0))))
        done = self.pool.waitForDone(left_ms)
        QCoreApplication.processEvents()  # the last queued signals (the worker set's discard)
        return done

    # --- worker signals (GUI thread) ---
    def _on_yielded(self, upd: AnnealUpdate) -> None:
        self.last_update = upd
        if upd.report is not None:
            self.last_report = upd.report
        if upd.phase == "running" and self.state == "starting":
            self._set_state("running")
        self.updated.emit(upd)

    def _on_paused(self) -> None:
        if self.state == "pausing":
            self._set_state("paused")

    def _on_resumed(self) -> None:
        if self.state in ("paused", "pausing"):
            self._set_state("running")

    def _on_warned(self, w) -> None:
        log.warning("anneal worker warning: %s", w)

    def _on_errored(self, exc: Exception) -> None:
        log.error("anneal failed", exc_info=exc)
        self._set_state("failed")
        self.failed.emit(exc)

    def _on_returned(self, annealer) -> None:
        self.annealer = annealer
        phase = self.last_update.phase if self.last_update is not None else ""
        if self.state != "failed":
            self._set_state("finished" if phase == "finished" else "stopped")

    def _on_finished(self) -> None:
        if self.state in ACTIVE_STATES:  # aborted
            self._set_state("stopped")
        self.worker = None
