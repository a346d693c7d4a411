"""``savo-gui``: the desktop application.

savo-gui                   # the embedded demo (same as --demo)
savo-gui --demo
savo-gui session.savo.json # reopen a saved session
savo-gui runs/20260101-...  # reopen a run directory; Start resumes it
savo-gui labels.nii.gz     # open a label map as tissue
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from PySide6.QtCore import QTimer
from PySide6.QtWidgets import QApplication

from savo_gui import __version__

from .main_window import MainWindow
from .notifier import install_excepthook

__all__ = ["main", "build_parser", "create_window"]


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="savo-gui",
        description="SAVO Studio: grow a globally optimised arterial tree interactively.",
    )
    p.add_argument(
        "path",
        nargs="?",
        help="a session file (.json), a run directory or a tissue label map to open",
    )
    p.add_argument(
        "--demo",
        action="store_true",
        help="open the embedded demo (the default when no path is given)",
    )
    p.add_argument(
        "--log-file",
        type=Path,
        default=None,
        help="where unexpected errors are logged (default: the user data folder)",
    )
    p.add_argument("--version", action="version", version=f"savo-gui {__version__}")
    return p


def create_window(args, settings=None, interactive: bool = True) -> MainWindow:
    """The window with ``args`` opened (after the event loop starts, so it shows at once)."""
    win = MainWindow(settings=settings, interactive=interactive)
    opener = _Opener(win, args)
    QTimer.singleShot(0, opener.run)
    win._opener = opener  # keep it alive until it has run
    return win


class _Opener:
    def __init__(self, win: MainWindow, args):
        self.win, self.args = win, args

    def run(self) -> None:
        if self.args.path:
            self.win.inputs.open_path(self.args.path)
            if self.args.demo and self.win.doc.tissue is None:
                self.win.inputs.open_demo()
        else:
            self.win.inputs.open_demo()


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    app = QApplication.instance() or QApplication(sys.argv[:1])
    app.setApplicationName("SAVO Studio")
    app.setOrganizationName("SAVO")
    win = create_window(args)
    log_path, uninstall = install_excepthook(win.notifier, args.log_file)
    win.show()
    try:
        return int(app.exec())
    finally:
        uninstall()


if __name__ == "__main__":
    sys.exit(main())
