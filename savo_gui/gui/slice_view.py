"""One slice view: a numpy RGB slice drawn as a QImage, with crosshair, inlets and labels.

The view knows nothing of volumes or of the document; :class:`~savo_gui.gui.ortho_view.OrthoViewer`
hands it an RGB image and the in-plane positions to mark, and listens to its signals.

Mouse and keys
--------------
:data:`MOUSE_BINDINGS` and :data:`KEY_BINDINGS` say what the mouse and the keys do, in the
words of Help > Keyboard shortcuts (which reads them); ``keyPressEvent`` is driven by
:data:`KEY_BINDINGS` itself. Clicks emit ``clicked`` (with ``navigate_only`` for Shift), a
click on an inlet's marker ``inletPicked``, drags of one ``inletDragged`` then
``inletDropped``, right drags ``windowDragged``, wheel and keys ``stepRequested``; the inlet
keys ``addRequested``, ``deleteRequested`` and ``cancelRequested``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from PySide6.QtCore import QLineF, QPointF, QRectF, Qt, Signal
from PySide6.QtGui import QColor, QFont, QImage, QPainter, QPen
from PySide6.QtWidgets import QSizePolicy, QWidget

from .slicing import SlicePlane

__all__ = ["SliceView", "InletMark"]


@dataclass(frozen=True)
class InletMark:
    """An inlet as a slice view draws it: where (continuous voxel index), its name and colour
    (RGB 0..255), and whether it is the selected one."""

    ijk: np.ndarray
    name: str
    rgb: tuple[int, int, int]
    selected: bool = False


_GRAB_PX = 9.0

_K = Qt.Key
#: the slice views' keys: (Qt keys, what they do, the SliceView method and its argument)
KEY_BINDINGS: tuple[tuple[tuple[Qt.Key, ...], str, str, object], ...] = (
    ((_K.Key_Up, _K.Key_Right), "next slice", "step", 1),
    ((_K.Key_Down, _K.Key_Left), "previous slice", "step", -1),
    ((_K.Key_PageUp,), "10 slices on", "step", 10),
    ((_K.Key_PageDown,), "10 slices back", "step", -10),
    ((_K.Key_Plus, _K.Key_Equal), "zoom in", "zoom_by", 1.25),
    ((_K.Key_Minus,), "zoom out", "zoom_by", 0.8),
    ((_K.Key_0,), "reset zoom and pan", "reset_view", None),
    ((_K.Key_A,), "add an inlet: the next click places it", "request_add", None),
    ((_K.Key_Delete, _K.Key_Backspace), "delete the selected inlet", "request_delete", None),
    ((_K.Key_Escape,), "cancel adding an inlet", "request_cancel", None),
)
#: what the mouse does in a slice view (mousePressEvent, mouseMoveEvent, wheelEvent)
MOUSE_BINDINGS: tuple[tuple[str, str], ...] = (
    (
        "Left click",
        "moves the selected inlet (the root) there, when Click moves the selected inlet is "
        "ticked, and the crosshair; after A or Add inlet, adds an inlet there",
    ),
    ("Shift + left click", "moves the crosshair only"),
    ("Left click on an inlet's marker", "selects that inlet"),
    ("Left drag on an inlet's marker", "moves that inlet (one undo step)"),
    ("Right drag", "window (sideways) and level (up and down); the numbers follow"),
    ("Wheel", "steps through the slices"),
    ("Ctrl + wheel", "zooms about the pointer"),
    ("Middle drag, Ctrl + left drag", "pans"),
)
_KEY_ACTIONS = {key: (method, arg) for keys, _does, method, arg in KEY_BINDINGS for key in keys}


class SliceView(QWidget):
    """Draws one plane; emits voxel indices (continuous, float64[3]) for what the user does."""

    clicked = Signal(object, bool)  # ijk, navigate_only
    hovered = Signal(object)  # ijk under the pointer, None when it leaves the image
    inletPicked = Signal(int)  # the inlet whose marker was clicked (not dragged)
    inletDragged = Signal(int, object)  # inlet, ijk while dragging its marker
    inletDropped = Signal(int, object)  # inlet, ijk where its marker was released
    addRequested = Signal()
    deleteRequested = Signal()
    cancelRequested = Signal()
    stepRequested = Signal(int)  # slices to move by
    windowDragged = Signal(float, float)  # d(width), d(level) as fractions of the width

    def __init__(self, name: str, parent=None, colour=None):
        super().__init__(parent)
        self.setObjectName(f"slice_{name}")
        self.name = name
        #: the view's frame and name, the colour of its plane's outline in the 3-D view
        self.colour = QColor(*colour) if colour is not None else QColor(200, 200, 200)
        self.setMinimumSize(160, 160)
        self.setSizePolicy(QSizePolicy.Policy.Expanding, QSizePolicy.Policy.Expanding)
        self.setFocusPolicy(Qt.FocusPolicy.StrongFocus)
        self.setMouseTracking(True)
        self.plane: SlicePlane | None = None
        self.slice_index = 0
        self._rgb: np.ndarray | None = None
        self._qimage: QImage | None = None
        self._pixel_mm = (1.0, 1.0)
        self._labels: dict[str, str] = {}
        self.cursor_ijk: np.ndarray | None = None
        self.inlets: tuple[InletMark, ...] = ()
        #: the vessels near the slice: (M, 3) ends in continuous voxel index, (M, 3) RGB,
        #: (M,) radius mm (see set_vessels)
        self.vessels: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None
        self.zoom = 1.0
        self.pan = QPointF(0.0, 0.0)
        self._drag: str | None = None  # "inlet", "pan", "window", "click"
        self._drag_inlet = -1
        self._dragged = False
        self._last = self._press = QPointF()

    # --- inputs from the viewer ---
    def set_plane(self, plane: SlicePlane, pixel_mm, labels: dict[str, str]) -> None:
        self.plane = plane
        self._pixel_mm = tuple(float(v) for v in pixel_mm)
        self._labels = dict(labels)
        self.zoom = 1.0
        self.pan = QPointF(0.0, 0.0)

    def set_image(self, rgb: np.ndarray, slice_index: int) -> None:
        rgb = np.ascontiguousarray(rgb, dtype=np.uint8)
        h, w, _ = rgb.shape
        self._rgb = rgb  # the QImage borrows this buffer
        self._qimage = QImage(rgb.data, w, h, 3 * w, QImage.Format.Format_RGB888)
        self.slice_index = int(slice_index)
        self.update()

    def set_marks(self, cursor_ijk, inlets=()) -> None:
        """The crosshair at ``cursor_ijk`` and the :class:`InletMark` s ``inlets``."""
        self.cursor_ijk = None if cursor_ijk is None else np.asarray(cursor_ijk, float)
        self.inlets = tuple(inlets)
        self.update()

    def set_vessels(self, a_ijk, b_ijk, rgb, radius_mm) -> None:
        """Draw the vessel pieces ``a_ijk[m]`` -> ``b_ijk[m]`` (continuous voxel indices, near
        this slice) in colour ``rgb[m]`` (0..255), as wide as their radius allows; None
        (``a_ijk``) draws none."""
        if a_ijk is None or len(a_ijk) == 0:
            self.vessels = None
        else:
            self.vessels = (
                np.asarray(a_ijk, float),
                np.asarray(b_ijk, float),
                np.asarray(rgb, np.uint8).reshape(-1, 3),
                np.asarray(radius_mm, float),
            )
        self.update()

    @property
    def root_ijk(self) -> np.ndarray | None:
        """Where the selected inlet is (continuous voxel index), None without inlets."""
        for m in self.inlets:
            if m.selected:
                return m.ijk
        return None

    # --- geometry: image pixel (col, row) <-> widget point ---
    def _scale(self) -> float:
        """Widget pixels per mm."""
        if self.plane is None:
            return 1.0
        wmm = self.plane.n_cols * self._pixel_mm[0]
        hmm = self.plane.n_rows * self._pixel_mm[1]
        return min((self.width() - 24) / wmm, (self.height() - 24) / hmm) * self.zoom

    def _origin(self) -> QPointF:
        s = self._scale()
        wmm = self.plane.n_cols * self._pixel_mm[0]
        hmm = self.plane.n_rows * self._pixel_mm[1]
        return QPointF(
            (self.width() - wmm * s) / 2 + self.pan.x(),
            (self.height() - hmm * s) / 2 + self.pan.y(),
        )

    def pixel_to_widget(self, col: float, row: float) -> QPointF:
        s, o = self._scale(), self._origin()
        return QPointF(
            o.x() + (col + 0.5) * self._pixel_mm[0] * s, o.y() + (row + 0.5) * self._pixel_mm[1] * s
        )

    def widget_to_pixel(self, p: QPointF) -> tuple[float, float]:
        s, o = self._scale(), self._origin()
        return (
            (p.x() - o.x()) / (self._pixel_mm[0] * s) - 0.5,
            (p.y() - o.y()) / (self._pixel_mm[1] * s) - 0.5,
        )

    def widget_to_voxel(self, p: QPointF) -> np.ndarray:
        c, r = self.widget_to_pixel(p)
        return self.plane.pixel_to_voxel(c, r, self.slice_index)

    def voxel_to_widget(self, ijk) -> QPointF:
        return self.pixel_to_widget(*self.plane.voxel_to_pixel(ijk))

    def voxels_to_widget(self, ijk: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Widget x and y of many continuous voxel indices (N, 3) at once."""
        pl = self.plane
        c, r = ijk[:, pl.col_axis], ijk[:, pl.row_axis]
        if pl.col_flip:
            c = pl.n_cols - 1 - c
        if pl.row_flip:
            r = pl.n_rows - 1 - r
        s, o = self._scale(), self._origin()
        return o.x() + (c + 0.5) * self._pixel_mm[0] * s, o.y() + (r + 0.5) * self._pixel_mm[1] * s

    def _inside(self, ijk: np.ndarray) -> bool:
        c, r = self.plane.voxel_to_pixel(ijk)
        return -0.5 <= c <= self.plane.n_cols - 0.5 and -0.5 <= r <= self.plane.n_rows - 0.5

    # --- painting ---
    def paintEvent(self, event):
        p = QPainter(self)
        p.fillRect(self.rect(), QColor(0, 0, 0))
        if self.plane is None or self._qimage is None:
            p.setPen(QColor(160, 160, 160))
            p.drawText(self.rect(), Qt.AlignmentFlag.AlignCenter, "open a tissue or the demo")
            p.end()
            return
        tl = self.pixel_to_widget(-0.5, -0.5)
        br = self.pixel_to_widget(self.plane.n_cols - 0.5, self.plane.n_rows - 0.5)
        p.drawImage(QRectF(tl, br), self._qimage)
        if self.vessels is not None:
            self._paint_vessels(p)
        if self.cursor_ijk is not None:
            c = self.voxel_to_widget(self.cursor_ijk)
            pen = QPen(QColor(60, 220, 60, 200))
            pen.setWidthF(1.0)
            p.setPen(pen)
            p.drawLine(QPointF(tl.x(), c.y()), QPointF(br.x(), c.y()))
            p.drawLine(QPointF(c.x(), tl.y()), QPointF(c.x(), br.y()))
        for m in sorted(self.inlets, key=lambda m: m.selected):  # the selected one on top
            self._paint_inlet(p, m, named=len(self.inlets) > 1 or m.name != "root")
        self._paint_labels(p)
        frame = QPen(self.colour)
        frame.setWidthF(2.0)
        p.setPen(frame)
        p.setBrush(Qt.BrushStyle.NoBrush)
        p.drawRect(QRectF(self.rect()).adjusted(1, 1, -1, -1))
        p.end()

    def _paint_vessels(self, p: QPainter) -> None:
        """The vessels near the slice, each in its colour (its inlet's, or for one tree its
        territory's), 1-4 px wide by radius on screen."""
        a, b, rgb, radius = self.vessels
        ax, ay = self.voxels_to_widget(a)
        bx, by = self.voxels_to_widget(b)
        px_per_mm = self._scale()
        width = np.clip(np.round(2.0 * radius * px_per_mm), 1, 4)
        key = (rgb.astype(np.int64) @ np.array([65536, 256, 1])) * 8 + width.astype(np.int64)
        ends = np.column_stack([ax, ay, bx, by])
        groups = [np.flatnonzero(key == k) for k in np.unique(key)]
        lines = [[QLineF(*e) for e in ends[sel].tolist()] for sel in groups]
        # the wider vessels over a dark edge, so that they show on any background (the blue
        # of white matter, the white of a vessel in the angiogram); the thin ones without
        # (most of them: an edge each doubled the time the views took to draw)
        for halo in (True, False):
            for sel, group in zip(groups, lines):
                w = float(width[sel[0]])
                if halo and w < 2:
                    continue
                colour = QColor(0, 0, 0, 150) if halo else QColor(*(int(v) for v in rgb[sel[0]]))
                pen = QPen(colour)
                pen.setWidthF(w + (2.0 if halo else 0.0))
                pen.setCapStyle(Qt.PenCapStyle.RoundCap if w >= 2 else Qt.PenCapStyle.FlatCap)
                p.setPen(pen)
                p.drawLines(group)

    def _paint_inlet(self, p: QPainter, m: InletMark, named: bool) -> None:
        """An inlet's marker in its colour: a ring and a cross, solid on its own slice and
        dashed (fainter) off it; the selected one larger and thicker, with its name."""
        q = self.voxel_to_widget(m.ijk)
        on_slice = abs(m.ijk[self.plane.normal] - self.slice_index) <= 0.5
        colour = QColor(*m.rgb, 255 if on_slice else 170)
        pen = QPen(colour)
        pen.setWidthF(2.5 if m.selected else 1.5)
        if not on_slice:
            pen.setStyle(Qt.PenStyle.DashLine)
        p.setPen(pen)
        p.setBrush(Qt.BrushStyle.NoBrush)
        ring, arm = (7.0, 11.0) if m.selected else (5.0, 8.0)
        p.drawEllipse(q, ring, ring)
        p.drawLine(q + QPointF(-arm, 0), q + QPointF(arm, 0))
        p.drawLine(q + QPointF(0, -arm), q + QPointF(0, arm))
        if named:
            f = QFont(self.font())
            f.setBold(m.selected)
            p.setFont(f)
            p.drawText(q + QPointF(arm + 2, -arm + 2), m.name)

    def _paint_labels(self, p: QPainter) -> None:
        f = QFont(self.font())
        f.setBold(True)
        f.setPointSize(max(9, f.pointSize()))
        p.setFont(f)
        p.setPen(QColor(255, 230, 80))
        r = self.rect().adjusted(4, 2, -4, -2)
        al = Qt.AlignmentFlag
        p.drawText(r, al.AlignLeft | al.AlignVCenter, self._labels.get("left", ""))
        p.drawText(r, al.AlignRight | al.AlignVCenter, self._labels.get("right", ""))
        p.drawText(r, al.AlignHCenter | al.AlignTop, self._labels.get("top", ""))
        p.drawText(r, al.AlignHCenter | al.AlignBottom, self._labels.get("bottom", ""))
        f.setBold(False)
        f.setPointSize(max(7, f.pointSize() - 2))
        p.setFont(f)
        p.setPen(self.colour)
        p.drawText(r, al.AlignLeft | al.AlignTop, f"{self.name}\n{self.slice_index}")

    # --- mouse and keys ---
    def inlet_at(self, pos: QPointF) -> int:
        """The inlet whose marker is under ``pos`` (the nearest, the selected one first when
        two overlap), -1 for none."""
        best, best_d = -1, 2 * _GRAB_PX
        for k, m in enumerate(self.inlets):
            d = (self.voxel_to_widget(m.ijk) - pos).manhattanLength() - (0.5 if m.selected else 0)
            if d <= best_d:
                best, best_d = k, d
        return best

    def mousePressEvent(self, e):
        if self.plane is None:
            return
        pos = e.position()
        self._last = self._press = pos
        mods = e.modifiers()
        if e.button() == Qt.MouseButton.LeftButton:
            if mods & Qt.KeyboardModifier.ControlModifier:
                self._drag = "pan"
            elif not (mods & Qt.KeyboardModifier.ShiftModifier) and self.inlet_at(pos) >= 0:
                self._drag = "inlet"
                self._drag_inlet = self.inlet_at(pos)
                self._dragged = False
            else:
                self._drag = "click"
        elif e.button() == Qt.MouseButton.MiddleButton:
            self._drag = "pan"
        elif e.button() == Qt.MouseButton.RightButton:
            self._drag = "window"

    def mouseMoveEvent(self, e):
        if self.plane is None:
            return
        pos = e.position()
        ijk = self.widget_to_voxel(pos)
        self.hovered.emit(ijk if self._inside(ijk) else None)
        d = pos - self._last
        if self._drag == "inlet":
            if self._dragged or (pos - self._press).manhattanLength() > 3:
                self._dragged = True
                self.inletDragged.emit(self._drag_inlet, ijk)
        elif self._drag == "pan":
            self.pan += d
            self.update()
        elif self._drag == "window":
            span = max(self.width(), 1)
            self.windowDragged.emit(d.x() / span, -d.y() / span)
        self._last = pos

    def mouseReleaseEvent(self, e):
        if self.plane is None:
            return
        ijk = self.widget_to_voxel(e.position())
        if self._drag == "inlet":
            if self._dragged:
                self.inletDropped.emit(self._drag_inlet, ijk)
            else:
                self.inletPicked.emit(self._drag_inlet)
        elif self._drag == "click" and self._inside(ijk):
            shift = bool(e.modifiers() & Qt.KeyboardModifier.ShiftModifier)
            self.clicked.emit(ijk, shift)
        self._drag = None

    def leaveEvent(self, e):
        self.hovered.emit(None)
        super().leaveEvent(e)

    def wheelEvent(self, e):
        steps = e.angleDelta().y() // 120 or (1 if e.angleDelta().y() > 0 else -1)
        if e.modifiers() & Qt.KeyboardModifier.ControlModifier:
            self.zoom_by(1.25**steps, e.position())
        else:
            self.stepRequested.emit(int(steps))
        e.accept()

    def zoom_by(self, factor: float, about: QPointF | None = None) -> None:
        if self.plane is None:
            return
        about = QPointF(self.width() / 2, self.height() / 2) if about is None else about
        before = self.widget_to_pixel(about)
        self.zoom = float(np.clip(self.zoom * factor, 0.25, 40.0))
        after = self.pixel_to_widget(*before)
        self.pan += about - after
        self.update()

    def reset_view(self) -> None:
        self.zoom = 1.0
        self.pan = QPointF(0.0, 0.0)
        self.update()

    def request_add(self) -> None:
        self.addRequested.emit()

    def request_delete(self) -> None:
        self.deleteRequested.emit()

    def request_cancel(self) -> None:
        self.cancelRequested.emit()

    def step(self, n: int) -> None:
        """Ask for the slice ``n`` slices on (the viewer moves the crosshair)."""
        self.stepRequested.emit(int(n))

    def keyPressEvent(self, e):
        action = _KEY_ACTIONS.get(e.key())
        if action is None:
            super().keyPressEvent(e)
            return
        method, arg = action
        if arg is None:
            getattr(self, method)()
        else:
            getattr(self, method)(arg)
