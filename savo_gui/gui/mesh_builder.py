"""Tree meshes built in a thread of their own, never in the anneal's or the GUI's.

The anneal worker hands over the best tree a few times a second and goes straight on with the
next chunk; this thread turns the newest tree into the 3-D view's mesh (tubes, colour arrays,
the level of detail asked for) on whatever core the anneal leaves, and sends it to the GUI
thread. Building a live mesh of a 4096-terminal tree takes 15-30 ms (territories, Strahler
orders, tubes): done in the anneal's thread, as before, it took about a tenth of the anneal's
time (docs/gui.md, "The window stays responsive").

Only the newest request counts: one submitted while another waits replaces it. Each build is
a unit of work of the :class:`~.threads.RenderGate`, so none runs during a render.
"""

from __future__ import annotations

import logging
import threading
from dataclasses import dataclass, field

from PySide6.QtCore import QObject, Signal

from .threads import RenderGate, lower_thread_priority

__all__ = ["MeshBuilder", "MeshRequest", "BUILD_NICE", "BUILD_POLICY"]

log = logging.getLogger("savo_gui.gui")

#: niceness of the mesh thread above the GUI thread's (the plots' is 5, the anneal's 10)
BUILD_NICE = 5
BUILD_POLICY = "batch"


@dataclass
class MeshRequest:
    """A tree to draw: ``level`` a live detail level (:func:`~.tree_geometry.live_detail`)
    or None for every vessel as a tube; ``purpose`` says what the window asked it for
    ("live", "still", ...) and comes back with the mesh."""

    tree: object
    level: int | None
    purpose: str = "live"
    #: filled in by the thread: the mesh and the per-node values it was coloured by
    mesh: object | None = None
    extras: dict = field(default_factory=dict)


class MeshBuilder(QObject):
    """Builds :class:`MeshRequest` s with ``recipe(tree, level=...)`` and emits ``built``
    (in the GUI thread, through a queued signal) with each finished request."""

    built = Signal(object)  # MeshRequest
    failed = Signal(str)

    def __init__(self, recipe, gate: RenderGate | None = None, parent=None):
        super().__init__(parent)
        self.recipe = recipe
        self._gate = gate if gate is not None else RenderGate()
        self._cond = threading.Condition()
        self._next: MeshRequest | None = None
        self._busy = False
        self._stop = False
        self._thread = threading.Thread(target=self._run, name="savo-meshes", daemon=True)
        self._thread.start()

    def submit(self, request: MeshRequest) -> None:
        """Build ``request`` next (replacing one not yet started)."""
        with self._cond:
            self._next = request
            self._cond.notify()

    def cancel(self) -> None:
        """Forget the request not yet started (one being built still arrives)."""
        with self._cond:
            self._next = None

    @property
    def idle(self) -> bool:
        with self._cond:
            return self._next is None and not self._busy

    def _run(self) -> None:
        lower_thread_priority(BUILD_NICE, BUILD_POLICY)
        while True:
            with self._cond:
                while self._next is None and not self._stop:
                    self._cond.wait()
                if self._stop:
                    return
                req, self._next = self._next, None
                self._busy = True
            try:
                with self._gate.work():
                    req.mesh, req.extras = self.recipe.build(req.tree, req.level)
            except Exception as e:  # a tree that cannot be drawn must not end the thread
                log.exception("building the 3-D mesh failed")
                self.failed.emit(f"the 3-D view could not draw the tree: {e}")
            else:
                self.built.emit(req)
            finally:
                with self._cond:
                    self._busy = False

    def stop(self, timeout_s: float = 10.0) -> None:
        """End the thread (the window calls this when it closes)."""
        with self._cond:
            self._stop = True
            self._next = None
            self._cond.notify()
        self._thread.join(timeout_s)
