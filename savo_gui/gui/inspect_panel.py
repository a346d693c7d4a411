"""The Inspect tab: morphometry beside BraVa (tables and the paper's figures), territory
volumes and flows, for the current tree. The analysis runs in a worker thread.

The territory table names each territory and shows its colour in the 3-D view
(:mod:`.tree_colours`). :meth:`InspectPanel.clear` (a new tissue, a new run) empties every
table and drops the analysis under way, whose result would be the previous tree's.
"""

from __future__ import annotations

import warnings

import numpy as np
from matplotlib.backends.backend_qtagg import FigureCanvasQTAgg
from PySide6.QtCore import QSize, Qt, Signal
from PySide6.QtGui import QColor
from PySide6.QtWidgets import (
    QComboBox,
    QHBoxLayout,
    QLabel,
    QPushButton,
    QStackedWidget,
    QTableWidget,
    QTableWidgetItem,
    QTabWidget,
    QVBoxLayout,
    QWidget,
)
from superqt.utils import create_worker

from savo_gui.analysis.morphometry import ORDER_TABLE_COLUMNS

from .inspection import Inspection, ReferenceCache, inspect_tree
from .tree_colours import TERRITORY_RGB, territory_name

__all__ = ["InspectPanel"]

_TERRITORY_COLUMNS = (
    ("territory", "territory", "{:d}"),
    ("n_terminals", "terminals", "{:d}"),
    ("flow_ml_per_min", "flow (ml/min)", "{:.2f}"),
    ("volume_ml", "volume (ml)", "{:.1f}"),
    ("grey_ml", "grey (ml)", "{:.1f}"),
    ("white_ml", "white (ml)", "{:.1f}"),
    ("demand_ml_per_min", "demand (ml/min)", "{:.2f}"),
)
_FIGURE_TITLES = {
    "radius": "mean radius vs MDDSO",
    "ratio_large": "r_p / r_d> vs MDDSO",
    "ratio_small": "r_p / r_d< vs MDDSO",
    "length": "mean length vs MDDSO",
    "gamma": "bifurcation exponent histogram",
}


class _FigureCanvas(FigureCanvasQTAgg):
    """An analysis figure in the Inspect tab, sized by the dock rather than by the figure."""

    def sizeHint(self):
        return QSize(320, 260)

    def draw(self):
        # a figure on a page not shown yet, or in a dock made very small, has no room for
        # its axes: matplotlib warns that it cannot lay them out, which is no news here
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", "constrained_layout not applied")
            super().draw()


def _combo() -> QComboBox:
    """A combo box as wide as its dock lets it be, not as its longest item."""
    box = QComboBox()
    box.setSizeAdjustPolicy(QComboBox.SizeAdjustPolicy.AdjustToMinimumContentsLengthWithIcon)
    box.setMinimumContentsLength(12)
    return box


def _fill(table: QTableWidget, headers, rows) -> None:
    table.clear()
    table.setColumnCount(len(headers))
    table.setRowCount(len(rows))
    table.setHorizontalHeaderLabels(list(headers))
    for r, row in enumerate(rows):
        for c, text in enumerate(row):
            table.setItem(r, c, QTableWidgetItem(text))
    table.resizeColumnsToContents()


def _num(v) -> str:
    v = float(v)
    return "" if not np.isfinite(v) else f"{v:.4g}"


class InspectPanel(QWidget):
    refreshRequested = Signal()
    analysed = Signal(object)  # Inspection

    def __init__(self, notifier, parent=None):
        super().__init__(parent)
        self.notifier = notifier
        self.cache = ReferenceCache()
        self.result: Inspection | None = None
        self.worker = None
        self._pending = None
        self._closed = False
        self._generation = 0  # raised by clear(): results of older analyses are dropped
        self._worker_generation = 0
        lay = QVBoxLayout(self)
        lay.setContentsMargins(2, 2, 2, 2)
        top = QHBoxLayout()
        self.refresh_button = QPushButton("Analyse current tree")
        self.refresh_button.setToolTip("Morphometry, BraVa comparison and territories now")
        self.refresh_button.clicked.connect(self.refreshRequested)
        top.addWidget(self.refresh_button)
        self.state_label = QLabel("no tree yet")
        self.state_label.setWordWrap(True)  # notes can be long: they wrap, never widen
        top.addWidget(self.state_label, 1)
        lay.addLayout(top)
        self.tabs = QTabWidget()
        lay.addWidget(self.tabs, 1)
        # territories
        self.territory_table = QTableWidget()
        self.territory_table.verticalHeader().hide()  # the first column numbers the rows
        self.summary_label = QLabel("")
        self.summary_label.setWordWrap(True)
        t = QWidget()
        tl = QVBoxLayout(t)
        tl.addWidget(self.summary_label)
        tl.addWidget(self.territory_table, 1)
        self.tabs.addTab(t, "Territories")
        # morphometry tables
        m = QWidget()
        ml = QVBoxLayout(m)
        self.series_box = _combo()
        self.series_box.currentTextChanged.connect(self._show_series)
        ml.addWidget(self.series_box)
        self.order_table = QTableWidget()
        ml.addWidget(self.order_table, 1)
        self.tabs.addTab(m, "Morphometry")
        # figures
        f = QWidget()
        fl = QVBoxLayout(f)
        self.figure_box = _combo()
        fl.addWidget(self.figure_box)
        self.figure_stack = QStackedWidget()
        fl.addWidget(self.figure_stack, 1)
        self.figure_box.currentIndexChanged.connect(self.figure_stack.setCurrentIndex)
        self.tabs.addTab(f, "Figures (paper)")
        self.canvases: dict[str, _FigureCanvas] = {}

    # --- running the analysis ---
    def clear(self, note: str = "no tree yet") -> None:
        """Show nothing (``note`` says why); an analysis under way or queued is dropped."""
        self._generation += 1
        self._pending = None
        self.result = None
        self.territory_table.clear()
        self.territory_table.setRowCount(0)
        self.order_table.clear()
        self.order_table.setRowCount(0)
        self.series_box.clear()
        self.figure_box.clear()
        for c in self.canvases.values():
            self.figure_stack.removeWidget(c)
            c.deleteLater()
        self.canvases = {}
        self.summary_label.setText("")
        self.state_label.setText(note)
        self.state_label.setToolTip("")

    @property
    def busy(self) -> bool:
        return self.worker is not None

    def shutdown(self) -> None:
        """No more analyses (the window is closing): the queued one is dropped, the running
        one asked to quit (it ends with its computation; the window waits for it)."""
        self._closed = True
        self._pending = None
        if self.worker is not None:
            self.worker.quit()

    def show_tree(self, tree, tissue, params, seed: int = 0) -> None:
        """Analyse ``tree`` in a worker; a request while one runs is queued (latest wins)."""
        if self._closed:
            return
        if self.worker is not None:
            self._pending = (tree, tissue, params, seed)
            return
        self.state_label.setText("analysing (the BraVa reference set takes a few seconds)...")
        w = create_worker(
            inspect_tree,
            tree,
            tissue,
            params,
            self.cache,
            seed,
            _start_thread=False,
            _ignore_errors=True,
        )
        w.returned.connect(self._on_result)
        w.errored.connect(self._on_error)
        w.finished.connect(self._on_finished)
        self.worker = w
        self._worker_generation = self._generation
        w.start()

    def _on_finished(self) -> None:
        self.worker = None
        if self._pending is not None and not self._closed:
            args, self._pending = self._pending, None
            self.show_tree(*args)

    def _on_error(self, exc: Exception) -> None:
        if self._worker_generation != self._generation:
            return  # the tree analysed is no longer the one shown
        self.state_label.setText("analysis failed")
        self.notifier.user_error("Analysing the tree", exc)

    def _on_result(self, res: Inspection) -> None:
        if self._worker_generation != self._generation:
            return  # cleared since (a new run): this is the previous tree's
        self.result = res
        self._show_territories(res)
        self.series_box.blockSignals(True)
        self.series_box.clear()
        if res.comparison is not None:
            self.series_box.addItems(list(res.comparison.tables))
        self.series_box.blockSignals(False)
        self._show_series(self.series_box.currentText())
        self._show_figures(res)
        note = ("; ".join(res.notes)) if res.notes else ""
        self.state_label.setText("analysed" + (f" ({note})" if note else ""))
        self.state_label.setToolTip(note)
        self.analysed.emit(res)

    # --- views ---
    def _show_territories(self, res: Inspection) -> None:
        self.summary_label.setText(res.summary)
        if res.territories is None:
            _fill(self.territory_table, ["territory"], [])
            return
        table = res.territories.table
        rows = [
            [
                fmt.format(int(r[key]) if fmt == "{:d}" else float(r[key]))
                for key, _h, fmt in _TERRITORY_COLUMNS
            ]
            for r in table
        ]
        _fill(self.territory_table, [h for _k, h, _f in _TERRITORY_COLUMNS], rows)
        # the first column: the territory's colour in the 3-D view and its name
        for i, r in enumerate(table):
            label = int(r["territory"])
            item = self.territory_table.item(i, 0)
            item.setText(f"{label}  {territory_name(label)}")
            if 1 <= label <= len(TERRITORY_RGB):
                item.setData(Qt.ItemDataRole.DecorationRole, QColor(*TERRITORY_RGB[label - 1]))
            item.setToolTip(
                f"Territory {label}: the tissue fed by one of the three largest vessels from "
                "the inlet, ranked by flow; drawn in this colour in the 3-D view when it is "
                "coloured by territory"
            )
        self.territory_table.resizeColumnsToContents()

    def _show_series(self, label: str) -> None:
        if self.result is None or self.result.comparison is None or not label:
            return
        tab = self.result.comparison.tables.get(label)
        if tab is None:
            return
        cols = list(ORDER_TABLE_COLUMNS)
        rows = [[_num(tab.columns[c][k]) for c in cols] for k in range(tab.orders.size)]
        _fill(self.order_table, cols, rows)

    def _show_figures(self, res: Inspection) -> None:
        for c in self.canvases.values():
            self.figure_stack.removeWidget(c)
            c.deleteLater()
        self.canvases = {}
        self.figure_box.blockSignals(True)
        self.figure_box.clear()
        for name, fig in res.figures.items():
            canvas = _FigureCanvas(fig)
            canvas.setMinimumSize(240, 200)
            self.canvases[name] = canvas
            self.figure_stack.addWidget(canvas)
            self.figure_box.addItem(_FIGURE_TITLES.get(name, name), name)
        self.figure_box.blockSignals(False)
        self.figure_box.setCurrentIndex(0)
        self.figure_stack.setCurrentIndex(0)
