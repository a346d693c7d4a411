"""*Export > Render with POV-Ray*: the picture's file, size and view; the scene written and
rendered by POV-Ray (``io.povray.render_povray``, as ``savo export --render``) in a worker
thread, with its progress and a Cancel that stops POV-Ray; then the picture and its path.
"""

from __future__ import annotations

import os
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from PySide6.QtCore import Qt, QTimer
from PySide6.QtGui import QPixmap
from PySide6.QtWidgets import (
    QComboBox,
    QDialog,
    QFileDialog,
    QFormLayout,
    QFrame,
    QHBoxLayout,
    QLabel,
    QLineEdit,
    QProgressBar,
    QPushButton,
    QSpinBox,
    QVBoxLayout,
    QWidget,
)
from superqt.utils import create_worker

from savo_gui.io.povray import PovRayCancelled, render_povray

from .notifier import describe_error
from .tree_exports import typed_path

__all__ = ["RenderDialog", "RenderOutcome", "render_job", "VIEW_WORDS"]

#: POV-Ray camera views (io.povray.VIEWS), in words
VIEW_WORDS = {
    "inferior": "from below (the paper's view)",
    "superior": "from above",
    "left": "from the left",
    "right": "from the right",
    "anterior": "from the front",
    "posterior": "from behind",
}
#: the largest preview shown (the picture itself keeps its size)
PREVIEW_PX = (720, 540)


@dataclass
class RenderOutcome:
    """What a render gave: the picture and the seconds POV-Ray took, or why not."""

    picture: Path | None = None
    seconds: float = 0.0
    error: BaseException | None = None
    cancelled: bool = False


class _Progress:
    """The fraction rendered, set by the worker thread, read by the dialog's timer."""

    def __init__(self) -> None:
        self.fraction = 0.0

    def set(self, fraction: float) -> None:
        self.fraction = float(fraction)


def render_job(write_scene, picture: Path, cancel: threading.Event, progress) -> RenderOutcome:
    """Write the scene (``write_scene()`` -> PovScene) and render it to ``picture``: run in a
    worker thread. Never raises: superqt drops a RuntimeError raised in a worker, and
    POV-Ray's errors are RuntimeErrors."""
    try:
        scene = write_scene()
        png, seconds = render_povray(scene, progress=progress, cancel=cancel)
        if png != picture:  # the name the user typed ("Picture.PNG")
            os.replace(png, picture)
        return RenderOutcome(picture, seconds)
    except PovRayCancelled:
        return RenderOutcome(cancelled=True)
    except Exception as e:  # reported by the dialog
        return RenderOutcome(error=e)


class RenderDialog(QDialog):
    """The picture's file, size and view; Render; the progress; the picture."""

    def __init__(self, actions):
        super().__init__(actions.w)
        self.actions = actions
        self.setWindowTitle(actions.title("export_render"))
        self.worker = None
        self.outcome: RenderOutcome | None = None
        self._cancel = threading.Event()
        self._progress = _Progress()
        self._t0 = 0.0
        self._size = (0, 0)

        self.path_edit = QLineEdit(str(actions.start_folder() / (actions.stem() + ".png")))
        browse = QPushButton("Browse...")
        browse.clicked.connect(self._browse)
        path_row = QWidget()
        row = QHBoxLayout(path_row)
        row.setContentsMargins(0, 0, 0, 0)
        row.addWidget(self.path_edit, 1)
        row.addWidget(browse)
        self.width_spin, self.height_spin = _pixels(1600), _pixels(1200)
        size_row = QWidget()
        row = QHBoxLayout(size_row)
        row.setContentsMargins(0, 0, 0, 0)
        for wdg in (self.width_spin, QLabel("x"), self.height_spin, QLabel("pixels")):
            row.addWidget(wdg)
        row.addStretch(1)
        self.view_box = QComboBox()
        for key, words in VIEW_WORDS.items():
            self.view_box.addItem(words, key)
        form = QFormLayout()
        form.addRow("Picture", path_row)
        form.addRow("Size", size_row)
        form.addRow("View", self.view_box)
        note = QLabel(
            "The scene (.pov and .ini) is written beside the picture, with the 3-D view's "
            "radius scale and mirroring; POV-Ray then renders it. Closing this window "
            "cancels a render."
        )
        note.setWordWrap(True)

        # everything has its place from the start: the dialog does not grow as a render goes
        self.progress_bar = QProgressBar()
        self.progress_bar.setRange(0, 100)
        self.progress_bar.setEnabled(False)
        self.state_label = QLabel("")
        self.state_label.setWordWrap(True)
        self.preview = QLabel("The rendered picture appears here.")
        self.preview.setAlignment(Qt.AlignmentFlag.AlignCenter)
        self.preview.setMinimumSize(PREVIEW_PX[0] // 2, PREVIEW_PX[1] // 2)
        self.preview.setFrameShape(QFrame.Shape.StyledPanel)
        self.path_label = QLabel("")
        self.path_label.setWordWrap(True)
        self.path_label.setTextInteractionFlags(Qt.TextInteractionFlag.TextSelectableByMouse)

        self.render_button = QPushButton("Render")
        self.render_button.setDefault(True)
        self.render_button.clicked.connect(self.start)
        self.cancel_button = QPushButton("Cancel render")
        self.cancel_button.setEnabled(False)
        self.cancel_button.clicked.connect(self.cancel)
        close = QPushButton("Close")
        close.clicked.connect(self.close)
        buttons = QHBoxLayout()
        buttons.addStretch(1)
        for b in (self.render_button, self.cancel_button, close):
            buttons.addWidget(b)

        lay = QVBoxLayout(self)
        lay.addLayout(form)
        lay.addWidget(note)
        lay.addWidget(self.progress_bar)
        lay.addWidget(self.state_label)
        lay.addWidget(self.preview, 1)
        lay.addWidget(self.path_label)
        lay.addLayout(buttons)

        self._timer = QTimer(self)
        self._timer.setInterval(200)
        self._timer.timeout.connect(self._show_progress)
        self.setMinimumWidth(PREVIEW_PX[0] // 2 + 160)
        self.resize(PREVIEW_PX[0] + 40, PREVIEW_PX[1] + 260)

    @property
    def busy(self) -> bool:
        return self.worker is not None

    def _browse(self) -> None:
        path, _ = QFileDialog.getSaveFileName(
            self, "Save the rendered picture as", self.path_edit.text(), "PNG (*.png)"
        )
        if path:
            self.path_edit.setText(path)

    def start(self) -> None:
        """Write the scene beside the picture and render it in a worker thread."""
        if self.busy:
            return
        text = self.path_edit.text().strip()
        if not text:
            self.state_label.setText("Give the picture a file name (Browse...).")
            return
        picture = typed_path(text, (".png",))
        stem = picture.with_name(picture.name[: -len(".png")])
        self._size = (self.width_spin.value(), self.height_spin.value())
        write_scene = self.actions.scene_writer(
            stem.with_name(stem.name + ".pov"),
            width=self._size[0],
            height=self._size[1],
            view=self.view_box.currentData(),
        )
        self.outcome = None
        self._cancel = threading.Event()
        self._progress = _Progress()
        self._t0 = time.perf_counter()
        self.preview.clear()
        self.path_label.setText("")
        self.progress_bar.setValue(0)
        self.progress_bar.setEnabled(True)
        self.render_button.setEnabled(False)
        self.cancel_button.setEnabled(True)
        self.worker = create_worker(
            render_job,
            write_scene,
            picture,
            self._cancel,
            self._progress.set,
            _start_thread=False,
            _ignore_errors=True,
        )
        self.worker.returned.connect(self._on_done)
        self.worker.finished.connect(self._on_finished)
        self._show_progress()
        self._timer.start()
        self.worker.start()

    def cancel(self) -> None:
        """Stop POV-Ray (no picture is left)."""
        if self.busy:
            self._cancel.set()
            self.state_label.setText("Cancelling...")

    def _show_progress(self) -> None:
        if not self.busy:
            return
        pct = int(100 * self._progress.fraction)
        self.progress_bar.setValue(pct)
        if not self._cancel.is_set():
            w, h = self._size
            self.state_label.setText(
                f"Rendering {w} x {h} pixels with POV-Ray: {pct} %, "
                f"{time.perf_counter() - self._t0:.0f} s"
            )

    def _on_done(self, outcome: RenderOutcome) -> None:
        self.outcome = outcome
        notifier, title = self.actions.w.notifier, self.actions.title("export_render")
        if outcome.picture is None:
            self.preview.setText("No picture.")
        if outcome.cancelled:
            self.state_label.setText("Render cancelled; no picture written.")
            notifier.status("POV-Ray render cancelled")
        elif outcome.error is not None:
            text = describe_error(outcome.error)
            self.state_label.setText(f"The render failed: {text}")
            notifier.error(title, text)
        else:
            p = outcome.picture
            pix = QPixmap(str(p))
            shown = pix
            if pix.width() > PREVIEW_PX[0] or pix.height() > PREVIEW_PX[1]:  # never enlarged
                shown = pix.scaled(*PREVIEW_PX, Qt.AspectRatioMode.KeepAspectRatio,
                                   Qt.TransformationMode.SmoothTransformation)  # fmt: skip
            self.preview.setPixmap(shown)
            w, h = pix.width(), pix.height()
            self.state_label.setText(f"Rendered {w} x {h} pixels in {outcome.seconds:.1f} s.")
            self.path_label.setText(
                f"{p}\n(scene: {p.with_suffix('.pov').name}, {p.with_suffix('.ini').name})"
            )
            notifier.status(f"Rendered {p} ({w} x {h}) in {outcome.seconds:.1f} s")
            self.actions.w.settings.set_last_export_folder(p.parent)

    def _on_finished(self) -> None:
        self.worker = None
        self._timer.stop()
        self.progress_bar.setEnabled(False)
        self.render_button.setEnabled(True)
        self.cancel_button.setEnabled(False)

    def reject(self) -> None:
        self.cancel()  # closing the dialog (Close, Escape, the title bar) stops POV-Ray
        super().reject()


def _pixels(value: int) -> QSpinBox:
    s = QSpinBox()
    s.setRange(16, 8000)
    s.setSingleStep(100)
    s.setValue(value)
    return s
