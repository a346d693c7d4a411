"""Live plots of an anneal: cost terms, temperature and acceptance rates against step.

matplotlib draws them with its Agg renderer in a thread of its own, never in the GUI thread:
a full draw of one small figure (axes, log ticks, legend) takes 50-150 ms on a 2-core machine
with software OpenGL, and the event loop must not stall for 50 ms. The GUI thread records the
reports; twice a second it hands the plot thread a copy of the data of every plot that
changed, and the plot thread draws it (the lines blitted onto a saved background while the
limits hold, everything only when they change or the widget is resized) and sends the image
back, which the widget paints (a millisecond). After construction each figure belongs to the
plot thread alone; matplotlib keeps its fonts per thread, and drawing is mostly C++ with the
GIL released in Agg's rasteriser, so the GUI thread waits at most a GIL switch interval.
"""

from __future__ import annotations

import logging
import threading
import time

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from PySide6.QtCore import QObject, QSize, Qt, QTimer, Signal
from PySide6.QtGui import QImage, QPainter
from PySide6.QtWidgets import QApplication, QVBoxLayout, QWidget

from savo_gui.core.registry import MOVES

from .threads import RenderGate, lower_thread_priority

__all__ = ["LivePlots", "MOVE_LABELS"]

#: the acceptance plot's line labels, from the move registry
MOVE_LABELS = {m.name: m.label for m in MOVES}
_MAX_POINTS = 3000
_DPI = 90
_RGBA = QImage.Format.Format_RGBA8888
#: niceness of the plot thread above the GUI thread's (the anneal worker's is 10: plots first)
PLOT_NICE = 5
PLOT_POLICY = "batch"  # its scheduling class (Linux: threads.POLICIES)


def _positive(a) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    return np.where(a > 0, a, np.nan)


def _thin(n: int) -> slice:
    return slice(None, None, max(1, int(np.ceil(n / _MAX_POINTS))))


class _Plot:
    """One small figure, drawn only by the plot thread (after construction).

    The lines are animated artists: a full draw (axes, ticks, labels, legend) happens only when
    the data leave the current limits (which then grow with headroom: x doubles, log y goes to
    whole decades with three to spare below), the size changes or a full draw is asked for;
    otherwise the saved background is restored and just the lines are drawn on it.
    """

    def __init__(self, title: str, ylabel: str, log: bool, ylim=None):
        # fixed margins: constrained layout doubles the draw time (tight bboxes every draw)
        self.figure = Figure(figsize=(4.0, 1.9), dpi=_DPI)
        self.figure.subplots_adjust(left=0.17, right=0.97, top=0.87, bottom=0.24)
        self.canvas = FigureCanvasAgg(self.figure)
        self.ax = self.figure.add_subplot()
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
        self.size_px: tuple[int, int] | None = None
        self.n_full = 0
        self.n_blit = 0
        #: ident of the thread that drew last (the tests check it is not the GUI thread)
        self.drawn_by: int | None = None
        self._bg = None

    def _line(self, key: str, label: str, style: dict):
        if key not in self.lines:
            (self.lines[key],) = self.ax.plot([], [], label=label, lw=1.2, animated=True, **style)
            self.ax.legend(fontsize=6, loc="upper right")
            self._bg = None
        return self.lines[key]

    def _new_limits(self) -> bool:
        """Widen (or, after a clear, reset) the limits if the data need it; True if changed."""
        xs = [np.asarray(ln.get_xdata(), float) for ln in self.lines.values()]
        ys = [np.asarray(ln.get_ydata(), float) for ln in self.lines.values()]
        xs = np.concatenate(xs) if xs else np.zeros(0)
        ys = np.concatenate(ys) if ys else np.zeros(0)
        changed = False
        _, x1 = self.ax.get_xlim()
        xmax = float(np.nanmax(xs)) if xs.size and np.isfinite(xs).any() else 0.0
        if xmax > x1 or (xmax > 0 and x1 > 8 * xmax):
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
                        self.ax.set_ylim(*want)
                        changed = True
            else:
                pad = 0.1 * max(hi - lo, 1e-12)
                if lo < y0 or hi > y1:
                    self.ax.set_ylim(lo - pad, hi + pad)
                    changed = True
        return changed

    def warm(self) -> None:
        """Draw the empty axes over the ranges an anneal will show, so that the tick labels'
        glyphs and log-scale math text are cached before a run needs them (the first draws
        with new labels take 100-300 ms, partly in C++ code that holds the GIL)."""
        xlim, ylim = self.ax.get_xlim(), self.ax.get_ylim()
        for x1 in (1e3, 1e6, 1e9):
            self.ax.set_xlim(0, x1)
            if self.log:
                for lo, hi in ((1e-15, 1e-3), (1e-3, 1e9), (1e9, 1e21), (1e21, 1e36)):
                    self.ax.set_ylim(lo, hi)
                    self.canvas.draw()
            else:
                self.canvas.draw()
        self.ax.set_xlim(*xlim)
        self.ax.set_ylim(*ylim)
        self._bg = None

    def render(self, data: dict, size_px: tuple[int, int], full: bool = False) -> QImage:
        """Draw ``data`` (key -> (label, style, x, y)) at ``size_px``; the image, detached."""
        for key, (label, style, x, y) in data.items():
            self._line(key, label, style).set_data(x, y)
        w, h = max(int(size_px[0]), 50), max(int(size_px[1]), 50)
        if (w, h) != self.size_px:
            self.figure.set_size_inches(w / _DPI, h / _DPI)
            self.size_px = (w, h)
            self._bg = None
        if self._new_limits() or full or self._bg is None:
            self.canvas.draw()  # the axes; the animated lines are drawn below
            self._bg = self.canvas.copy_from_bbox(self.figure.bbox)
            self.n_full += 1
        else:
            self.canvas.restore_region(self._bg)
            self.n_blit += 1
        for ln in self.lines.values():
            self.ax.draw_artist(ln)
        self.drawn_by = threading.get_ident()
        buf = np.asarray(self.canvas.buffer_rgba())
        img = QImage(buf.data, buf.shape[1], buf.shape[0], 4 * buf.shape[1], _RGBA)
        return img.copy()


class _PlotThread(QObject):
    """The thread that draws the plots: newest request per plot wins, results by signal
    (emitted from the plot thread, delivered queued in the GUI thread)."""

    drawn = Signal(int, QImage)

    def __init__(self, plots: list[_Plot], parent=None, gate: RenderGate | None = None):
        super().__init__(parent)
        self._plots = plots
        self._gate = gate if gate is not None else RenderGate()  # a gate of its own: never held
        self._cond = threading.Condition()
        self._jobs: dict[int, tuple] = {}
        self._busy = False
        self._stop = False
        self._thread = threading.Thread(target=self._run, name="savo-live-plots", daemon=True)
        self._thread.start()

    def submit(self, index: int, data: dict, size_px, full: bool) -> None:
        with self._cond:
            old = self._jobs.get(index)
            if old is not None:  # not drawn yet: the newer data replace it, a full draw stays
                merged = dict(old[0])
                merged.update(data)
                data, full = merged, full or old[2]
            self._jobs[index] = (data, size_px, full)
            self._cond.notify()

    @property
    def idle(self) -> bool:
        with self._cond:
            return not self._jobs and not self._busy

    def _run(self) -> None:
        lower_thread_priority(PLOT_NICE, PLOT_POLICY)
        for plot in self._plots:
            try:
                plot.warm()
            except Exception:  # warming is an optimisation only
                logging.getLogger("savo_gui.gui").exception("live plot failed to warm up")
        while True:
            with self._cond:
                while not self._jobs and not self._stop:
                    self._cond.wait()
                if self._stop:
                    return
                jobs, self._jobs = self._jobs, {}
                self._busy = True
            try:
                for index, (data, size_px, full) in sorted(jobs.items()):
                    with self._gate.work():
                        img = self._plots[index].render(data, size_px, full)
                    self.drawn.emit(index, img)
            except Exception:  # a plot that cannot draw must not end the thread
                logging.getLogger("savo_gui.gui").exception("live plot failed to draw")
            finally:
                with self._cond:
                    self._busy = False

    def stop(self, timeout_s: float = 5.0) -> None:
        with self._cond:
            self._stop = True
            self._cond.notify()
        self._thread.join(timeout_s)


class _PlotView(QWidget):
    """Paints the plot thread's last image of one plot."""

    resized = Signal()

    def __init__(self, plot: _Plot, parent=None):
        super().__init__(parent)
        self.plot = plot
        self.image: QImage | None = None
        self.n_images = 0
        self.setMinimumSize(220, 130)
        self.setAttribute(Qt.WidgetAttribute.WA_OpaquePaintEvent)

    def sizeHint(self):  # not the figure's inches: the dock decides
        return QSize(300, 170)

    def size_px(self) -> tuple[int, int]:
        r = self.devicePixelRatioF()
        return int(round(self.width() * r)), int(round(self.height() * r))

    def set_image(self, img: QImage) -> None:
        img.setDevicePixelRatio(self.devicePixelRatioF())
        self.image = img
        self.n_images += 1
        self.update()

    def paintEvent(self, _event) -> None:
        p = QPainter(self)
        p.fillRect(self.rect(), Qt.GlobalColor.white)
        if self.image is not None:
            p.drawImage(0, 0, self.image)
        p.end()

    def resizeEvent(self, event) -> None:
        super().resizeEvent(event)
        self.resized.emit()


class LivePlots(QWidget):
    """Append :class:`ChunkReport` objects; the plots follow a few times a second."""

    def __init__(self, parent=None, interval_ms: int = 500, gate: RenderGate | None = None):
        super().__init__(parent)
        lay = QVBoxLayout(self)
        lay.setContentsMargins(0, 0, 0, 0)
        self.cost = _Plot("cost (current; best dashed)", "weighted term", log=True)
        self.temperature = _Plot("temperature", "T", log=True)
        self.acceptance = _Plot(
            "acceptance rate per move type", "accepted / proposed", False, ylim=(-0.02, 1.02)
        )
        self.canvases = [self.cost, self.temperature, self.acceptance]
        self.views = [_PlotView(c) for c in self.canvases]
        for v in self.views:
            lay.addWidget(v)
            v.resized.connect(self._on_resized)
        # plots are drawn between the 3-D view's renders, not during them (``gate``)
        self._thread = _PlotThread(self.canvases, self, gate=gate)
        self._thread.drawn.connect(self._on_drawn)
        # the plot thread's first draws load its fonts and glyph caches (a few hundred ms, in
        # C++ code holding the GIL): do them now, long before an anneal needs the plots
        for i, v in enumerate(self.views):
            self._thread.submit(i, {}, v.size_px(), True)
        self._data: list[dict] = [{} for _ in self.canvases]
        self._dirty = [True] * len(self.canvases)
        self._full = [True] * len(self.canvases)
        self.clear()
        self._timer = QTimer(self)
        self._timer.setInterval(interval_ms)
        self._timer.timeout.connect(self._tick)
        self._timer.start()

    def clear(self) -> None:
        self.steps: list[int] = []
        self.series: dict[str, list[float]] = {}
        for i, data in enumerate(self._data):
            for key, (label, style, _, _) in list(data.items()):
                data[key] = (label, style, np.zeros(0), np.zeros(0))
            self._dirty[i] = True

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

    def _set(self, index: int, key: str, label: str, x, y, **style) -> None:
        self._data[index][key] = (label, style, x, y)
        self._dirty[index] = True

    def _update_lines(self) -> None:
        s = _thin(len(self.steps))
        x = np.asarray(self.steps, dtype=float)[s]
        for key, vals in self.series.items():
            y = np.asarray(vals)[s]
            if key == "total":
                self._set(0, key, "total", x, _positive(y), color="k")
            elif key == "best":
                self._set(0, key, "best", x, _positive(y), color="k", ls="--")
            elif key == "T":
                self._set(1, key, "T", x, _positive(y), color="tab:red")
            elif key.startswith("acc:"):
                name = key[4:]
                self._set(2, key, MOVE_LABELS.get(name, name), x, y)
            else:
                self._set(0, key, key, x, _positive(y))

    def _tick(self) -> None:
        """Hand the plot thread the data of every visible plot that changed."""
        for i, view in enumerate(self.views):
            if self._dirty[i] and view.isVisible():
                self._thread.submit(i, dict(self._data[i]), view.size_px(), self._full[i])
                self._dirty[i] = self._full[i] = False

    def _on_resized(self) -> None:
        for i in range(len(self.views)):
            self._dirty[i] = True
        QTimer.singleShot(0, self._tick)

    def _on_drawn(self, index: int, img: QImage) -> None:
        self.views[index].set_image(img)

    def redraw_all(self) -> None:
        """Ask for a full draw of every plot now (they arrive a moment later)."""
        for i in range(len(self.views)):
            self._dirty[i] = self._full[i] = True
        self._tick()

    def wait_drawn(self, timeout_s: float = 10.0) -> bool:
        """Process events until the plot thread has delivered everything asked of it."""
        t0 = time.perf_counter()
        while time.perf_counter() - t0 < timeout_s:
            QApplication.processEvents()
            if self._thread.idle:
                QApplication.processEvents()  # the last image's queued signal
                return True
            time.sleep(0.005)
        return False

    def shutdown(self) -> None:
        """Stop the plot thread (the window calls this when it closes)."""
        self._timer.stop()
        self._thread.stop()
