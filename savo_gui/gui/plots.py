"""Live plots of an anneal: cost terms, temperature and acceptance rates against step.

Three small FigureCanvasQTAgg canvases rather than one figure with three axes: a timer draws
at most one canvas in full per tick, so no single redraw holds the event loop for long (one
small canvas with fixed margins draws in ~15 ms under Xvfb, a 2x2 figure with constrained
layout in ~70 ms); between full draws the lines are blitted (see :class:`_Canvas`).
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
    """One small live plot, redrawn by blitting.

    The lines are animated artists: a full draw (axes, ticks, labels, legend) happens only
    when the data leave the current limits (which then grow with headroom: x doubles, log y
    goes to whole decades with three to spare below) or the canvas is resized; otherwise a
    redraw restores the saved background and draws just the lines, a few milliseconds
    instead of tens.
    """

    def __init__(self, title: str, ylabel: str, log: bool, ylim=None):
        # fixed margins: constrained layout doubles the draw time (tight bboxes every draw)
        fig = Figure(figsize=(4.0, 1.9), dpi=90)
        fig.subplots_adjust(left=0.17, right=0.97, top=0.87, bottom=0.24)
        super().__init__(fig)
        self.ax = fig.add_subplot()
        self.ax.set_title(title, fontsize=9)
        self.ax.set_ylabel(ylabel, fontsize=8)
        self.ax.tick_params(labelsize=7)
        self.ax.set_xlabel("step", fontsize=8)
        self.log = log
        if log:
            self.ax.set_yscale("log")
        self.fixed_ylim = ylim
        if ylim is not None:
            self.ax.set_ylim(*ylim)
        self.ax.set_xlim(0, 1)
        self.ax.grid(True, alpha=0.3)
        self.lines: dict[str, object] = {}
        self.dirty = False
        self.n_full = 0
        self.n_blit = 0
        self._bg = None
        self.setMinimumSize(220, 130)
        # after every full draw, whatever asked for it (a resize, a redraw below): keep the
        # background and put the lines back on it
        self.mpl_connect("draw_event", self._on_draw)

    def sizeHint(self):  # not the figure's inches: the dock decides
        return QSize(300, 170)

    def _on_draw(self, _event) -> None:
        self._bg = self.copy_from_bbox(self.figure.bbox)
        for ln in self.lines.values():
            self.ax.draw_artist(ln)
        self.n_full += 1

    def line(self, key: str, label: str, **kw):
        if key not in self.lines:
            (self.lines[key],) = self.ax.plot([], [], label=label, lw=1.2, animated=True, **kw)
            self.ax.legend(fontsize=6, loc="upper right")
            self._bg = None
        return self.lines[key]

    def set_data(self, key: str, label: str, x, y, **kw) -> None:
        ln = self.line(key, label, **kw)
        ln.set_data(x, y)
        self.dirty = True

    def _new_limits(self, apply: bool = True) -> bool:
        """Widen (or, after a clear, reset) the limits if the data need it; True if they
        change (with ``apply=False`` only say whether they would)."""
        xs = [np.asarray(ln.get_xdata(), float) for ln in self.lines.values()]
        ys = [np.asarray(ln.get_ydata(), float) for ln in self.lines.values()]
        xs = np.concatenate(xs) if xs else np.zeros(0)
        ys = np.concatenate(ys) if ys else np.zeros(0)
        changed = False
        x0, x1 = self.ax.get_xlim()
        xmax = float(np.nanmax(xs)) if xs.size else 0.0
        if xmax > x1 or (xmax > 0 and x1 > 8 * xmax):
            if not apply:
                return True
            self.ax.set_xlim(0, max(2.0 * xmax, 1.0))
            changed = True
        ys = ys[np.isfinite(ys)]
        if self.fixed_ylim is None and ys.size:
            lo, hi = float(ys.min()), float(ys.max())
            y0, y1 = self.ax.get_ylim()
            if self.log:
                ys = ys[ys > 0]
                if ys.size:
                    lo, hi = float(ys.min()), float(ys.max())
                    # whole decades, with room to fall (costs and temperature fall)
                    want = (10 ** (np.floor(np.log10(lo)) - 3), 10 ** np.ceil(np.log10(hi)))
                    if want[0] == want[1]:
                        want = (want[0] / 10, want[1] * 10)
                    loose = y1 / y0 > 1e6 * want[1] / want[0]
                    if lo < y0 or hi > y1 or loose:
                        if not apply:
                            return True
                        self.ax.set_ylim(*want)
                        changed = True
            else:
                pad = 0.1 * max(hi - lo, 1e-12)
                if lo < y0 or hi > y1:
                    if not apply:
                        return True
                    self.ax.set_ylim(lo - pad, hi + pad)
                    changed = True
        return changed

    @property
    def needs_full_draw(self) -> bool:
        return self._bg is None or self._new_limits(apply=False)

    def redraw(self, full: bool = False) -> None:
        if self._new_limits() or full or self._bg is None:
            self.draw()  # the axes, then _on_draw adds the lines
        else:
            self.restore_region(self._bg)
            for ln in self.lines.values():
                self.ax.draw_artist(ln)
            # update(), not blit(): matplotlib's Qt blit repaints synchronously, and with a
            # QOpenGLWidget in the window every repaint composites the whole window; an
            # update joins the other widgets' in one repaint per event-loop pass
            self.update()
            self.n_blit += 1
        self.dirty = False


class LivePlots(QWidget):
    """Append :class:`ChunkReport` objects; the plots follow a few times a second."""

    def __init__(self, parent=None, interval_ms: int = 500):
        super().__init__(parent)
        lay = QVBoxLayout(self)
        lay.setContentsMargins(0, 0, 0, 0)
        self.cost = _Canvas("cost (current; best dashed)", "weighted term", log=True)
        self.temperature = _Canvas("temperature", "T", log=True)
        self.acceptance = _Canvas(
            "acceptance rate per move type", "accepted / proposed", False, ylim=(-0.02, 1.02)
        )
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
        """Redraw the dirty canvases: blits all together (one window repaint), full draws
        at most one per tick, so no tick holds the event loop for long."""
        full_done = False
        self._next = (self._next + 1) % len(self.canvases)  # who may draw in full first
        for c in self.canvases[self._next :] + self.canvases[: self._next]:
            if not (c.dirty and c.isVisible()):
                continue
            if c.needs_full_draw:
                if full_done:
                    continue  # next tick
                full_done = True
            c.redraw()

    def redraw_all(self) -> None:
        for c in self.canvases:
            c.redraw(full=True)
