"""Live plots of an anneal: what a user follows, each on an axis of its own, against step.

Unsupplied tissue and tissue supplied twice or more (voxels; % of the tissue on the right
axis), the power the tree costs (pumping, the upkeep of its blood volume and their sum, in W
or mW), the temperature, and the share of each move type's proposals accepted; above them a
summary of the tree (:mod:`.run_summary`): the tree now while the run goes, the final tree
when it ends. Every axis is linear but the temperature's (it falls by decades). The x axis
spans the run's schedule (the reports' ``steps_total``), or ends at the last step of a run
that stopped early.

matplotlib draws them with its Agg renderer in a thread of its own, never in the GUI thread:
a full draw of one small figure (axes, ticks, legend) takes 30-70 ms on a 2-core machine
with software OpenGL, and the event loop must not stall for 50 ms. The GUI thread records the
reports; twice a second it hands the plot thread a copy of the data of every plot that
changed, and the plot thread draws it (the lines blitted onto a saved background while the
limits hold, everything only when they change or the widget is resized) and sends the image
back, which the widget paints (a millisecond). After construction each figure belongs to the
plot thread alone; matplotlib keeps its fonts per thread, and drawing is mostly C++ with the
GIL released in Agg's rasteriser, so the GUI thread waits at most a GIL switch interval.

The margins are in pixels, measured from the drawn tick and axis labels whenever the limits or
the size change (and the figure drawn again if they had to move), so that no label is cut off
at any dock width; the tick labels are short ("250k", "1.5M") so that narrow docks keep room
for the data.
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter, MaxNLocator
from matplotlib.transforms import Bbox
from PySide6.QtCore import QObject, QSize, Qt, QTimer, Signal
from PySide6.QtGui import QImage, QPainter
from PySide6.QtWidgets import QApplication, QVBoxLayout, QWidget

from savo_gui.core.registry import MOVES

from .run_summary import RunSummary, power_unit
from .threads import RenderGate, lower_thread_priority

__all__ = ["LivePlots", "MOVE_LABELS", "compact_number"]

#: the acceptance plot's line labels, from the move registry
MOVE_LABELS = {m.name: m.label for m in MOVES}
_MAX_POINTS = 3000
_DPI = 90
_RGBA = QImage.Format.Format_RGBA8888
#: niceness of the plot thread above the GUI thread's (the anneal worker's is 10: plots first)
PLOT_NICE = 5
PLOT_POLICY = "batch"  # its scheduling class (Linux: threads.POLICIES)
#: space kept between the outermost label and the figure's edge (px)
_PAD_PX = 3
#: margins (left, right, top, bottom; px) a figure starts from before its labels are measured
_START_MARGINS = (46.0, 12.0, 20.0, 30.0)


def compact_number(x: float, _pos=None) -> str:
    """A tick label as short as it can be read: ``250000`` -> ``"250k"``, ``1.5e6`` ->
    ``"1.5M"``, ``0.25`` -> ``"0.25"``."""
    a = abs(x)
    for scale, suffix in ((1e9, "G"), (1e6, "M"), (1e3, "k")):
        if a >= scale:
            return f"{x / scale:.3g}{suffix}"
    return f"{x:.3g}" if a else "0"


def _thin(n: int) -> slice:
    return slice(None, None, max(1, int(np.ceil(n / _MAX_POINTS))))


def _positive(a) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    return np.where(a > 0, a, np.nan)


@dataclass
class _Job:
    """What the plot thread is asked to draw: ``data`` (key -> (label, style, x, y)) at
    ``size_px``, with these x limits, y label and (for the % axis) tissue voxel count."""

    data: dict
    size_px: tuple[int, int]
    full: bool
    xlim: tuple[float, float]
    ylabel: str | None = None
    total: int | None = None

    def merged_into(self, old: _Job | None) -> _Job:
        """This newer job replacing ``old`` (not drawn yet): old lines kept unless replaced,
        a full draw asked for by either stays."""
        if old is None:
            return self
        data = dict(old.data)
        data.update(self.data)
        return _Job(data, self.size_px, self.full or old.full, self.xlim, self.ylabel, self.total)


class _Plot:
    """One small figure, drawn only by the plot thread (after construction).

    The lines are animated artists: a full draw (axes, ticks, labels, legend) happens only when
    the limits or the size change or a full draw is asked for; otherwise the saved background
    is restored and just the lines are drawn on it. Linear y axes start at 0 and grow with
    headroom when the data pass their top; log y axes span whole decades.
    """

    def __init__(self, title: str, ylabel: str, *, log=False, ylim=None, percent=False):
        self.figure = Figure(figsize=(3.0, 1.6), dpi=_DPI)
        self.canvas = FigureCanvasAgg(self.figure)
        self.ax = self.figure.add_subplot()
        self.title = self.ax.set_title(title, fontsize=9)
        self.ax.set_ylabel(ylabel, fontsize=8)
        self.ax.set_xlabel("annealing step", fontsize=8)
        self.ax.tick_params(labelsize=7)
        self.ax.xaxis.set_major_locator(MaxNLocator(nbins=4, integer=True))
        self.ax.xaxis.set_major_formatter(FuncFormatter(compact_number))
        self.log = log
        if log:
            self.ax.set_yscale("log")
        else:
            self.ax.yaxis.set_major_locator(MaxNLocator(nbins=4))
            self.ax.yaxis.set_major_formatter(FuncFormatter(compact_number))
        self.fixed_ylim = ylim
        self.ax.set_ylim(*(ylim if ylim is not None else ((1e-3, 1.0) if log else (0.0, 1.0))))
        self.ax.set_xlim(0, 1)
        self.ax.grid(True, alpha=0.3)
        #: tissue voxels, 100 % on the right axis (percent plots)
        self.total = 1
        self.right = None
        if percent:
            self.right = self.ax.secondary_yaxis(
                "right", functions=(self._to_percent, self._from_percent)
            )
            self.right.set_ylabel("% of tissue", fontsize=8)
            self.right.tick_params(labelsize=7)
            self.right.yaxis.set_major_formatter(FuncFormatter(compact_number))
        self.margins_px = list(_START_MARGINS)
        self.lines: dict[str, object] = {}
        self.size_px: tuple[int, int] | None = None
        self.n_full = 0
        self.n_blit = 0
        self.n_refit = 0
        #: ident of the thread that drew last (the tests check it is not the GUI thread)
        self.drawn_by: int | None = None
        self._bg = None
        self._fitted = None  # what the margins were last measured for

    def _to_percent(self, v):
        return np.asarray(v, float) * (100.0 / self.total)

    def _from_percent(self, p):
        return np.asarray(p, float) * (self.total / 100.0)

    def _line(self, key: str, label: str, style: dict):
        if key not in self.lines:
            (self.lines[key],) = self.ax.plot([], [], label=label, lw=1.2, animated=True, **style)
            if len(self.lines) > 1:  # one line is named by the title
                # where the lines leave the most room (found at full draws only)
                leg = self.ax.legend(fontsize=6, loc="best", framealpha=0.7)
                leg.set_in_layout(False)
            self._bg = None
        return self.lines[key]

    def _new_ylim(self) -> bool:
        """Widen (or, after a clear, reset) the y limits if the data need it; True if changed."""
        if self.fixed_ylim is not None:
            return False
        ys = [np.asarray(ln.get_ydata(), float) for ln in self.lines.values()]
        ys = np.concatenate(ys) if ys else np.zeros(0)
        ys = ys[np.isfinite(ys)]
        if self.log:
            ys = ys[ys > 0]
        if not ys.size:
            return False
        lo, hi = float(ys.min()), float(ys.max())
        y0, y1 = self.ax.get_ylim()
        if self.log:
            # whole decades, with room to fall (the temperature falls)
            want = (10 ** (np.floor(np.log10(lo)) - 3), 10 ** np.ceil(np.log10(hi)))
            if want[0] == want[1]:
                want = (want[0] / 10, want[1] * 10)
            loose = y1 / y0 > 1e6 * want[1] / want[0]
            if lo < y0 or hi > y1 or loose:
                self.ax.set_ylim(*want)
                return True
            return False
        # from 0, with headroom: the top moves only when the data pass it (or shrink far
        # below it, after a clear)
        if hi > y1 or hi < 0.4 * y1 or y0 != 0.0:
            self.ax.set_ylim(0.0, 1.15 * hi if hi > 0 else 1.0)
            return True
        return False

    def warm(self) -> None:
        """Draw the empty axes over the ranges an anneal will show, so that the tick labels'
        glyphs and log-scale math text are cached before a run needs them (the first draws
        with new labels take 100-300 ms, partly in C++ code that holds the GIL)."""
        xlim, ylim = self.ax.get_xlim(), self.ax.get_ylim()
        if self.log:
            ranges = [(x1, y) for x1 in (1e3, 1e6, 1e9) for y in
                      ((1e-15, 1e-3), (1e-3, 1e9), (1e9, 1e21), (1e21, 1e36))]  # fmt: skip
        else:  # short labels of digits, "k" and "M": two draws load the glyphs
            ranges = [(1e6, self.fixed_ylim or (0, 1e3)), (1e9, self.fixed_ylim or (0, 30.0))]
        for x1, y in ranges:
            self.ax.set_xlim(0, x1)
            self.ax.set_ylim(*y)
            self.canvas.draw()
        self.ax.set_xlim(*xlim)
        self.ax.set_ylim(*ylim)
        self._bg = None

    def _apply_margins(self) -> None:
        w, h = self.size_px
        left, right, top, bottom = self.margins_px
        # a figure too small for its labels still keeps a sliver of axes
        sx = min(1.0, (w - 10) / max(left + right, 1.0))
        sy = min(1.0, (h - 10) / max(top + bottom, 1.0))
        self.figure.subplots_adjust(
            left=left * sx / w,
            right=1 - right * sx / w,
            top=1 - top * sy / h,
            bottom=bottom * sy / h,
        )

    def label_boxes(self) -> list[Bbox]:
        """Where the last draw put every text of the figure (pixels, origin bottom left):
        tick labels, axis labels, title, legend."""
        r = self.canvas.get_renderer()
        boxes = [self.ax.xaxis.get_tightbbox(r), self.ax.yaxis.get_tightbbox(r)]
        if self.right is not None:
            boxes.append(self.right.yaxis.get_tightbbox(r))
        boxes.append(self.title.get_window_extent(r))
        leg = self.ax.get_legend()
        if leg is not None:
            boxes.append(leg.get_window_extent(r))
        return [b for b in boxes if b is not None and b.width > 0]

    def _refit(self) -> bool:
        """Margins that hold the labels the last draw made; True if they had to change."""
        ax = self.ax.bbox
        r = self.canvas.get_renderer()
        axes_boxes = [self.ax.xaxis.get_tightbbox(r), self.ax.yaxis.get_tightbbox(r)]
        if self.right is not None:
            axes_boxes.append(self.right.yaxis.get_tightbbox(r))
        u = Bbox.union([b for b in axes_boxes if b is not None])
        top = max(u.y1, self.title.get_window_extent(r).y1)
        want = [
            ax.x0 - u.x0 + _PAD_PX,
            u.x1 - ax.x1 + _PAD_PX,
            top - ax.y1 + _PAD_PX,
            ax.y0 - u.y0 + _PAD_PX,
        ]
        want = [max(float(v), float(_PAD_PX)) for v in want]
        if all(abs(a - b) <= 1.5 for a, b in zip(want, self.margins_px, strict=True)):
            return False
        self.margins_px = want
        self._apply_margins()
        return True

    def _draw_full(self) -> None:
        self._apply_margins()
        self.canvas.draw()  # the axes; the animated lines are drawn after
        key = (self.size_px, self.ax.get_xlim(), self.ax.get_ylim(), self.ax.get_ylabel(),
               self.total)  # fmt: skip
        if key != self._fitted:
            if self._refit():
                self.canvas.draw()
                self.n_refit += 1
            self._fitted = key
        self._bg = self.canvas.copy_from_bbox(self.figure.bbox)
        self.n_full += 1

    def render(self, job: _Job) -> QImage:
        """Draw ``job``; the image, detached."""
        for key, (label, style, x, y) in job.data.items():
            self._line(key, label, style).set_data(x, y)
        w, h = max(int(job.size_px[0]), 50), max(int(job.size_px[1]), 50)
        if (w, h) != self.size_px:
            self.figure.set_size_inches(w / _DPI, h / _DPI)
            self.size_px = (w, h)
            self._bg = None
        if tuple(self.ax.get_xlim()) != tuple(job.xlim):
            self.ax.set_xlim(*job.xlim)
            self._bg = None
        if job.ylabel is not None and job.ylabel != self.ax.get_ylabel():
            self.ax.set_ylabel(job.ylabel, fontsize=8)
            self._bg = None
        if job.total and job.total != self.total:
            self.total = int(job.total)
            self._bg = None
        if self._new_ylim() or job.full or self._bg is None:
            self._draw_full()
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
        self._jobs: dict[int, _Job] = {}
        self._busy = False
        self._stop = False
        self._thread = threading.Thread(target=self._run, name="savo-live-plots", daemon=True)
        self._thread.start()

    def submit(self, index: int, job: _Job) -> None:
        with self._cond:
            self._jobs[index] = job.merged_into(self._jobs.get(index))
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
                for index, job in sorted(jobs.items()):
                    with self._gate.work():
                        img = self._plots[index].render(job)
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
        self.setMinimumSize(220, 110)
        self.setAttribute(Qt.WidgetAttribute.WA_OpaquePaintEvent)

    def sizeHint(self):  # not the figure's inches: the dock decides
        return QSize(300, 160)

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


#: the plots, top to bottom (LivePlots' attributes), with their tooltips: what each shows
_TIPS = {
    "uncovered": "Tissue voxels inside no terminal's supply sphere: should fall towards 0",
    "overlap": "Tissue voxels inside two or more terminals' supply spheres",
    "power": "Pumping power and the metabolic upkeep of the blood volume: what the tree "
    "costs the body (the paper's C_w and C_v)",
    "temperature": "High at first, when worse trees are still accepted (to escape poor "
    "layouts); it falls as the search settles",
    "acceptance": "The share of each kind of proposed change that was kept, per chunk",
}


class LivePlots(QWidget):
    """Append :class:`~savo_gui.core.annealer.ChunkReport` objects; the plots and the summary
    follow a few times a second. :meth:`show_final` when the run ends."""

    def __init__(self, parent=None, interval_ms: int = 500, gate: RenderGate | None = None):
        super().__init__(parent)
        lay = QVBoxLayout(self)
        lay.setContentsMargins(0, 0, 0, 0)
        lay.setSpacing(2)
        self.summary = RunSummary()
        lay.addWidget(self.summary)
        self.uncovered = _Plot("Unsupplied tissue", "voxels", percent=True)
        self.overlap = _Plot("Supply overlap (2+ spheres)", "voxels", percent=True)
        self.power = _Plot("Power the tree costs", "mW")
        self.temperature = _Plot("Temperature", "cost units", log=True)
        self.acceptance = _Plot("Changes accepted", "% of tries", ylim=(-3.0, 103.0))
        self.canvases = [getattr(self, name) for name in _TIPS]
        self.views = [_PlotView(c) for c in self.canvases]
        for v, tip in zip(self.views, _TIPS.values(), strict=True):
            v.setToolTip(tip)
            # the acceptance plot has seven lines and their legend: more room
            lay.addWidget(v, 3 if v.plot is self.acceptance else 2)
            v.resized.connect(self._on_resized)
        # plots are drawn between the 3-D view's renders, not during them (``gate``)
        self._thread = _PlotThread(self.canvases, self, gate=gate)
        self._thread.drawn.connect(self._on_drawn)
        # the plot thread's first draws load its fonts and glyph caches (a few hundred ms, in
        # C++ code holding the GIL): do them now, long before an anneal needs the plots
        for i, v in enumerate(self.views):
            self._thread.submit(i, _Job({}, v.size_px(), True, (0.0, 1.0)))
        self._data: list[dict] = [{} for _ in self.canvases]
        self._ylabel: list[str | None] = [None] * len(self.canvases)
        self._dirty = [True] * len(self.canvases)
        self._full = [True] * len(self.canvases)
        self.clear()
        self._timer = QTimer(self)
        self._timer.setInterval(interval_ms)
        self._timer.timeout.connect(self._tick)
        self._timer.start()

    # --- what was reported ---
    def clear(self) -> None:
        """Forget every report (a new run)."""
        self.steps: list[int] = []
        self.series: dict[str, list[float]] = {}
        self.last_report = None
        self.last_supply = None  # the last report's that counted it
        self.steps_total = 0
        self.tissue_voxels = 0
        self.ended = False
        for i, data in enumerate(self._data):
            for key, (label, style, _, _) in list(data.items()):
                data[key] = (label, style, np.zeros(0), np.zeros(0))
            self._dirty[i] = True
        self._new_data = False
        self.summary.clear()

    def _push(self, key: str, value) -> None:
        self.series.setdefault(key, []).append(np.nan if value is None else float(value))

    def append(self, report) -> None:
        """Record one chunk report (see :class:`savo_gui.core.annealer.ChunkReport`)."""
        self.steps.append(int(report.step))
        sup = report.supply
        self._push("uncovered", None if sup is None else sup.uncovered_voxels)
        self._push("overlap", None if sup is None else sup.overlap_voxels)
        if sup is not None:
            self.tissue_voxels = sup.tissue_voxels
            self.last_supply = sup
        self._push("C_w", report.current.c_w)
        self._push("C_v", report.current.c_v)
        self._push("T", report.temperature)
        for name, v in report.acceptance.items():
            self._push(f"acc:{name}", None if v is None else 100.0 * v)
        self.steps_total = int(report.steps_total)
        self.last_report = report
        self.ended = False
        self._new_data = True

    def show_final(self, cost: dict | None, tree=None, *, step=None, steps_total=None) -> None:
        """The run ended: the summary shows the final tree (``cost``: its ``cost.json``;
        ``tree``: the model tree, for its terminal count), the x axis ends at the last step."""
        rep = self.last_report
        step = int(step if step is not None else (rep.step if rep is not None else 0))
        total = int(steps_total if steps_total is not None else self.steps_total or step)
        terminals = tree.n_terminals_total if tree is not None else getattr(rep, "n_end", None)
        self.ended = True
        self.steps_total = total
        if cost is not None:
            found = cost.get("step")
            at = f", found at step {found:,}" if found is not None else ""
            title = (
                f"Final tree (the best{at})"
                if step >= total
                else f"Best tree so far (run stopped at {100 * step / max(total, 1):.0f} %{at})"
            )
            self.summary.show_values(
                title,
                uncovered=cost.get("uncovered_voxels"),
                overlap=cost.get("overlap_voxels"),
                tissue=cost.get("n_tissue_voxels"),
                pumping_w=cost.get("C_w"),
                volume_ml=cost.get("blood_volume_ml"),
                terminals=terminals,
                step=step,
                steps_total=total,
            )
        elif rep is not None:  # nothing saved: the best tree's costs from the last report
            self.summary.show_values(
                "Best tree (not saved)",
                uncovered=None,
                overlap=None,
                tissue=None,
                pumping_w=rep.best.c_w,
                volume_ml=rep.best.blood_volume_ml,
                terminals=terminals,
                step=step,
                steps_total=total,
            )
        self._new_data = True
        self.redraw_all()

    def _show_now(self) -> None:
        rep = self.last_report
        if rep is None or self.ended:
            return
        sup = self.last_supply
        self.summary.show_values(
            "The tree now",
            uncovered=None if sup is None else sup.uncovered_voxels,
            overlap=None if sup is None else sup.overlap_voxels,
            tissue=None if sup is None else sup.tissue_voxels,
            pumping_w=rep.current.c_w,
            volume_ml=rep.current.blood_volume_ml,
            terminals=rep.n_end,
            step=rep.step,
            steps_total=rep.steps_total,
        )

    # --- the lines ---
    def xlim(self) -> tuple[float, float]:
        """0 to the run's last step: the schedule's end while it runs (or when it ran to the
        end), the last step reached when it ended early."""
        last = self.steps[-1] if self.steps else 0
        end = last if self.ended else max(self.steps_total, last)
        return 0.0, float(max(end, 1))

    def _set(self, index: int, key: str, label: str, x, y, **style) -> None:
        self._data[index][key] = (label, style, x, y)
        self._dirty[index] = True

    def _update_lines(self) -> None:
        steps = np.asarray(self.steps, dtype=float)
        s = _thin(len(self.steps))
        x = steps[s]

        def y(key):
            return np.asarray(self.series.get(key, []), float)[s]

        for i, key, label, colour in (
            (0, "uncovered", "unsupplied", "tab:red"),
            (1, "overlap", "supplied twice or more", "tab:purple"),
        ):
            # counted after some chunks only (Annealer.supply_every_steps): those, thinned
            vals = np.asarray(self.series.get(key, []), float)
            have = np.isfinite(vals)
            t = _thin(int(have.sum()))
            self._set(i, key, label, steps[have][t], vals[have][t], color=colour)
        cw, cv = y("C_w"), y("C_v")
        finite = (cw + cv)[np.isfinite(cw + cv)]
        unit, k = power_unit(float(finite.max()) if finite.size else 1e-3)
        self._ylabel[2] = unit
        self._set(2, "sum", "sum", x, k * (cw + cv), color="k")
        self._set(2, "C_w", "pumping", x, k * cw, color="tab:blue")
        self._set(2, "C_v", "blood volume upkeep", x, k * cv, color="tab:orange")
        self._set(3, "T", "temperature", x, _positive(y("T")), color="tab:red")
        for key in self.series:
            if key.startswith("acc:"):
                name = key[4:]
                self._set(4, key, MOVE_LABELS.get(name, name), x, y(key))

    def _tick(self) -> None:
        """Hand the plot thread the data of every visible plot that changed."""
        if self._new_data:
            self._update_lines()
            self._show_now()
            self._new_data = False
        xlim = self.xlim()
        for i, view in enumerate(self.views):
            if self._dirty[i] and view.isVisible():
                total = self.tissue_voxels if self.canvases[i].right is not None else None
                job = _Job(dict(self._data[i]), view.size_px(), self._full[i], xlim,
                           self._ylabel[i], total)  # fmt: skip
                self._thread.submit(i, job)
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
