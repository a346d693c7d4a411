"""The before/after view of a what-if occlusion: which tissue changed supplier.

:func:`compute_shift` (run in a worker thread) calls :func:`savo_gui.io.occlusion.write_shift`
(the files ``savo occlude`` writes) and gathers what the view draws: both runs' territories as
volumes, coloured by inlet, the changed voxels, the table of ``territory_shift.csv`` and the
new forest. :class:`BeforeAfterView` shows the territories before and after side by side on
the same slice (one slider and one orientation drive both), the changed tissue highlighted
on the right, and the table in clinician words; :func:`shift_actors` adds the shifted tissue
(points in the colour of the inlet now feeding it) and the new forest's vessels to the 3-D
view.

An artery keeps its colour in both pictures: colours follow the *original* run's inlet order
(:func:`savo_gui.model.forest.inlet_colour`), whatever the new run's order.
"""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyvista as pv
from PySide6.QtCore import Qt
from PySide6.QtGui import QColor, QImage, QPixmap
from PySide6.QtWidgets import (
    QCheckBox,
    QComboBox,
    QHBoxLayout,
    QHeaderView,
    QLabel,
    QSlider,
    QTableWidget,
    QTableWidgetItem,
    QVBoxLayout,
    QWidget,
)

from savo_gui.io.occlusion import SHIFT_FILES, write_shift
from savo_gui.io.rundir import RunDirectory
from savo_gui.model.forest import inlet_colour

from .slicing import SlicePlane, planes_for

__all__ = [
    "ShiftResult",
    "compute_shift",
    "BeforeAfterView",
    "shift_actors",
    "TABLE_HEADERS",
    "AXES",
]

#: the table's columns, in the words of the view
TABLE_HEADERS = (
    "Fed before by",
    "Fed now by",
    "ml",
    "Vessel path to the tissue before (mm)",
    "Vessel path to the tissue now (mm)",
)
#: slice orientations as the combo box names them -> the slice views' planes (radiological, as
#: the window's slice views: :mod:`~.slicing`)
AXES = {"Axial": "axial", "Coronal": "coronal", "Sagittal": "sagittal"}
#: how much of an unchanged voxel's colour shows on the right (the changed tissue stands out)
UNCHANGED_SHADE = 0.35
_OUTSIDE = np.array([18, 18, 22], np.uint8)
#: the 3-D view shows at most this many points of shifted tissue (evenly thinned)
MAX_POINTS = 60_000


@dataclass
class ShiftResult:
    """What the before/after view shows (made off the GUI thread by :func:`compute_shift`)."""

    before_run: Path
    after_run: Path
    #: the original run's inlet names: label k is ``names[k]`` in both volumes
    names: tuple
    #: the blocked or reduced inlet and what happened to it ("blocked", "reduced to ...")
    inlet: str
    occlusion: str
    before: np.ndarray  # int8 volume: inlet index, -1 outside tissue
    after: np.ndarray
    changed: np.ndarray  # bool volume
    voxel_ml: float
    spacing_mm: tuple
    #: territory_shift.csv's rows of tissue that changed supplier (as read back)
    rows: list
    #: voxel -> world mm (the tissue's affine) and the new forest, for the 3-D view
    affine: np.ndarray
    forest: object
    #: :func:`shift_actors`'s meshes, made in the worker too
    meshes: tuple = ()

    @property
    def changed_ml(self) -> float:
        return float(self.changed.sum()) * self.voxel_ml

    def colour(self, name: str) -> tuple:
        return inlet_colour(self.names.index(name), name)


def _read_rows(path: Path) -> list[dict]:
    with path.open(newline="") as f:
        rows = list(csv.DictReader(f))
    out = []
    for r in rows:
        if r.get("changed") != "True":
            continue
        out.append(
            {
                "from": r["inlet_before"],
                "to": r["inlet_after"],
                "ml": float(r["volume_ml"]),
                "voxels": int(r["voxels"]),
                "path_before_mm": float(r["mean_path_before_mm"]),
                "path_after_mm": float(r["mean_path_after_mm"]),
            }
        )
    return out


def compute_shift(before_run, after_run) -> ShiftResult:
    """Write the territory shift into ``after_run`` (as ``savo occlude`` does) and gather
    the view's volumes. Slow (two territory maps): call it in a worker thread."""
    before_rd, after_rd = RunDirectory.open(before_run), RunDirectory.open(after_run)
    shift = write_shift(before_rd, after_rd)
    tissue = after_rd.tissue
    names = tuple(shift.before_names)
    remap = np.array([names.index(n) for n in shift.after_names], np.int8)
    before = np.full(tissue.shape, -1, np.int8)
    after = np.full(tissue.shape, -1, np.int8)
    idx = tuple(shift.ijk.T)
    before[idx] = np.asarray(shift.before, np.int8)
    after[idx] = remap[shift.after]
    changed = np.zeros(tissue.shape, bool)
    changed[idx] = shift.changed
    a = np.asarray(tissue.affine, float)[:3, :3]
    res = ShiftResult(
        before_run=Path(before_run),
        after_run=Path(after_run),
        names=names,
        inlet=str(after_rd.source.get("occluded_inlet", "")),
        occlusion=str(after_rd.source.get("occlusion", "blocked")),
        before=before,
        after=after,
        changed=changed,
        voxel_ml=float(shift.voxel_ml),
        spacing_mm=tuple(float(v) for v in np.linalg.norm(a, axis=0)),
        rows=_read_rows(after_rd.path / SHIFT_FILES[2]),
        affine=np.asarray(tissue.affine, float),
        forest=after_rd.read_forest(),
    )
    res.meshes = shift_actors(res)
    return res


def _flows(run: Path) -> dict:
    """Each inlet's flow (ml/min) in a run's cost.json (empty when it cannot be read)."""
    try:
        cost = json.loads((Path(run) / "cost.json").read_text())
        return {p["name"]: float(p["flow_ml_per_min"]) for p in cost.get("per_inlet", [])}
    except (OSError, ValueError, KeyError, TypeError):
        return {}


def _flow_line(result: ShiftResult) -> str:
    """``Flow (ml/min): ICA-L 300 -> blocked, ICA-R 290 -> 520, BA 150 -> 150``."""
    before, after = _flows(result.before_run), _flows(result.after_run)
    parts = []
    for name in result.names:
        b = f"{before[name]:.0f}" if name in before else "?"
        a = f"{after[name]:.0f}" if name in after else "blocked"
        parts.append(f"{name} {b} -> {a}")
    return "Flow (ml/min), before -> now: " + ", ".join(parts)


def _palette(names) -> np.ndarray:
    return np.array(
        [[round(255 * c) for c in inlet_colour(k, n)] for k, n in enumerate(names)], np.uint8
    )


def slice_rgb(res: ShiftResult, which: str, plane: SlicePlane, index: int) -> np.ndarray:
    """The ``which`` ("before" or "after") territories on slice ``index`` of ``plane``
    as an RGB image laid out as the window's slice views, the tissue that changed supplier
    at full colour and the rest shaded on the after picture."""
    vol = res.before if which == "before" else res.after
    lab = plane.image(vol, index)
    ch = plane.image(res.changed, index)
    pal = _palette(res.names)
    rgb = np.empty(lab.shape + (3,), np.uint8)
    rgb[:] = _OUTSIDE
    inside = lab >= 0
    rgb[inside] = pal[lab[inside]]
    if which == "after":
        dim = inside & ~ch
        rgb[dim] = (rgb[dim] * UNCHANGED_SHADE + _OUTSIDE * (1 - UNCHANGED_SHADE)).astype(np.uint8)
    return np.ascontiguousarray(rgb)


_SIDE = {
    "R": "right",
    "L": "left",
    "A": "front",
    "P": "back",
    "S": "top of the head",
    "I": "feet side",
}


class _SlicePicture(QLabel):
    """One slice as a picture, scaled to the voxel size, nearest neighbour."""

    def __init__(self, title: str, parent=None):
        super().__init__(parent)
        self.title = title
        self.setAlignment(Qt.AlignmentFlag.AlignCenter)
        self.setMinimumSize(260, 260)
        self.rgb: np.ndarray | None = None

    def show_rgb(self, rgb: np.ndarray, aspect: float) -> None:
        self.rgb = rgb
        h, w, _ = rgb.shape
        img = QImage(rgb.data, w, h, 3 * w, QImage.Format.Format_RGB888).copy()
        box = self.size()
        scale = max(1.0, min(box.width() / w, box.height() / (h * aspect)))
        pix = QPixmap.fromImage(img).scaled(
            round(w * scale),
            round(h * aspect * scale),
            Qt.AspectRatioMode.IgnoreAspectRatio,
            Qt.TransformationMode.FastTransformation,
        )
        self.setPixmap(pix)


class BeforeAfterView(QWidget):
    """A window: the territories before and after side by side, the table below.

    ``show_in_3d`` (a check box) adds the shifted tissue and the new forest to the main 3-D
    view, through ``on_3d(bool)``.
    """

    def __init__(self, result: ShiftResult, on_3d=None, parent=None):
        super().__init__(parent, Qt.WindowType.Window)
        self.result = result
        self._on_3d = on_3d
        self.setWindowTitle(
            f"What if {result.inlet} is {result.occlusion}: tissue that changed supplier"
        )
        lay = QVBoxLayout(self)
        lost = sum(r["ml"] for r in result.rows if r["from"] == result.inlet)
        others = result.changed_ml - lost
        head = QLabel(
            f"<b>{result.inlet} {result.occlusion}</b>: {lost:.1f} ml of the tissue it fed is "
            f"now fed by other arteries; {others:.1f} ml more moved between the other arteries "
            "as the trees were annealed again "
            f"({result.before_run.name} -> {result.after_run.name}). "
            "Left: who fed the tissue before; right: who feeds it now, the tissue that "
            "changed supplier in full colour."
        )
        head.setWordWrap(True)
        lay.addWidget(head)
        flows = QLabel(_flow_line(result))
        flows.setWordWrap(True)
        flows.setToolTip("Each artery's flow (ml/min) before and after, from the runs' cost.json")
        lay.addWidget(flows)
        self.flows = flows
        self.legend = QLabel(self._legend_html())
        lay.addWidget(self.legend)

        bar = QHBoxLayout()
        self.axis_combo = QComboBox()
        self.axis_combo.addItems(list(AXES))
        self.axis_combo.setToolTip("The slice both pictures show")
        bar.addWidget(self.axis_combo)
        self.slider = QSlider(Qt.Orientation.Horizontal)
        self.slider.setToolTip("Move both pictures through the brain together")
        bar.addWidget(self.slider, 1)
        self.slice_label = QLabel("")
        bar.addWidget(self.slice_label)
        self.planes = planes_for(result.changed.shape, result.affine)
        self.show_3d_box = QCheckBox("Show in the 3-D view")
        self.show_3d_box.setToolTip(
            "The tissue that changed supplier as points in its new artery's colour, with the "
            "new forest's vessels"
        )
        bar.addWidget(self.show_3d_box)
        lay.addLayout(bar)

        pics = QHBoxLayout()
        self.before_pic = _SlicePicture("Before")
        self.after_pic = _SlicePicture("After")
        for title, pic in (
            (f"Before: {result.before_run.name}", self.before_pic),
            (f"After: {result.after_run.name}", self.after_pic),
        ):
            col = QVBoxLayout()
            t = QLabel(title)
            t.setAlignment(Qt.AlignmentFlag.AlignCenter)
            col.addWidget(t)
            col.addWidget(pic, 1)
            pics.addLayout(col, 1)
        lay.addLayout(pics, 1)
        self.edges_label = QLabel("")
        self.edges_label.setAlignment(Qt.AlignmentFlag.AlignCenter)
        lay.addWidget(self.edges_label)

        lay.addWidget(QLabel("<b>Tissue that changed supplier</b>"))
        self.table = QTableWidget(0, len(TABLE_HEADERS))
        self.table.setHorizontalHeaderLabels(list(TABLE_HEADERS))
        self.table.horizontalHeader().setSectionResizeMode(QHeaderView.ResizeMode.ResizeToContents)
        self.table.verticalHeader().hide()
        self.table.setEditTriggers(QTableWidget.EditTrigger.NoEditTriggers)
        self._fill_table()
        lay.addWidget(self.table)

        self.axis_combo.currentTextChanged.connect(self._on_axis)
        self.slider.valueChanged.connect(self._draw)
        self.show_3d_box.toggled.connect(self._toggle_3d)
        self._on_axis(self.axis_combo.currentText())
        self.resize(1100, 800)

    def _legend_html(self) -> str:
        parts = []
        for k, name in enumerate(self.result.names):
            c = QColor.fromRgbF(*inlet_colour(k, name)).name()
            gone = (
                " (blocked)"
                if name == self.result.inlet and "blocked" in self.result.occlusion
                else ""
            )
            parts.append(f"<span style='color:{c}'>&#9632;</span> {name}{gone}")
        return "Fed by: " + " &nbsp; ".join(parts)

    def _fill_table(self) -> None:
        rows = self.result.rows
        self.table.setRowCount(len(rows) + 1)
        for r, row in enumerate(rows):
            cells = (
                row["from"],
                row["to"],
                f"{row['ml']:.1f}",
                f"{row['path_before_mm']:.0f}",
                f"{row['path_after_mm']:.0f}",
            )
            for c, text in enumerate(cells):
                it = QTableWidgetItem(text)
                if c >= 2:
                    it.setTextAlignment(Qt.AlignmentFlag.AlignRight | Qt.AlignmentFlag.AlignVCenter)
                if c < 2:
                    it.setForeground(QColor.fromRgbF(*self.result.colour(text)))
                it.setToolTip(f"{row['voxels']:,} voxels")
                self.table.setItem(r, c, it)
        total = QTableWidgetItem("All tissue that changed supplier")
        total.setToolTip(
            f"Of which {sum(r['ml'] for r in rows if r['from'] == self.result.inlet):.1f} ml "
            f"was fed by {self.result.inlet}"
        )
        self.table.setItem(len(rows), 0, total)
        ml = QTableWidgetItem(f"{sum(r['ml'] for r in rows):.1f}")
        ml.setTextAlignment(Qt.AlignmentFlag.AlignRight | Qt.AlignmentFlag.AlignVCenter)
        self.table.setItem(len(rows), 2, ml)

    def table_ml(self) -> list[float]:
        """The ml column of the table's rows (the total row left out)."""
        return [float(self.table.item(r, 2).text()) for r in range(self.table.rowCount() - 1)]

    # --- the slices ---
    def plane(self) -> SlicePlane:
        return self.planes[AXES[self.axis_combo.currentText()]]

    def _on_axis(self, _name: str) -> None:
        plane = self.plane()
        axis, n = plane.normal, plane.n_slices
        self.slider.blockSignals(True)
        self.slider.setRange(0, n - 1)
        # the slice with the most tissue that changed supplier
        other = tuple(a for a in range(3) if a != axis)
        per_slice = self.result.changed.sum(axis=other)
        self.slider.setValue(int(np.argmax(per_slice)) if per_slice.any() else n // 2)
        self.slider.blockSignals(False)
        self._draw()

    def _draw(self, *_args) -> None:
        plane, index = self.plane(), self.slider.value()
        w_mm, h_mm = plane.pixel_aspect(self.result.spacing_mm)
        for which, pic in (("before", self.before_pic), ("after", self.after_pic)):
            pic.show_rgb(slice_rgb(self.result, which, plane, index), h_mm / w_mm)
        e = plane.edge_labels(self.result.affine)
        self.edges_label.setText(
            f"Both pictures: the subject's {_SIDE[e['left']]} on the left, "
            f"{_SIDE[e['top']]} at the top"
        )
        ml = float(plane.image(self.result.changed, index).sum()) * self.result.voxel_ml
        self.slice_label.setText(
            f"slice {index + 1} of {self.slider.maximum() + 1}: {ml:.1f} ml changed"
        )

    def resizeEvent(self, e):
        super().resizeEvent(e)
        self._draw()

    def _toggle_3d(self, on: bool) -> None:
        if self._on_3d is not None:
            self._on_3d(bool(on))

    def closeEvent(self, e):
        if self.show_3d_box.isChecked():
            self.show_3d_box.setChecked(False)
        super().closeEvent(e)


def shift_actors(res: ShiftResult) -> tuple[pv.PolyData, pv.PolyData]:
    """The 3-D view's two meshes: the tissue that changed supplier as points (``rgb`` the
    colour of the inlet now feeding each) and the new forest's vessels as lines, each tree
    in its inlet's colour."""
    ijk = np.argwhere(res.changed)
    if len(ijk) > MAX_POINTS:
        ijk = ijk[:: int(np.ceil(len(ijk) / MAX_POINTS))]
    xyz = ijk @ res.affine[:3, :3].T + res.affine[:3, 3]
    pts = pv.PolyData(xyz.astype(np.float32))
    pal = _palette(res.names)
    pts["rgb"] = pal[res.after[tuple(ijk.T)]] if len(ijk) else np.zeros((0, 3), np.uint8)
    points, lines, colours, off = [], [], [], 0
    for name, tree in zip(res.forest.names, res.forest.trees):
        par = np.asarray(tree.parent)
        child = np.flatnonzero(par >= 0)
        p = np.asarray(tree.xyz_mm, float)
        points.append(p)
        pairs = np.stack([par[child], child], axis=1) + off
        lines.append(np.hstack([np.full((len(pairs), 1), 2), pairs]).ravel())
        colours.append(np.repeat(pal[res.names.index(name)][None], len(pairs), axis=0))
        off += len(p)
    vessels = pv.PolyData(np.vstack(points), lines=np.concatenate(lines).astype(np.int64))
    vessels.cell_data["rgb"] = np.vstack(colours)
    return pts, vessels
