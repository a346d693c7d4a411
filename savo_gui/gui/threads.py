"""Thread priorities: the GUI thread must win the cores over the work it hands off.

On Linux every thread has its own niceness and scheduling class, so the anneal worker and the
plot thread can run nicer than the GUI thread (and the OpenGL rasteriser threads it started),
or in the idle class: they then take only what the GUI leaves. Elsewhere
:func:`lower_thread_priority` does nothing and says so.

Priorities are not enough on their own: with two cores, a helper thread already running on
one of them was seen to keep it for the whole of a 3-D render (40 ms), the rasteriser's two
threads sharing the other. :class:`RenderGate` keeps the helpers' work out of the renders.
"""

from __future__ import annotations

import contextlib
import os
import sys
import threading

__all__ = ["lower_thread_priority", "background_priority", "RenderGate"]


def lower_thread_priority(increment: int, idle: bool = False) -> bool:
    """Make the calling thread ``increment`` nicer than the main thread, and with ``idle`` put
    it in the idle scheduling class (SCHED_IDLE: it runs only when nothing else wants the
    core); False where the OS has no per-thread niceness (only Linux gives threads their own)
    or refuses. Absolute, so a reused pool thread does not get nicer with every run."""
    if increment <= 0 or not sys.platform.startswith("linux"):
        return False
    try:
        main = os.getpriority(os.PRIO_PROCESS, os.getpid())  # the main thread's tid is the pid
        tid = threading.get_native_id()
        os.setpriority(os.PRIO_PROCESS, tid, min(19, main + int(increment)))
        if idle:
            os.sched_setscheduler(tid, os.SCHED_IDLE, os.sched_param(0))
    except OSError:
        return False
    return True


@contextlib.contextmanager
def background_priority(increment: int, idle: bool = False):
    """:func:`lower_thread_priority` for the calling thread while the block runs, then its
    niceness and scheduling class as they were (a pool thread goes back to the pool as it
    came: a file load it runs next must not be in the idle class). Restored by thread id, so
    a generator closed from another thread restores the right one."""
    tid = threading.get_native_id()
    try:
        saved = (os.getpriority(os.PRIO_PROCESS, tid), os.sched_getscheduler(tid))
    except (OSError, AttributeError):  # no per-thread scheduling here
        saved = None
    lowered = lower_thread_priority(increment, idle)
    try:
        yield lowered
    finally:
        if lowered and saved is not None:
            try:
                os.sched_setscheduler(tid, saved[1], os.sched_param(0))
                os.setpriority(os.PRIO_PROCESS, tid, saved[0])
            except OSError:  # lowering needs no privilege, raising back may (RLIMIT_NICE)
                pass


class RenderGate:
    """Keeps helper threads' units of work out of the GUI thread's renders.

    A helper wraps each unit (one plot drawn, say) in ``with gate.work():``, which waits while
    the gate is held (at most ``timeout_s``, so a helper is never stuck) and marks the helper
    busy meanwhile. The GUI thread calls :meth:`hold` when it wants to render, renders once
    :attr:`busy` is False (or it has waited long enough), then :meth:`release`.
    """

    def __init__(self):
        self._cond = threading.Condition()
        self._held = False
        self._busy = 0

    def hold(self) -> None:
        """No helper starts a new unit of work until :meth:`release`."""
        with self._cond:
            self._held = True

    def release(self) -> None:
        with self._cond:
            self._held = False
            self._cond.notify_all()

    @property
    def held(self) -> bool:
        with self._cond:
            return self._held

    @property
    def busy(self) -> bool:
        """Whether a helper is inside a unit of work."""
        with self._cond:
            return self._busy > 0

    @contextlib.contextmanager
    def work(self, timeout_s: float = 0.5):
        with self._cond:
            self._cond.wait_for(lambda: not self._held, timeout_s)
            self._busy += 1
        try:
            yield
        finally:
            with self._cond:
                self._busy -= 1
                self._cond.notify_all()
