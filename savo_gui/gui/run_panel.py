"""Run controls: Start / Pause / Resume / Stop, seed, run folder, progress with rate and ETA."""

from __future__ import annotations

import math

from PySide6.QtCore import Signal
from PySide6.QtWidgets import (
    QGridLayout,
    QHBoxLayout,
    QLabel,
    QLineEdit,
    QProgressBar,
    QPushButton,
    QSpinBox,
    QWidget,
)

__all__ = ["RunPanel", "format_duration"]


def format_duration(seconds: float) -> str:
    if not math.isfinite(seconds) or seconds < 0:
        return "--"
    s = int(round(seconds))
    d, s = divmod(s, 86400)
    h, s = divmod(s, 3600)
    m, s = divmod(s, 60)
    if d:
        return f"{d}d {h}h"
    if h:
        return f"{h}h {m:02d}m"
    return f"{m}m {s:02d}s" if m else f"{s}s"


class RunPanel(QWidget):
    startRequested = Signal()
    pauseRequested = Signal()
    resumeRequested = Signal()
    stopRequested = Signal()
    browseRequested = Signal()

    def __init__(self, parent=None):
        super().__init__(parent)
        g = QGridLayout(self)
        g.setContentsMargins(2, 2, 2, 2)
        row = QHBoxLayout()
        self.start_button = QPushButton("Start")
        self.pause_button = QPushButton("Pause")
        self.resume_button = QPushButton("Resume")
        self.stop_button = QPushButton("Stop")
        for b, sig in (
            (self.start_button, self.startRequested),
            (self.pause_button, self.pauseRequested),
            (self.resume_button, self.resumeRequested),
            (self.stop_button, self.stopRequested),
        ):
            b.clicked.connect(sig)
            row.addWidget(b)
        g.addLayout(row, 0, 0, 1, 3)
        g.addWidget(QLabel("Seed"), 1, 0)
        self.seed_spin = QSpinBox()
        self.seed_spin.setRange(0, 2**31 - 1)
        self.seed_spin.setToolTip("Seeds everything random; the same seed gives the same tree")
        g.addWidget(self.seed_spin, 1, 1, 1, 2)
        g.addWidget(QLabel("Runs folder"), 2, 0)
        self.folder_edit = QLineEdit()
        self.folder_edit.setToolTip("Each Start makes a new run directory in this folder")
        g.addWidget(self.folder_edit, 2, 1)
        self.browse_button = QPushButton("...")
        self.browse_button.clicked.connect(self.browseRequested)
        g.addWidget(self.browse_button, 2, 2)
        self.progress = QProgressBar()
        self.progress.setRange(0, 1000)
        self.progress.setFormat("%p%")
        g.addWidget(self.progress, 3, 0, 1, 3)
        self.rate_label = QLabel("")
        self.rate_label.setObjectName("rate_label")
        g.addWidget(self.rate_label, 4, 0, 1, 3)
        self.why_label = QLabel("")
        self.why_label.setWordWrap(True)
        self.why_label.setStyleSheet("color: #8a5a00")
        g.addWidget(self.why_label, 5, 0, 1, 3)
        self._rate = None
        self.set_state("idle", can_start=False, why="open a tissue and set the root")

    def set_state(self, state: str, can_start: bool, why: str = "", resumable: bool = False):
        """Enable the buttons for ``state``; Start only when ``can_start`` (else say ``why``)."""
        active = state in ("starting", "running", "pausing", "paused", "stopping")
        self.start_button.setEnabled(can_start and not active)
        self.start_button.setText("Resume run" if resumable and not active else "Start")
        self.pause_button.setEnabled(state == "running")
        self.resume_button.setEnabled(state in ("paused", "pausing"))
        self.stop_button.setEnabled(state in ("starting", "running", "pausing", "paused"))
        self.seed_spin.setEnabled(not active)
        self.folder_edit.setEnabled(not active)
        self.browse_button.setEnabled(not active)
        self.why_label.setText("" if (can_start or active) else why)
        if state == "starting":
            self.rate_label.setText("building the initial tree...")
            self._rate = None

    def show_report(self, report) -> None:
        total = max(1, int(report.steps_total))
        self.progress.setValue(round(1000 * min(1.0, report.step / total)))
        r = float(report.steps_per_second)
        self._rate = r if self._rate is None else 0.8 * self._rate + 0.2 * r
        eta = (total - report.step) / self._rate if self._rate > 0 else float("nan")
        self.rate_label.setText(
            f"step {report.step:,} / {total:,}   {self._rate:,.0f} steps/s   "
            f"ETA {format_duration(eta)}   T {report.temperature:.3g}"
        )

    def show_done(self, text: str) -> None:
        self.rate_label.setText(text)
