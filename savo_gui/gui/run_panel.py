"""Run controls: Start / Pause / Resume / Stop, seed, run folder, progress with rate and ETA.

The progress line (step, rate, time left, temperature) stays up when the run is paused or
stopped, marked so; what the run is doing is a line of its own under it. The percentage is a
label beside the bar, in the window's text colour: text drawn on the bar itself is white over
the filled part and dark over the rest, so at some fills a digit vanished ("?7%").
"""

from __future__ import annotations

import math

from PySide6.QtCore import Qt, Signal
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

__all__ = ["RunPanel", "format_duration", "STATE_TEXT"]

#: the line under the progress for each controller state
STATE_TEXT = {
    "idle": "",
    "starting": "Building the initial tree...",
    "running": "",
    "pausing": "Pausing...",
    "paused": "Paused: Resume continues, Stop saves the run",
    "stopping": "Stopping: saving the run directory...",
    "stopped": "Stopped: the run directory holds a checkpoint; Resume run continues it",
    "finished": "Finished",
    "failed": "The run failed (see the message)",
}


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
        bar = QHBoxLayout()
        self.progress = QProgressBar()
        self.progress.setRange(0, 1000)
        self.progress.setTextVisible(False)  # the percentage is the label beside it
        bar.addWidget(self.progress, 1)
        self.percent_label = QLabel("0 %")
        self.percent_label.setObjectName("percent_label")
        self.percent_label.setAlignment(Qt.AlignmentFlag.AlignRight | Qt.AlignmentFlag.AlignVCenter)
        self.percent_label.setMinimumWidth(
            self.percent_label.fontMetrics().horizontalAdvance("100.0 %") + 4
        )
        bar.addWidget(self.percent_label)
        g.addLayout(bar, 3, 0, 1, 3)
        self.rate_label = QLabel("")
        self.rate_label.setObjectName("rate_label")
        g.addWidget(self.rate_label, 4, 0, 1, 3)
        self.state_label = QLabel("")
        self.state_label.setObjectName("run_state")
        self.state_label.setWordWrap(True)
        g.addWidget(self.state_label, 5, 0, 1, 3)
        self.why_label = QLabel("")
        self.why_label.setWordWrap(True)
        self.why_label.setStyleSheet("color: #8a5a00")
        g.addWidget(self.why_label, 6, 0, 1, 3)
        self._rate = None
        self._report = None
        self._state = "idle"
        self.set_state("idle", can_start=False, why="open a tissue and set the root")

    def set_state(
        self,
        state: str,
        can_start: bool,
        why: str = "",
        resumable: bool = False,
        estimate: str = "",
    ):
        """Enable the buttons for ``state``; Start only when ``can_start`` (else say ``why``);
        ``estimate`` (how long a new run would take) is shown when Start would begin one."""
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
        if state == "starting" and self._state != "starting":  # a new run: nothing shown yet
            self._rate = None
            self._report = None
            self.progress.setValue(0)
            self.percent_label.setText("0 %")
            self.rate_label.setText("")
        if state != self._state:
            self._state = state
            self._show_progress_line()
        text = STATE_TEXT.get(state, "")
        if state in ("stopped", "failed") and not resumable and can_start:
            # the settings differ from the stopped run's (or it cannot resume): Start begins anew
            text = "Start begins a new run with these settings (the stopped run stays in Runs)"
        if estimate and can_start and not active and not resumable:
            text = f"{text}\n{estimate}" if text else estimate
        self.state_label.setText(text)

    @property
    def rate(self) -> float | None:
        """The smoothed steps/s of the run shown (None before its first report)."""
        return self._rate

    def show_report(self, report) -> None:
        """A chunk's progress (``ChunkReport``): the bar, the percentage and the line."""
        total = max(1, int(report.steps_total))
        frac = min(1.0, report.step / total)
        self.progress.setValue(round(1000 * frac))
        self.percent_label.setText(f"{100 * frac:.1f} %" if frac < 1 else "100 %")
        r = float(report.steps_per_second)
        if r > 0:  # a report without a rate (no time measured) keeps the last one
            self._rate = r if self._rate is None else 0.8 * self._rate + 0.2 * r
        self._report = report
        self._show_progress_line()

    def _show_progress_line(self) -> None:
        rep = self._report
        if rep is None:
            return
        total = max(1, int(rep.steps_total))
        rate = self._rate or 0.0
        left = (total - rep.step) / rate if rate > 0 else float("nan")
        if rep.step >= total:
            eta = "done"
        elif self._state in ("paused", "pausing"):
            eta = f"ETA {format_duration(left)} once resumed"
        elif self._state in ("stopping", "stopped", "failed"):
            eta = f"{format_duration(left)} left if resumed"
        else:
            eta = f"ETA {format_duration(left)}"
        parts = (
            f"step {rep.step:,} / {total:,}",
            f"{rate:,.0f} steps/s",
            eta,
            f"temperature {rep.temperature:.3g}",
        )
        # the line wraps between its parts, never inside one (no "T" left above its value)
        self.rate_label.setText("   ".join(p.replace(" ", "\u00a0") for p in parts))
