"""The window keeps the size the user gave it: nothing a run or a tab shows widens it (long
lines wrap, long tables scroll), and its geometry and dock layout come back on the next
launch (QSettings, here a temporary file: never the user's)."""

from __future__ import annotations

from gui_helpers import quick
from PySide6.QtWidgets import QApplication

LONG = 120_000  # ms: generous, the machine is shared


def _settle(qtbot) -> None:
    """Let layouts and the window manager act on what changed."""
    for _ in range(3):
        QApplication.processEvents()
        qtbot.wait(60)


def test_start_and_the_inspect_tab_do_not_widen_the_window(demo_window, qtbot):
    w = demo_window
    w.resize(1400, 900)
    _settle(qtbot)
    size0 = w.size()
    sizes = {"before Start": size0}
    w.form.set_params(quick(steps=600_000))
    w.run_panel.start_button.click()
    qtbot.waitUntil(lambda: w.controller.state == "running", timeout=LONG)
    qtbot.waitUntil(lambda: "steps/s" in w.run_panel.rate_label.text(), timeout=LONG)
    _settle(qtbot)
    sizes["running"] = w.size()
    qtbot.waitUntil(lambda: w.controller.state == "finished", timeout=LONG)
    _settle(qtbot)
    sizes["finished"] = w.size()
    w.tabs.setCurrentWidget(w.inspect)  # analyses the finished tree shown
    qtbot.waitUntil(lambda: w.inspect.result is not None and not w.inspect.busy, timeout=LONG)
    assert w.inspect.territory_table.rowCount() > 0
    for tab in range(w.inspect.tabs.count()):  # every page of the Inspect tab
        w.inspect.tabs.setCurrentIndex(tab)
        _settle(qtbot)
        sizes[f"Inspect: {w.inspect.tabs.tabText(tab)}"] = w.size()
    grown = {k: (s.width(), s.height()) for k, s in sizes.items() if s != size0}
    assert not grown, f"from {size0.width()}x{size0.height()}: {grown}"
    # and what the docks need leaves room: the window could be narrower still
    assert w.minimumSizeHint().width() <= size0.width()


#: one launch of the application in a process of its own: "save" sizes the window and
#: rearranges its docks, then quits; "show" reports what the window came up with
_LAUNCH = """
import json, sys
from PySide6.QtCore import Qt
from PySide6.QtWidgets import QApplication
from savo_gui.gui.main_window import MainWindow

app = QApplication(sys.argv[:1])
app.setApplicationName("SAVO Studio")
app.setOrganizationName("SAVO")
win = MainWindow(interactive=False)  # the default settings: QSettings("SAVO", "SAVO Studio")
out = {"before_show": [win.width(), win.height()]}
win.show()
for _ in range(20):
    app.processEvents()
if sys.argv[1] == "save":
    win.resize(1234, 777)
    win.move(101, 57)
    win.addDockWidget(Qt.DockWidgetArea.RightDockWidgetArea, win.run_dock)
    win.plots_dock.hide()
    for _ in range(20):
        app.processEvents()
out.update(
    size=[win.width(), win.height()],
    pos=[win.geometry().x(), win.geometry().y()],
    run_dock_right=win.dockWidgetArea(win.run_dock) == Qt.DockWidgetArea.RightDockWidgetArea,
    plots_dock_visible=win.plots_dock.isVisible(),
    screen=[win.screen().availableGeometry().width(), win.screen().availableGeometry().height()],
)
win.close()
print("RESULT", json.dumps(out))
"""


def _launch(what: str, env: dict) -> dict:
    import json
    import subprocess
    import sys

    r = subprocess.run(
        [sys.executable, "-c", _LAUNCH, what],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    line = next(ln for ln in r.stdout.splitlines() if ln.startswith("RESULT "))
    return json.loads(line.removeprefix("RESULT "))


def test_geometry_and_dock_layout_are_restored_on_the_next_launch(tmp_path):
    """Two launches of the application, each a process of its own on a 1920x1080 screen (the
    tests' own screen is smaller than the window, which Qt would shrink a restored window to
    fit), the user's settings folder pointed at a temporary one."""
    import os

    from pyvirtualdisplay import Display

    config = tmp_path / "config"
    with Display(visible=False, size=(1920, 1080), color_depth=24) as screen:
        env = {
            **os.environ,
            "DISPLAY": f":{screen.display}",
            "QT_QPA_PLATFORM": "xcb",
            "XDG_CONFIG_HOME": str(config),  # where QSettings("SAVO", ...) lives on Linux
            "HOME": str(tmp_path),
        }
        env.pop("WAYLAND_DISPLAY", None)
        first = _launch("save", env)
        assert first["screen"][0] >= 1900, first
        assert first["size"] == [1234, 777], first
        # the first launch: wide enough for the docks and views, within the screen
        assert 1500 <= first["before_show"][0] <= first["screen"][0], first
        assert first["before_show"][1] == 950, first
        assert (config / "SAVO" / "SAVO Studio.conf").is_file()
        second = _launch("show", env)
    assert second["before_show"] == [1234, 777], second
    assert second["size"] == [1234, 777] and second["pos"] == first["pos"], (first, second)
    assert second["run_dock_right"] and not second["plots_dock_visible"], second
