"""The entry point of the SAVO Studio bundle: one executable, two names.

The bundle ships one executable, ``savo``, and a symbolic link to it, ``savo-gui``. The name
the program was started by picks what runs:

* ``savo-gui ...`` -> :func:`savo_gui.gui.app.main` (the desktop application);
* ``savo ...`` (or any other name) -> :func:`savo_gui.cli.main` (the command line).

One executable rather than two (PyInstaller's MERGE, or two EXE targets in one COLLECT): each
PyInstaller executable carries its own copy of the compressed Python modules (tens of MB here)
and needs its own analysis pass at build time; a link costs neither, and both names run the
same code, so they can never drift apart.

First start. numba compiles the engine's kernels to machine code and keeps the result in
its cache (``savo_gui/core/_config.py``: ``$NUMBA_CACHE_DIR/savo-<digest of the kernels'
sources>``; the runtime hook ``rthooks/pyi_rth_savo.py`` sets ``NUMBA_CACHE_DIR`` to
``~/.cache/savo-studio/numba``). ``packaging/build`` compiles every kernel once, for any x86-64
CPU (``NUMBA_CPU_NAME=generic``, which the runtime hook sets for the bundle too), into the
bundle's ``_internal/kernel-cache``. numba files a kernel's cache under a digest of the absolute
folder of its source, which depends on where the user unpacked the bundle, so the first start
copies those files into the user's cache folder under the name numba looks for
(:func:`install_shipped_kernels`), then loads every kernel once (:func:`warm_up`, which would
compile whatever was missing), visibly: a splash screen in the GUI, a line on stderr in the CLI,
before anything else runs; a stamp file in the cache folder records that it was done for this
executable in this folder.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import sys
import threading
import time
from pathlib import Path

__all__ = [
    "GUI_NAMES",
    "main",
    "program",
    "needs_warm_up",
    "warm_up",
    "warm_stamp",
    "cache_dir",
    "shipped_kernels",
    "install_shipped_kernels",
]

#: names of the executable that open the GUI (``savo-gui``; ``savo-studio`` for a desktop
#: launcher someone writes by hand)
GUI_NAMES = ("savo-gui", "savo-studio")

#: arguments after which the CLI only prints and exits, so compiling first would only delay
INFO_FLAGS = ("-h", "--help", "--version")

#: what the first start takes, said in the message so nobody thinks it hangs: with the kernels
#: the bundle ships, copied then loaded (1 s; 3 s to the tree of `savo run --demo`) ...
EXPECTED_SHIPPED = "a few seconds"
#: ... and when they are compiled here (none shipped, or NUMBA_CPU_NAME changed: 26-29 s on
#: the 2-core machine; docs/packaging.md)
EXPECTED_COMPILE = "about half a minute"

#: the folder of ``_internal/`` where packaging/build puts the kernels compiled for any CPU
SHIPPED_DIR = "kernel-cache"


def program(argv0: str) -> str:
    """``"gui"`` or ``"cli"``: what the bundle runs when started as ``argv0``."""
    name = Path(argv0).name
    return "gui" if name in GUI_NAMES else "cli"


def cache_dir() -> Path:
    """The folder numba caches the kernels in (``NUMBA_CACHE_DIR``, set by the runtime hook)."""
    d = os.environ.get("NUMBA_CACHE_DIR")
    if d:
        return Path(d)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "savo-studio" / "numba"


def warm_stamp(executable: str | None = None) -> Path:
    """The stamp file that says the kernels were compiled for this executable in this folder.

    numba keys its cache on the executable's content and on the folder of the kernels'
    source, so a new version, or the same bundle unpacked elsewhere, needs a new warm-up;
    the stamp's name is a digest of the version, the executable's real path, size and time.
    """
    from savo_gui import __version__

    exe = Path(executable or sys.executable).resolve()
    st = exe.stat()
    key = f"{__version__}|{exe}|{st.st_size}|{st.st_mtime_ns}".encode()
    return cache_dir() / f"warm-{__version__}-{hashlib.sha1(key).hexdigest()[:12]}.json"


def needs_warm_up(argv: list[str], stamp: Path) -> bool:
    """True when the kernels are to be compiled before running ``argv`` (the arguments after
    the program name): not yet done for this executable, and not a ``--help`` or
    ``--version`` call (which print and exit at once)."""
    if os.environ.get("SAVO_SKIP_WARM_UP") == "1" or stamp.is_file():
        return False
    return bool(argv) and not any(a in INFO_FLAGS for a in argv)


def warm_up() -> float:
    """Compile (or load from the cache) every kernel the annealer uses; return the seconds.

    Runs a tiny anneal (16 terminals, 2000 steps) of every preset (the paper's method and the
    default savo-fast, whose constructive tree, measured schedule and local moves are kernels
    of their own) on the analytic test hemisphere: the same code paths, so the same argument
    types, as a real run from the GUI or the CLI.
    """
    import numpy as np

    from savo_gui.core.annealer import Annealer
    from savo_gui.core.params import PRESETS, preset
    from savo_gui.core.tissue import ellipsoid_hemisphere

    t0 = time.perf_counter()
    tissue = ellipsoid_hemisphere(2.0)
    for name in PRESETS:
        ann = Annealer(
            tissue, np.array([-14.0, 0.0, -20.0]), preset(name, 16).replace(steps=2000), seed=0
        )
        while not ann.done:
            ann.run(1000)
        ann.best_tree()
    return time.perf_counter() - t0


def shipped_kernels() -> Path | None:
    """The kernels this bundle carries, compiled at build time for a generic CPU (the folder
    ``_internal/kernel-cache``), if they fit this run: frozen, the folder is there, and numba
    compiles for the generic CPU they were compiled for (the runtime hook's default)."""
    meipass = getattr(sys, "_MEIPASS", None)
    if not meipass or os.environ.get("NUMBA_CPU_NAME") != "generic":
        return None
    path = Path(meipass) / SHIPPED_DIR
    return path if path.is_dir() else None


def install_shipped_kernels(shipped: Path, base: Path | None = None) -> int:
    """Copy the kernels compiled into ``shipped`` (a ``NUMBA_CACHE_DIR`` holding
    ``savo-<digest>/<numba's folder name>/``) to where numba looks for them in this run: the
    folder for this digest and this location of the sources, under ``base`` (default
    ``NUMBA_CACHE_DIR``). Returns how many files were copied: 0 when ``shipped`` holds nothing
    for these sources or the folder holds kernels already.

    Each file is written under a temporary name and renamed, the data files before the
    indexes, so that a process starting meanwhile never reads half a file."""
    from savo_gui.core import _config

    src = shipped / _config.CACHE_DIR.name
    subs = [p for p in src.iterdir() if p.is_dir()] if src.is_dir() else []
    if len(subs) != 1:
        return 0
    dest = _config.kernel_folder(base)
    if any(dest.glob("*.nbi")):
        return 0
    dest.mkdir(parents=True, exist_ok=True)
    files = sorted((p for p in subs[0].iterdir() if p.is_file()), key=lambda p: p.suffix == ".nbi")
    for f in files:
        tmp = dest / f".{f.name}.{os.getpid()}.tmp"
        shutil.copyfile(f, tmp)
        os.replace(tmp, dest / f.name)
    return len(files)


def _prepare() -> tuple[bool, str]:
    """Before the warm-up: copy the shipped kernels if there are any; returns whether they
    were used and the first-start message."""
    shipped = shipped_kernels()
    used = False
    if shipped is not None:
        try:
            used = install_shipped_kernels(shipped) > 0
        except OSError as err:  # a read-only home: the warm-up compiles (numba finds a place)
            print(f"savo: cannot copy the compiled kernels ({err})", file=sys.stderr)
    return used, _message(used)


def _write_stamp(stamp: Path, seconds: float) -> None:
    try:
        stamp.parent.mkdir(parents=True, exist_ok=True)
        info = {"executable": str(Path(sys.executable).resolve()), "seconds": round(seconds, 1)}
        stamp.write_text(json.dumps(info) + "\n", encoding="utf-8")
    except OSError as err:  # a read-only home: warm again next time, but run now
        print(f"savo: cannot write {stamp} ({err})", file=sys.stderr)


def _message(shipped: bool = False) -> str:
    if shipped:
        return (
            "First start: loading the optimisation kernels compiled with SAVO Studio "
            f"(once, {EXPECTED_SHIPPED}) into {cache_dir()}"
        )
    return (
        "First start: compiling the optimisation kernels for this computer "
        f"(once, {EXPECTED_COMPILE}) into {cache_dir()}"
    )


def _build_kernel_cache() -> int:
    """``SAVO_BUILD_KERNEL_CACHE=1 NUMBA_CACHE_DIR=... savo``: packaging/build compiles every
    kernel into the bundle this way (with NUMBA_CPU_NAME=generic), then exits."""
    seconds = warm_up()
    print(f"savo: kernels compiled in {seconds:.0f} s into {cache_dir()}", file=sys.stderr)
    return 0


def _run_cli(argv: list[str]) -> int:
    stamp = warm_stamp()
    if needs_warm_up(argv, stamp):
        _, message = _prepare()
        print(f"savo: {message} ...", file=sys.stderr, flush=True)
        seconds = warm_up()
        _write_stamp(stamp, seconds)
        print(f"savo: kernels ready in {seconds:.0f} s", file=sys.stderr, flush=True)
    from savo_gui.cli import main as cli_main

    return cli_main(argv)


def _splash(app):
    """A splash screen with the icon, the name and version, and room for one status line."""
    from PySide6.QtCore import QRect, Qt
    from PySide6.QtGui import QColor, QFont, QPainter, QPixmap
    from PySide6.QtWidgets import QSplashScreen

    from savo_gui import __version__

    pm = QPixmap(560, 220)
    pm.fill(QColor("#14233a"))
    p = QPainter(pm)
    icon = QPixmap(str(Path(getattr(sys, "_MEIPASS", ".")) / "resources/icons/savo-studio-128.png"))
    if not icon.isNull():
        p.drawPixmap(24, 24, icon)
    p.setPen(QColor("white"))
    f = QFont()
    f.setPointSize(22)
    f.setBold(True)
    p.setFont(f)
    p.drawText(QRect(172, 40, 370, 40), Qt.AlignmentFlag.AlignLeft, "SAVO Studio")
    f.setPointSize(11)
    f.setBold(False)
    p.setFont(f)
    p.drawText(QRect(172, 86, 370, 24), Qt.AlignmentFlag.AlignLeft, f"version {__version__}")
    p.end()
    splash = QSplashScreen(pm)
    splash.setObjectName("savo-first-start-splash")
    return splash


def _run_gui(argv: list[str]) -> int:
    stamp = warm_stamp()
    if not needs_warm_up(argv or ["--demo"], stamp):
        from savo_gui.gui.app import main as gui_main

        return gui_main(argv)  # no Qt before this: `savo-gui --version` needs no display

    # the first start of this executable: compile behind a splash screen
    from PySide6.QtCore import Qt, QTimer
    from PySide6.QtGui import QColor
    from PySide6.QtWidgets import QApplication

    app = QApplication.instance() or QApplication(sys.argv[:1])
    splash = _splash(app)
    splash.show()
    _, message = _prepare()
    align = Qt.AlignmentFlag.AlignBottom | Qt.AlignmentFlag.AlignHCenter
    splash.showMessage(message.replace(" into ", "\ninto "), align, QColor("white"))
    print(f"savo-gui: {message} ...", file=sys.stderr, flush=True)
    app.processEvents()
    result: dict = {}

    def work():
        try:
            result["seconds"] = warm_up()
        except Exception as err:  # the app still runs; kernels then compile on first use
            result["error"] = err

    t = threading.Thread(target=work, name="savo-warm-up", daemon=True)
    t.start()
    while t.is_alive():  # keep the splash painted while numba compiles
        app.processEvents()
        t.join(0.05)
    if "error" in result:
        print(f"savo-gui: warm-up failed: {result['error']!r}", file=sys.stderr)
    else:
        _write_stamp(stamp, result["seconds"])
        print(f"savo-gui: kernels ready in {result['seconds']:.0f} s", file=sys.stderr)
    splash.showMessage("Opening the main window ...", align, QColor("white"))
    app.processEvents()
    from savo_gui.gui.app import main as gui_main  # the GUI's modules load behind the splash

    QTimer.singleShot(0, splash.close)  # once the event loop runs, the window is up
    return gui_main(argv)


def main() -> int:
    import multiprocessing

    multiprocessing.freeze_support()  # dask/multiprocessing workers re-enter here
    if os.environ.get("SAVO_BUILD_KERNEL_CACHE") == "1":
        return _build_kernel_cache()
    argv = sys.argv[1:]
    if program(sys.argv[0]) == "gui":
        return _run_gui(argv)
    return _run_cli(argv)


if __name__ == "__main__":
    sys.exit(main())
