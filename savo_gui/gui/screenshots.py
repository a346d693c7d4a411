"""Make the documentation's screenshots of the main window during a demo anneal.

    QT_QPA_PLATFORM=xcb xvfb-run -a -s "-screen 0 1700x1100x24" \\
        .venv/bin/python -m savo_gui.gui.screenshots docs/screenshots

Writes ``main-window-annealing.png`` (a quick-preview anneal of the demo, 60 % through),
``main-window-inspect.png`` (the finished tree: morphometry beside BraVa) and
``tree-territories-mirrored.png`` (the 3-D view, mirrored to the whole brain, from below).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

from PySide6.QtCore import QSettings, Qt
from PySide6.QtWidgets import QApplication

from savo_gui.core.params import preset

from .main_window import MainWindow


def _spin(app, cond, limit_s: float) -> None:
    t0 = time.perf_counter()
    while not cond() and time.perf_counter() - t0 < limit_s:
        app.processEvents()
        time.sleep(0.01)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="screenshots of SAVO Studio for the docs")
    ap.add_argument("out", type=Path)
    ap.add_argument("--steps", type=int, default=None, help="default: the quick preview's")
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    app = QApplication.instance() or QApplication(sys.argv[:1])
    tmp = Path(tempfile.mkdtemp(prefix="savo-shots-"))
    settings = QSettings(str(tmp / "settings.ini"), QSettings.Format.IniFormat)
    settings.setValue("runs_folder", str(tmp / "runs"))  # not the user's runs
    w = MainWindow(settings=settings, interactive=False)
    w.resize(1600, 1000)
    w.show()
    w.inputs.open_demo()
    params = preset("quick-preview")
    if args.steps:
        params = params.replace(steps=args.steps)
    w.form.set_params(params)
    w.run_panel.folder_edit.setText(str(tmp / "runs"))
    w.view3d.set_camera("side")
    w.start_run()
    part = int(0.6 * params.steps)  # late enough for the tree to have taken shape
    _spin(
        app,
        lambda: w.controller.last_report is not None and w.controller.last_report.step >= part,
        600,
    )
    _spin(app, lambda: False, 1.5)  # let the plots catch up
    w.plots.redraw_all()
    w.plots.wait_drawn()
    w.grab_window().save(str(args.out / "main-window-annealing.png"))
    _spin(app, lambda: w.controller.state == "finished", 600)
    w.tabs.setCurrentWidget(w.inspect)
    w.resize(1700, 1000)  # room for the figures without squeezing the parameters
    _spin(app, lambda: False, 0.3)
    w.resizeDocks([w.plots_dock, w.run_dock], [520, 300], Qt.Orientation.Horizontal)
    _spin(app, lambda: w.inspect.result is not None and not w.inspect.busy, 300)
    w.inspect.tabs.setCurrentIndex(2)  # the paper's figures
    _spin(app, lambda: False, 1.0)
    w.grab_window().save(str(args.out / "main-window-inspect.png"))
    w.runs_dock.raise_()
    w.runs_panel.refresh()
    _spin(app, lambda: any(r.state == "finished" for r in w.runs_panel.runs), 60)
    w.runs_panel.select([w.doc.run_dir])
    _spin(app, lambda: False, 0.5)
    w.grab_window().save(str(args.out / "main-window-runs.png"))
    w.view3d.set_mirrored(True)
    w.view3d.set_camera("bottom")
    w.view3d.screenshot(args.out / "tree-territories-mirrored.png")
    w.close()
    for p in sorted(args.out.glob("*.png")):
        print(p)
    return 0


if __name__ == "__main__":
    sys.exit(main())
