"""Quitting during a run prints nothing, and Help > About opens one window.

Quitting used to print ``RuntimeError: Signal source has been deleted`` twice (superqt's
``_qthreading.py``, ``returned.emit`` then ``errored.emit``): the window closed while a worker
it had started was still running (the analysis the final "stopped" update starts when the
Inspect tab shows, or the last emits of the anneal worker itself), and as the application
object goes PySide destroys every QObject Python owns, the worker's signal source among them,
before it waits for the thread pool. :func:`_as_the_application_ends` does what PySide does
then to the workers still running, so the test sees what a user saw.
"""

from __future__ import annotations

import sys
import threading
import time

import shiboken6
from gui_helpers import quick
from PySide6.QtCore import Qt, QThreadPool, QTimer
from PySide6.QtWidgets import QApplication
from superqt.utils import WorkerBase

from savo_gui.gui.about import AboutDialog

LONG = 120_000  # ms: generous, the machine is shared


def _new_window(qtbot, settings, tmp_path, interactive=False):
    from savo_gui.gui.main_window import MainWindow

    win = MainWindow(settings=settings, interactive=interactive)
    win.resize(1200, 800)
    win.run_panel.folder_edit.setText(str(tmp_path / "runs"))
    win.show()
    qtbot.waitExposed(win)
    return win


def _dispose(win) -> None:
    """Close (answering yes) and delete a window whatever state a failed test left it in."""
    if shiboken6.isValid(win):
        win.notifier.answers = [True] * 4
        win.controller.abort()
        win.controller.wait(60.0)
        win.close()
        win.deleteLater()
    QThreadPool.globalInstance().waitForDone(60_000)
    QApplication.processEvents()


def _as_the_application_ends() -> None:
    """As ``QApplication`` is destroyed (PySide's ``destroyQCoreApplication``), every QObject
    owned by Python is deleted, then the global thread pool is waited for: a superqt worker
    still running then emits from a deleted object."""
    for worker in list(WorkerBase._worker_set):
        if worker.is_running and shiboken6.isValid(worker.signals):
            shiboken6.delete(worker.signals)
            WorkerBase._worker_set.discard(worker)  # its _finished can no longer say so
    QThreadPool.globalInstance().waitForDone(60_000)


def test_quitting_during_a_run_never_prints_a_traceback(qtbot, settings, tmp_path, capfd):
    caught: list[str] = []
    hooks = (sys.excepthook, sys.unraisablehook, threading.excepthook)
    sys.excepthook = lambda t, e, tb: caught.append(f"excepthook: {t.__name__}: {e}")
    sys.unraisablehook = lambda u: caught.append(f"unraisable: {u.exc_type.__name__}: {u}")
    threading.excepthook = lambda a: caught.append(f"thread: {a.exc_type.__name__}: {a}")
    # 16 terminals from the paper's random initial tree: running within a fraction of a second
    params = quick(steps=10**9, n_end=16).replace(init_tree="random")
    win = None
    try:
        for cycle in range(20):
            win = _new_window(qtbot, settings, tmp_path)
            assert win.inputs.open_demo(), win.notifier.texts()
            win.form.set_params(params)
            # half the quits with the Inspect tab showing (the final tree is then analysed)
            if cycle % 2 == 0:
                win.tabs.setCurrentWidget(win.inspect)
            win.run_panel.start_button.click()
            qtbot.waitUntil(lambda w=win: w.controller.last_report is not None, timeout=LONG)
            assert win.controller.state == "running"
            win.notifier.answers = [True]  # "Quit while annealing?" -> yes
            win.menu_actions["quit"].trigger()
            assert not win.isVisible(), f"cycle {cycle}: the window did not close"
            running = [w for w in WorkerBase._worker_set if w.is_running]
            _as_the_application_ends()
            time.sleep(0.02)
            out, err = capfd.readouterr()
            sys.stderr.write(err)  # shown if the test fails
            assert "Traceback" not in err and "Error" not in err, f"cycle {cycle}:\n{err}"
            assert not caught, f"cycle {cycle}: {caught}"
            assert not running, f"cycle {cycle}: workers still running after the quit"
            win.deleteLater()
            QApplication.processEvents()
            win = None
    finally:
        sys.excepthook, sys.unraisablehook, threading.excepthook = hooks
        if win is not None:
            _dispose(win)


def _dialogs_opened_by(qtbot, win, do) -> list[tuple[type, str]]:
    """(class, title) of each visible top-level window (the main window aside) a moment after
    ``do()``, seen also while a modal message box would block ``do()``; each is then closed."""
    seen: list[list] = []

    def look():
        tops = [
            w
            for w in QApplication.topLevelWidgets()
            if w.isVisible() and w is not win and w.windowType() != Qt.WindowType.ToolTip
        ]
        seen.append([(type(w), w.windowTitle()) for w in tops])
        for w in tops:
            w.close()

    QTimer.singleShot(400, look)
    do()
    qtbot.waitUntil(lambda: bool(seen), timeout=10_000)
    qtbot.wait(50)
    return seen[0]


def test_help_about_opens_exactly_one_dialog_by_menu_and_by_keyboard(qtbot, settings, tmp_path):
    win = _new_window(qtbot, settings, tmp_path, interactive=True)
    try:
        about = win.menu_actions["about"]
        shown = _dialogs_opened_by(qtbot, win, about.trigger)
        assert len(shown) == 1, shown
        assert issubclass(shown[0][0], AboutDialog)

        assert not about.shortcut().isEmpty(), "About has no keyboard shortcut"
        win.activateWindow()  # a window shortcut needs the window active
        qtbot.waitUntil(lambda: QApplication.activeWindow() is win, timeout=10_000)
        key = about.shortcut()[0]
        shown = _dialogs_opened_by(
            qtbot, win, lambda: qtbot.keyClick(win, key.key(), key.keyboardModifiers())
        )
        assert len(shown) == 1, shown
        assert issubclass(shown[0][0], AboutDialog)
    finally:
        _dispose(win)
