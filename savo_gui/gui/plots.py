"""Live plots of an anneal: cost terms, temperature and acceptance rates against step.

Three small FigureCanvasQTAgg canvases rather than one figure with three axes: a timer
redraws at most one dirty canvas per tick, so no single redraw holds the event loop for long
(one small canvas draws in ~15 ms under Xvfb, a 2x2 figure in ~70 ms).
"""

from __future__ import annotations

import numpy as np
from matplotlib.backends.backend_qtagg import FigureCanvasQTAgg
from matplotlib.figure import Figure
from PySide6.QtCore import QSize, QTimer
from PySide6.QtWidgets import QVBoxLayout, QWidget

__all__ = ["LivePlots", "MOVE_LABELS"]

MOVE_LABELS = {
    "bif_small": "bifurcation, small",
    "bif_large": "bifurcation, large",
    "term_small": "terminal, small",
    "term_large": "terminal, large",
    "swap": "swap",
}
_MAX_POINTS = 3000


def _positive(a) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    return np.where(a > 0, a, np.nan)


def _thin(n: int) -> slice:
    return slice(None, None, max(1, int(np.ceil(n / _MAX_POINTS))))


class _Canvas(FigureCanvasQTAgg):
    def __init__(self, title: str, ylabel: str, log: bool):
        # fixed margins: constrained layout doubles the draw time (tight bboxes every draw)
        fig = Figure(figsize=(4.0, 1.9), dpi=90)
        fig.subplots_adjust(left=0.17, right=0.97, top=0.87, bottom=0.24)
        super().__init__(fig)
        self.ax = fig.add_subplot()
        self.ax.set_title(title, fontsize=9)
        self.ax.set_ylabel(ylabel, fontsize=8)
        self.ax.tick_params(labelsize=7)
        self.ax.set_xlabel("step", fontsize=8)
        if log:
            self.ax.set_yscale("log")
        self.ax.grid(True, alpha=0.3)
        self.lines: dict[str, object] = {}
        self.dirty = False
        self.setMinimumSize(220, 130)

    def sizeHint(self):  # not the figure's inches: the dock decides
        return QSize(300, 170)

    def line(self, key: str, label: str, **kw):
        if key not in self.lines:
            (self.lines[key],) = self.ax.plot([], [], label=label, lw=1.2, **kw)
            self.ax.legend(fontsize=6, loc="upper right")
        return self.lines[key]

    def set_data(self, key: str, label: str, x, y, **kw) -> None:
        ln = self.line(key, label, **kw)
        ln.set_data(x, y)
        self.dirty = True

    def redraw(self) -> None:
        self.ax.relim()
        self.ax.autoscale_view()
        self.draw()
        self.dirty = False


class LivePlots(QWidget):
    """Append :class:`ChunkReport` objects; the plots follow a few times a second."""

    def __init__(self, parent=None, interval_ms: int = 400):
        super().__init__(parent)
        lay = QVBoxLayout(self)
        lay.setContentsMargins(0, 0, 0, 0)
        self.cost = _Canvas("cost (current; best dashed)", "weighted term", log=True)
        self.temperature = _Canvas("temperature", "T", log=True)
        self.acceptance = _Canvas("acceptance rate per move type", "accepted / proposed", False)
        self.acceptance.ax.set_ylim(-0.02, 1.02)
        self.canvases = [self.cost, self.temperature, self.acceptance]
        for c in self.canvases:
            lay.addWidget(c)
        self.clear()
        self._next = 0
        self._timer = QTimer(self)
        self._timer.setInterval(interval_ms)
        self._timer.timeout.connect(self._tick)
        self._timer.start()

    def clear(self) -> None:
        self.steps: list[int] = []
        self.series: dict[str, list[float]] = {}
        for c in self.canvases:
            for ln in c.lines.values():
                ln.set_data([], [])
            c.dirty = True

    def _push(self, key: str, value) -> None:
        self.series.setdefault(key, []).append(np.nan if value is None else float(value))

    def append(self, report) -> None:
        """Record one chunk report (see :class:`savo_gui.core.annealer.ChunkReport`)."""
        self.steps.append(int(report.step))
        self._push("total", report.current.total)
        self._push("best", report.best.total)
        for name, v in report.current.weighted().items():
            self._push(name, v)
        self._push("T", report.temperature)
        for name, v in report.acceptance.items():
            self._push(f"acc:{name}", v)
        self._update_lines()

    def _update_lines(self) -> None:
        s = _thin(len(self.steps))
        x = np.asarray(self.steps, dtype=float)[s]
        for key, vals in self.series.items():
            y = np.asarray(vals)[s]
            if key == "total":
                self.cost.set_data(key, "total", x, _positive(y), color="k")
            elif key == "best":
                self.cost.set_data(key, "best", x, _positive(y), color="k", ls="--")
            elif key == "T":
                self.temperature.set_data(key, "T", x, _positive(y), color="tab:red")
            elif key.startswith("acc:"):
                name = key[4:]
                self.acceptance.set_data(key, MOVE_LABELS.get(name, name), x, y)
            else:
                self.cost.set_data(key, key, x, _positive(y))

    def _tick(self) -> None:
        """Redraw the next dirty canvas (one per tick keeps each stall short)."""
        for _ in range(len(self.canvases)):
            c = self.canvases[self._next]
            self._next = (self._next + 1) % len(self.canvases)
            if c.dirty and c.isVisible():
                c.redraw()
                return

    def redraw_all(self) -> None:
        for c in self.canvases:
            c.redraw()
