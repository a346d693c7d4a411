"""PyInstaller runtime hook of SAVO Studio: runs in the frozen interpreter before any import.

numba writes the machine code of ``cache=True`` kernels next to their module (read-only in a
bundle) unless ``NUMBA_CACHE_DIR`` names a folder; numba reads the variable once, when it is
first imported, so it is set here: ``$XDG_CACHE_HOME/savo-studio/numba`` (by default
``~/.cache/savo-studio/numba``; ``savo_gui/core/_config.py`` uses the same folder when the
variable is unset).

numba compiles for a generic x86-64 CPU (``NUMBA_CPU_NAME=generic``): the bundle ships its
kernels compiled so at build time (``packaging/build``), and numba loads a cached kernel only
for the CPU it was compiled for.

Qt starts on X11 (``QT_QPA_PLATFORM=xcb``, through XWayland on a Wayland desktop): VTK draws
the 3-D view into a native X11 window, which a Wayland surface cannot host; the bundle
ships no Wayland plugin for that reason (savo-studio.spec).

A value the user set already is kept, for each.
"""

import os


def _savo_numba_cache_dir() -> str:
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "savo-studio", "numba")


os.environ.setdefault("NUMBA_CACHE_DIR", _savo_numba_cache_dir())
os.environ.setdefault("NUMBA_CPU_NAME", "generic")
os.environ.setdefault("QT_QPA_PLATFORM", "xcb")
del _savo_numba_cache_dir
