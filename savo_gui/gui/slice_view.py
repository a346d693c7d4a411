"""One slice view: a numpy RGB slice drawn as a QImage, with crosshair, root and labels.

The view knows nothing of volumes or of the document; :class:`~savo_gui.gui.ortho_view.OrthoViewer`
hands it an RGB image and the in-plane positions to mark, and listens to its signals.

Mouse and keys
--------------
:data:`MOUSE_BINDINGS` and :data:`KEY_BINDINGS` say what the mouse and the keys do, in the
words of Help > Keyboard shortcuts (which reads them); ``keyPressEvent`` is driven by
:data:`KEY_BINDINGS` itself. Clicks emit ``clicked`` (with ``navigate_only`` for Shift),
drags of the root marker ``rootDragged`` then ``rootDropped``, right drags
``windowDragged``, wheel and keys ``stepRequested``.
"""

from __future__ import annotations

import numpy as np
from PySide6.QtCore import QPointF, QRectF, Qt, Signal
from PySide6.QtGui import QColor, QFont, QImage, QPainter, QPen
from PySide6.QtWidgets import QSizePolicy, QWidget

from .slicing import SlicePlane

__all__ = ["SliceView"]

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
)
#: what the mouse does in a slice view (mousePressEvent, mouseMoveEvent, wheelEvent)
MOUSE_BINDINGS: tuple[tuple[str, str], ...] = (
    (
        "Left click",
        "sets the root there (when Click sets the root is ticked) and moves the crosshair",
    ),
    ("Shift + left click", "moves the crosshair only"),
    ("Left drag on the root marker", "moves the root (one undo step)"),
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
    rootDragged = Signal(object)  # ijk while dragging the root marker
    rootDropped = Signal(object)  # ijk where the root marker was released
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
        self.root_ijk: np.ndarray | None = None
        self.zoom = 1.0
        self.pan = QPointF(0.0, 0.0)
        self._drag: str | None = None  # "root", "pan", "window", "click"
        self._last = QPointF()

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

    def set_marks(self, cursor_ijk, root_ijk) -> None:
        self.cursor_ijk = None if cursor_ijk is None else np.asarray(cursor_ijk, float)
        self.root_ijk = None if root_ijk is None else np.asarray(root_ijk, float)
        self.update()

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
        if self.cursor_ijk is not None:
            c = self.voxel_to_widget(self.cursor_ijk)
            pen = QPen(QColor(60, 220, 60, 200))
            pen.setWidthF(1.0)
            p.setPen(pen)
            p.drawLine(QPointF(tl.x(), c.y()), QPointF(br.x(), c.y()))
            p.drawLine(QPointF(c.x(), tl.y()), QPointF(c.x(), br.y()))
        if self.root_ijk is not None:
            self._paint_root(p)
        self._paint_labels(p)
        frame = QPen(self.colour)
        frame.setWidthF(2.0)
        p.setPen(frame)
        p.setBrush(Qt.BrushStyle.NoBrush)
        p.drawRect(QRectF(self.rect()).adjusted(1, 1, -1, -1))
        p.end()

    def _paint_root(self, p: QPainter) -> None:
        q = self.voxel_to_widget(self.root_ijk)
        on_slice = abs(self.root_ijk[self.plane.normal] - self.slice_index) <= 0.5
        pen = QPen(QColor(255, 40, 40) if on_slice else QColor(255, 120, 120, 170))
        pen.setWidthF(2.0)
        if not on_slice:
            pen.setStyle(Qt.PenStyle.DashLine)
        p.setPen(pen)
        p.setBrush(Qt.BrushStyle.NoBrush)
        p.drawEllipse(q, 7.0, 7.0)
        p.drawLine(q + QPointF(-11, 0), q + QPointF(11, 0))
        p.drawLine(q + QPointF(0, -11), q + QPointF(0, 11))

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
    def _near_root(self, pos: QPointF) -> bool:
        if self.root_ijk is None:
            return False
        q = self.voxel_to_widget(self.root_ijk)
        return (q - pos).manhattanLength() <= 2 * _GRAB_PX

    def mousePressEvent(self, e):
        if self.plane is None:
            return
        pos = e.position()
        self._last = pos
        mods = e.modifiers()
        if e.button() == Qt.MouseButton.LeftButton:
            if mods & Qt.KeyboardModifier.ControlModifier:
                self._drag = "pan"
            elif self._near_root(pos) and not (mods & Qt.KeyboardModifier.ShiftModifier):
                self._drag = "root"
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
        if self._drag == "root":
            self.rootDragged.emit(ijk)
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
        if self._drag == "root":
            self.rootDropped.emit(ijk)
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
