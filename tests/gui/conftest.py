"""GUI test fixtures: an isolated QSettings, a non-interactive main window, and teardown that
stops every worker and closes every pyvista plotter (a test that leaves one open fails).

The tests run headless under Xvfb (pytest-xvfb) with ``QT_QPA_PLATFORM=xcb``: Qt's
``offscreen`` platform gives VTK no OpenGL context.
"""

from __future__ import annotations

import os

os.environ.setdefault("QT_QPA_PLATFORM", "xcb")

import pytest
from gui_helpers import quick
from PySide6.QtCore import QSettings, QThreadPool
from pyvista.plotting.plotter import _ALL_PLOTTERS
from superqt.utils import WorkerBase


@pytest.fixture(autouse=True)
def _no_leaked_plotters():
    """Every test closes its plotters; any left open fails the test (as pyvista's own)."""
    before = set(_ALL_PLOTTERS)
    yield
    leaked = [k for k in _ALL_PLOTTERS if k not in before]
    for k in leaked:
        _ALL_PLOTTERS[k].close()
    assert not leaked, f"test left {len(leaked)} pyvista plotter(s) open"


@pytest.fixture
def settings(tmp_path) -> QSettings:
    """A fresh QSettings whose runs folder is the test's own (never the user's ~/savo-runs,
    which the Runs panel lists and the offer to resume looks in)."""
    s = QSettings(str(tmp_path / "settings.ini"), QSettings.Format.IniFormat)
    s.setValue("runs_folder", str(tmp_path / "runs"))
    return s


def _teardown(win) -> None:
    win.notifier.answers = [True] * 4  # "quit while annealing?" -> yes
    win.controller.abort()
    win.controller.wait(60.0)
    WorkerBase.await_workers(60_000)
    QThreadPool.globalInstance().waitForDone(60_000)
    win.controller.pool.waitForDone(60_000)
    win.close()


@pytest.fixture
def make_window(qtbot, settings, tmp_path):
    """Factory for main windows (non-interactive notifier); all are torn down after the test."""
    from savo_gui.gui.main_window import MainWindow

    made = []

    def make(**kw):
        win = MainWindow(settings=settings, interactive=False, **kw)
        qtbot.addWidget(win)
        win.resize(1400, 900)
        win.run_panel.folder_edit.setText(str(tmp_path / "runs"))
        win.show()
        qtbot.waitExposed(win)
        made.append(win)
        return win

    yield make
    for win in made:
        _teardown(win)


@pytest.fixture
def window(make_window):
    return make_window()


@pytest.fixture
def demo_window(window, qtbot):
    assert window.inputs.open_demo(), window.notifier.texts()
    qtbot.waitUntil(lambda: window.slices.views["axial"]._qimage is not None, timeout=10_000)
    return window


@pytest.fixture(scope="session")
def finished_run(tmp_path_factory):
    """A small finished run of the demo, made once (no GUI): its run directory."""
    from savo_gui.io.demo import load_demo
    from savo_gui.io.rundir import RunDirectory

    demo = load_demo()
    out = tmp_path_factory.mktemp("runs") / "demo-run"
    params = quick(steps=300_000)
    rd = RunDirectory.create(out, demo.tissue, demo.root_mm, params, seed=3)
    ann = rd.new_annealer()
    while not ann.done:
        rd.record(ann.run(100_000))
    rd.finish(ann)
    return out
