"""Thread priorities: the GUI thread must win the cores over the work it hands off.

On Linux every thread has its own niceness and scheduling class, so the anneal worker and the
plot thread can run nicer than the GUI thread (and the OpenGL rasteriser threads it started),
in the batch class: they then take mostly what the GUI leaves. Elsewhere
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


#: scheduling classes a helper thread can be put in (Linux): "normal" (SCHED_OTHER), "batch"
#: (SCHED_BATCH: its niceness's share of the cores, but it never preempts another thread on
#: waking and is preempted more readily), "idle" (SCHED_IDLE: only what nothing else wants;
#: starves while other programs keep the cores busy, so no default uses it)
POLICIES = ("normal", "batch", "idle")


def lower_thread_priority(increment: int, policy: str = "normal") -> bool:
    """Make the calling thread ``increment`` nicer than the main thread, in scheduling class
    ``policy`` (:data:`POLICIES`); False where the OS has no per-thread niceness (only Linux
    gives threads their own) or refuses. Absolute, so a reused pool thread does not get nicer
    with every run."""
    if policy not in POLICIES:
        raise ValueError(f"policy must be one of {POLICIES}, got {policy!r}")
    if increment <= 0 or not sys.platform.startswith("linux"):
        return False
    try:
        main = os.getpriority(os.PRIO_PROCESS, os.getpid())  # the main thread's tid is the pid
        tid = threading.get_native_id()
        os.setpriority(os.PRIO_PROCESS, tid, min(19, main + int(increment)))
        if policy != "normal":
            cls = os.SCHED_IDLE if policy == "idle" else os.SCHED_BATCH
            os.sched_setscheduler(tid, cls, os.sched_param(0))
    except OSError:
        return False
    return True


@contextlib.contextmanager
def background_priority(increment: int, policy: str = "normal"):
    """:func:`lower_thread_priority` for the calling thread while the block runs, then its
    niceness and scheduling class as they were (a pool thread goes back to the pool as it
    came: a file load it runs next must not run at the anneal's priority). Restored by thread id, so
    a generator closed from another thread restores the right one."""
    tid = threading.get_native_id()
    try:
        saved = (os.getpriority(os.PRIO_PROCESS, tid), os.sched_getscheduler(tid))
    except (OSError, AttributeError):  # no per-thread scheduling here
        saved = None
    lowered = lower_thread_priority(increment, policy)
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
