"""The inlet table: one row per inlet (its colour, name, position, flow mode and flow).

The table observes the document's inlets and changes them only through the document's
undoable methods (rename, flow, add, delete), as the slice views do; its selection is the
document's (a row chosen here brings the slice views' crosshair to that inlet, an inlet picked
in a slice view is the row selected here). What an edit cannot do (a name a file cannot keep)
is said on the line under the table, beside the edit, and the document is left as it was; two
inlets sharing a name are marked on their rows (Start refuses them until one is renamed).
"""

from __future__ import annotations

from PySide6.QtCore import QSignalBlocker, Qt, Signal
from PySide6.QtGui import QBrush, QColor
from PySide6.QtWidgets import (
    QAbstractItemView,
    QComboBox,
    QDoubleSpinBox,
    QHBoxLayout,
    QHeaderView,
    QLabel,
    QPushButton,
    QTableWidget,
    QTableWidgetItem,
    QVBoxLayout,
    QWidget,
)

from savo_gui.model.forest import InletError

from .document import Document
from .ortho_view import inlet_rgb

__all__ = ["InletTable", "COLUMNS", "FLOW_WORDS", "DEFAULT_PRESCRIBED_ML_PER_MIN"]

#: the table's columns, as the user reads them (the last, "ml/min", is the prescribed flow)
COLUMNS = ("", "Inlet", "Position (mm)", "Flow", "ml/min")
COLOUR, NAME, POSITION, MODE, FLOW = range(len(COLUMNS))
#: the flow modes in the user's words (model.forest.FLOW_MODES)
FLOW_WORDS = {"free": "free", "prescribed": "prescribed"}
#: the flow a newly prescribed inlet starts with: about an internal carotid's, as measured by
#: phase-contrast MRI (the user types the measured one)
DEFAULT_PRESCRIBED_ML_PER_MIN = 250.0
_DUPLICATE_BG = QColor(255, 212, 209)


class InletTable(QWidget):
    """Rows of the document's inlets, with Add inlet and Delete inlet."""

    #: the user chose inlet k in the table (the window brings the slice views to it)
    chosen = Signal(int)
    #: Add inlet pressed: the next click in a slice view places it
    addRequested = Signal()

    def __init__(self, doc: Document, parent=None):
        super().__init__(parent)
        self.doc = doc
        self._filling = False
        col = QVBoxLayout(self)
        col.setContentsMargins(0, 0, 0, 0)
        self.table = QTableWidget(0, len(COLUMNS))
        self.table.setObjectName("inlet_table")
        self.table.setHorizontalHeaderLabels(COLUMNS)
        self.table.horizontalHeaderItem(FLOW).setToolTip("Prescribed flow (ml/min)")
        self.table.horizontalHeaderItem(MODE).setToolTip(
            "Free: the optimisation decides the inlet's share; prescribed: a given flow"
        )
        self.table.horizontalHeaderItem(COLOUR).setToolTip("The inlet's colour")
        self.table.verticalHeader().hide()
        self.table.setSelectionBehavior(QAbstractItemView.SelectionBehavior.SelectRows)
        self.table.setSelectionMode(QAbstractItemView.SelectionMode.SingleSelection)
        self.table.setEditTriggers(
            QAbstractItemView.EditTrigger.DoubleClicked
            | QAbstractItemView.EditTrigger.EditKeyPressed
            | QAbstractItemView.EditTrigger.AnyKeyPressed
        )
        head = self.table.horizontalHeader()
        head.setSectionResizeMode(QHeaderView.ResizeMode.ResizeToContents)
        head.setStretchLastSection(True)
        self.table.setToolTip(
            "The arterial inlets, one tree each. Double-click a name to rename it; a click in "
            "a slice view moves the selected inlet there"
        )
        self.table.itemChanged.connect(self._on_item_changed)
        self.table.itemSelectionChanged.connect(self._on_selection)
        col.addWidget(self.table)
        bar = QHBoxLayout()
        self.add_button = QPushButton("Add inlet")
        self.add_button.setToolTip("Then click in a slice view where the artery enters (or: A)")
        self.add_button.clicked.connect(self.addRequested)
        self.delete_button = QPushButton("Delete inlet")
        self.delete_button.setToolTip("Delete the selected inlet (or: Delete in a slice view)")
        self.delete_button.clicked.connect(self.delete_selected)
        bar.addWidget(self.add_button)
        bar.addWidget(self.delete_button)
        bar.addStretch(1)
        col.addLayout(bar)
        self.message = QLabel("")
        self.message.setObjectName("inlet_message")
        self.message.setWordWrap(True)
        col.addWidget(self.message)
        doc.inletsChanged.connect(self.refresh)
        doc.tissueChanged.connect(self.refresh)
        self.refresh()

    # --- document -> table ---
    def refresh(self) -> None:
        """Fill the rows from the document (its inlets, their order, the selection)."""
        self._filling = True
        try:
            inlets = self.doc.inlets
            names = [i.name for i in inlets]
            self.table.setRowCount(len(inlets))
            for k, inlet in enumerate(inlets):
                # items and widgets are updated in place (one being edited may be the sender)
                swatch = self._item(k, COLOUR, editable=False)
                # a decoration, not the background: the selection's colour would hide that
                swatch.setData(Qt.ItemDataRole.DecorationRole, QColor(*inlet_rgb(k, inlet.name)))
                swatch.setToolTip("The colour of this inlet's tree and marker")
                name = self._item(k, NAME, editable=True)
                name.setText(inlet.name)
                twin = names.count(inlet.name) > 1
                name.setBackground(QBrush(_DUPLICATE_BG) if twin else QBrush())
                name.setToolTip(
                    "Two inlets share this name: rename one (Start waits)"
                    if twin
                    else "Double-click to rename (e.g. ICA-L, ICA-R, BA)"
                )
                where = self._item(k, POSITION, editable=False)
                where.setText(", ".join(f"{v:.1f}" for v in inlet.xyz_mm))
                where.setToolTip("World (scanner RAS) mm; click in a slice view to move it")
                box = self.table.cellWidget(k, MODE) or self._mode_box(k)
                with QSignalBlocker(box):
                    box.setCurrentIndex(box.findData(inlet.flow_mode))
                spin = self.table.cellWidget(k, FLOW) or self._flow_spin(k)
                with QSignalBlocker(spin):
                    spin.setValue(inlet.flow_ml_per_min or 0.0)
                spin.setEnabled(inlet.prescribed)
                spin.setToolTip(
                    "Prescribed flow (ml/min): editable when the inlet's flow is prescribed"
                    if inlet.prescribed
                    else "Free flow: the anneal decides it (choose prescribed to give one)"
                )
            sel = self.doc.selected
            with QSignalBlocker(self.table):
                self.table.clearSelection()
                if sel is not None:
                    self.table.selectRow(sel)
            self._fit_height()
            self.delete_button.setEnabled(bool(inlets))
            self.add_button.setEnabled(self.doc.tissue is not None)
            if getattr(self, "_locked", False):
                self.set_locked(True)
        finally:
            self._filling = False

    def _fit_height(self) -> None:
        """As tall as its rows (two at least, eight at most: then it scrolls)."""
        t = self.table
        rows = min(max(t.rowCount(), 2), 8)
        row_h = t.verticalHeader().defaultSectionSize()
        bar = t.horizontalScrollBar().sizeHint().height()
        t.setFixedHeight(t.horizontalHeader().height() + rows * row_h + 2 * t.frameWidth() + bar)

    def _item(self, row: int, column: int, editable: bool) -> QTableWidgetItem:
        item = self.table.item(row, column)
        if item is None:
            item = QTableWidgetItem("")
            if not editable:
                item.setFlags(Qt.ItemFlag.ItemIsEnabled | Qt.ItemFlag.ItemIsSelectable)
            self.table.setItem(row, column, item)
        return item

    def set_locked(self, locked: bool) -> None:
        """While a run is under way its inlets cannot change: nothing here edits them, but the
        rows stay in colour (the swatches are the key to the trees in the views)."""
        self._locked = bool(locked)
        self.table.setEditTriggers(
            QAbstractItemView.EditTrigger.NoEditTriggers
            if locked
            else QAbstractItemView.EditTrigger.DoubleClicked
            | QAbstractItemView.EditTrigger.EditKeyPressed
            | QAbstractItemView.EditTrigger.AnyKeyPressed
        )
        for r in range(self.table.rowCount()):
            for col in (MODE, FLOW):
                w = self.table.cellWidget(r, col)
                if w is not None:
                    w.setEnabled(not locked and (col == MODE or self.doc.inlets[r].prescribed))
        self.add_button.setEnabled(not locked and self.doc.tissue is not None)
        self.delete_button.setEnabled(not locked and bool(self.doc.inlets))
        self.table.setToolTip(
            "The inlets of the run under way (stop it to change them)" if locked else ""
        )

    def _mode_box(self, k: int) -> QComboBox:
        box = QComboBox()
        box.setObjectName(f"inlet_mode_{k}")
        for key, words in FLOW_WORDS.items():
            box.addItem(words, key)
        box.setToolTip(
            "Free: the optimisation decides how much tissue this inlet feeds. Prescribed: its "
            "flow is fixed (e.g. measured by phase-contrast MRI)"
        )
        box.activated.connect(lambda _i, k=k, box=box: self._on_mode(k, box.currentData()))
        self.table.setCellWidget(k, MODE, box)
        return box

    def _flow_spin(self, k: int) -> QDoubleSpinBox:
        spin = QDoubleSpinBox()
        spin.setObjectName(f"inlet_flow_{k}")
        spin.setRange(0.0, 10_000.0)
        spin.setSpecialValueText("\u2014")  # 0, a free inlet's: no flow of its own to show
        spin.setDecimals(1)
        spin.setSingleStep(10.0)
        spin.setKeyboardTracking(False)  # one undo step on Enter, not one per keystroke
        spin.valueChanged.connect(lambda v, k=k: self._on_flow(k, v))
        self.table.setCellWidget(k, FLOW, spin)
        return spin

    # --- table -> document ---
    def _say(self, text: str, error: bool = False) -> None:
        self.message.setText(text)
        self.message.setStyleSheet("color: #8b0000" if error else "")

    def _on_item_changed(self, item: QTableWidgetItem) -> None:
        if self._filling or item.column() != NAME:
            return
        k = item.row()
        try:
            self.doc.rename_inlet(k, item.text())
        except InletError as e:
            self._say(f"Not renamed: {e}", error=True)
            self.refresh()  # the old name back in its cell
            return
        self._say("")

    def _on_mode(self, k: int, mode: str) -> None:
        if self._filling:
            return
        flow = None
        if mode == "prescribed":
            flow = self.doc.inlets[k].flow_ml_per_min or DEFAULT_PRESCRIBED_ML_PER_MIN
        self.doc.set_inlet_flow(k, mode, flow)
        self._say(
            f"Inlet {self.doc.inlets[k].name}: type its measured flow in ml/min"
            if mode == "prescribed"
            else ""
        )

    def _on_flow(self, k: int, value: float) -> None:
        if self._filling or not self.doc.inlets[k].prescribed:
            return
        try:
            self.doc.set_inlet_flow(k, "prescribed", value)
        except InletError as e:
            self._say(str(e), error=True)
            return
        self._say("")

    def _on_selection(self) -> None:
        if self._filling:
            return
        rows = {i.row() for i in self.table.selectedIndexes()}
        if len(rows) == 1:
            self.chosen.emit(rows.pop())

    def delete_selected(self) -> None:
        k = self.doc.selected
        if k is not None:
            name = self.doc.inlets[k].name
            self.doc.delete_inlet(k)
            self._say(f"Deleted inlet {name} (Edit > Undo brings it back)")
