"""Thread priorities: the GUI thread must win the cores over the work it hands off.

On Linux every thread has its own niceness, so the anneal worker and the plot thread can run
nicer than the GUI thread (and the OpenGL rasteriser threads it started): they then take only
what the GUI leaves. Elsewhere :func:`lower_thread_priority` does nothing and says so.
"""

from __future__ import annotations

import os
import sys
import threading

__all__ = ["lower_thread_priority"]


def lower_thread_priority(increment: int) -> bool:
    """Make the calling thread ``increment`` nicer than the main thread; False where the OS has
    no per-thread niceness (only Linux gives threads their own) or refuses. Absolute, so a
    reused pool thread does not get nicer with every run."""
    if increment <= 0 or not sys.platform.startswith("linux"):
        return False
    try:
        main = os.getpriority(os.PRIO_PROCESS, os.getpid())  # the main thread's tid is the pid
        os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), min(19, main + int(increment)))
    except OSError:
        return False
    return True
