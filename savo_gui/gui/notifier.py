"""Messages to the user, and the last line of defence against unexpected exceptions.

Every message the GUI shows goes through one :class:`Notifier`: status-bar notes, warnings,
errors and yes/no questions. In the application it shows dialogs; tests (and scripted use)
switch it to ``interactive = False``, when it records each message in :attr:`Notifier.log`
and answers questions from :attr:`Notifier.answers`, so nothing ever blocks.

:func:`install_excepthook` routes an exception nobody caught to a log file and an error
dialog instead of a silent crash; :data:`USER_ERRORS` are the exceptions a user can cause
(bad files, full disks, read-only folders, corrupt checkpoints), which the window reports
as readable messages and then carries on.
"""

from __future__ import annotations

import errno
import logging
import sys
import traceback
from dataclasses import dataclass
from pathlib import Path

from PySide6.QtCore import QObject, QStandardPaths, Signal
from PySide6.QtWidgets import QMessageBox, QWidget

from savo_gui.core.annealer import CheckpointError
from savo_gui.io.rundir import RunDirError

__all__ = [
    "NO_TREE",
    "Notifier",
    "Message",
    "USER_ERRORS",
    "install_excepthook",
    "default_log_path",
]

log = logging.getLogger("savo_gui.gui")

#: Exceptions caused by what the user did or by their machine, not by a bug: shown as a
#: readable message (``str(err)``), after which the application simply carries on.
#: ValueError covers io's InputError, core's TissueError, ParamError and RootError;
#: OSError covers full disks, read-only folders and missing files; CheckpointError and
#: RunDirError (corrupt checkpoints, unusable run folders) are RuntimeErrors.
USER_ERRORS: tuple[type[BaseException], ...] = (ValueError, OSError, CheckpointError, RunDirError)

#: the status line for an action that needs a tree when there is none
NO_TREE = "No tree yet: start an anneal or open a run directory"


@dataclass
class Message:
    level: str  # "status", "info", "warning", "error", "question"
    title: str
    text: str


def describe_error(err: BaseException) -> str:
    """A one-paragraph, traceback-free description of a user error."""
    if isinstance(err, OSError) and err.filename and err.strerror:
        hint = {
            errno.ENOSPC: "the disk is full; free some space or choose another folder",
            errno.EROFS: "the folder is read-only; choose a folder you can write to",
            errno.EACCES: "permission denied; choose a folder you can write to",
            errno.EPERM: "not permitted here; choose a folder you can write to",
            errno.ENOENT: "no such file or folder; check the name, or choose the file again",
            errno.EISDIR: "a folder of this name is in the way; choose another name or folder",
        }.get(err.errno, err.strerror)
        return f"{err.filename}: {hint}"
    return str(err) or type(err).__name__


class Notifier(QObject):
    """Shows (or, non-interactively, records) every message for one window."""

    statusMessage = Signal(str)
    messageShown = Signal(object)  # Message

    def __init__(self, parent_widget: QWidget | None = None, interactive: bool = True):
        super().__init__()
        self.parent_widget = parent_widget
        self.interactive = interactive
        self.log: list[Message] = []
        #: answers given to questions when not interactive (popped in order; default True)
        self.answers: list[bool] = []

    def _record(self, level: str, title: str, text: str) -> Message:
        m = Message(level, title, text)
        self.log.append(m)
        if level in ("warning", "error"):
            log.warning("%s: %s", title, text)
        self.messageShown.emit(m)
        return m

    def status(self, text: str) -> None:
        """A short note in the status bar (no dialog)."""
        self._record("status", "", text)
        self.statusMessage.emit(text)

    def info(self, title: str, text: str) -> None:
        self._record("info", title, text)
        self.statusMessage.emit(text)
        if self.interactive:
            QMessageBox.information(self.parent_widget, title, text)

    def warning(self, title: str, text: str) -> None:
        self._record("warning", title, text)
        self.statusMessage.emit(f"{title}: {text}")
        if self.interactive:
            QMessageBox.warning(self.parent_widget, title, text)

    def error(self, title: str, text: str) -> None:
        """``title`` says what the user did, in the menu's words ("File > Open angiogram");
        ``text`` what went wrong and what to do."""
        self._record("error", title, text)
        self.statusMessage.emit(f"{title}: {text}")
        if self.interactive:
            box = QMessageBox(QMessageBox.Icon.Critical, title, title, parent=self.parent_widget)
            box.setInformativeText(text)  # the action in the box too, not only its title bar
            box.exec()

    def user_error(self, title: str, err: BaseException) -> None:
        """Report an exception from :data:`USER_ERRORS` readably."""
        self.error(title, describe_error(err))

    def ask(self, title: str, question: str) -> bool:
        self._record("question", title, question)
        if not self.interactive:
            return self.answers.pop(0) if self.answers else True
        btn = QMessageBox.question(
            self.parent_widget,
            title,
            question,
            QMessageBox.StandardButton.Yes | QMessageBox.StandardButton.No,
        )
        return btn == QMessageBox.StandardButton.Yes

    # --- for tests ---
    def messages(self, level: str | None = None) -> list[Message]:
        return [m for m in self.log if level is None or m.level == level]

    def texts(self, level: str | None = None) -> str:
        return "\n".join(f"{m.title}: {m.text}" for m in self.messages(level))


def default_log_path() -> Path:
    base = QStandardPaths.writableLocation(QStandardPaths.StandardLocation.AppLocalDataLocation)
    return Path(base or Path.home() / ".savo-studio") / "savo-gui.log"


def install_excepthook(notifier: Notifier, log_path: Path | None = None):
    """Log uncaught exceptions to ``log_path`` and report them through ``notifier``.

    Returns ``(log_path, uninstall)``; ``uninstall()`` restores the previous hook and closes
    the log file.
    """
    log_path = Path(log_path or default_log_path())
    try:
        log_path.parent.mkdir(parents=True, exist_ok=True)
        handler: logging.Handler = logging.FileHandler(log_path, encoding="utf-8")
    except OSError:
        handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(name)s: %(message)s"))
    log.addHandler(handler)
    log.setLevel(logging.INFO)

    def hook(exc_type, exc, tb):
        if issubclass(exc_type, KeyboardInterrupt):
            sys.__excepthook__(exc_type, exc, tb)
            return
        text = "".join(traceback.format_exception(exc_type, exc, tb))
        log.error("unexpected exception\n%s", text)
        notifier.error(
            "Unexpected error",
            f"{exc_type.__name__}: {exc}\n\nThe application keeps running; details are in "
            f"{log_path}. Please report this with that file.",
        )

    previous = sys.excepthook
    sys.excepthook = hook

    def uninstall() -> None:
        if sys.excepthook is hook:
            sys.excepthook = previous
        log.removeHandler(handler)
        handler.close()

    return log_path, uninstall
