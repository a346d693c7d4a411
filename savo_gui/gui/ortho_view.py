"""Three linked orthogonal slice views of the document's tissue and angiogram.

A shared crosshair (the cursor, a continuous voxel index) picks the slice of every view;
clicking moves the selected inlet (the root, for one) through the document's undo stack, a
click on an inlet's marker selects it and a drag moves it; A (or Add inlet in the inlet
table) makes the next click add an inlet, Delete removes the selected one. Every inlet is
drawn in its colour (:func:`~savo_gui.model.forest.inlet_colour`). The line under the views
says where the selected inlet is and whether Start can use it (coloured by
:attr:`RootStatus.level`); the readout
shows the voxel index, world mm and value under the pointer (and clears when the pointer leaves
the image); the go-to box moves the cursor to a typed world point.
The window (the width of the grey ramp) and level (its centre) are numbers to read and type,
in the background's own intensities (those of the readout), set by a right drag or a preset
(:data:`~.slicing.WINDOW_PRESETS`).
"""

from __future__ import annotations

import re

import numpy as np
from PySide6.QtCore import Qt, Signal
from PySide6.QtWidgets import (
    QCheckBox,
    QComboBox,
    QDoubleSpinBox,
    QFormLayout,
    QGridLayout,
    QLabel,
    QLineEdit,
    QSlider,
    QVBoxLayout,
    QWidget,
)

from savo_gui.io.angiogram import maximum_intensity_projection
from savo_gui.model.forest import Forest, inlet_colour

from .document import Document, inlet_called
from .slice_view import InletMark, SliceView
from .slicing import (
    PLANE_COLOURS,
    WINDOW_PRESETS,
    DisplayGrid,
    compose_rgb,
    level_window,
    planes_for,
    preset_window,
    window_level,
)
from .tree_colours import TERRITORY_RGB, UNASSIGNED_RGB
from .tree_geometry import drawable

__all__ = ["OrthoViewer", "BACKGROUNDS", "ADD_HINT", "inlet_rgb", "slab_pieces", "SLAB_MM"]

#: background choices: label map as grey values, the angiogram slice, the angiogram's MIP
BACKGROUNDS = ("labels", "angiogram", "angiogram MIP")
_LABEL_NAMES = {0: "outside the tissue", 1: "grey matter", 2: "white matter"}
#: the root line's text and background for each level of :class:`~.root_status.RootStatus`
ROOT_LINE_COLOURS = {
    "none": ("#505050", "#ececec"),
    "ok": ("#14532d", "#d7f0dc"),
    "warning": ("#6b3e00", "#ffe7b0"),
    "error": ("#8b0000", "#ffd4d1"),
}
READOUT_HINT = "point at a slice for its values"
#: the line under the views while the next click adds an inlet
ADD_HINT = (
    "Add inlet: click in a slice view where the artery enters (Shift+click only moves the "
    "crosshair; Esc cancels)."
)


#: the slice views draw the tree's vessels within this distance (mm) of the slice shown
SLAB_MM = 2.0


def slab_pieces(a, b, normal: int, lo: float, hi: float):
    """The parts of segments ``a[m]`` -> ``b[m]`` ((M, 3) points) whose coordinate ``normal``
    lies in [lo, hi]: ``(start, end, kept)``, ``kept`` the indices of the segments that
    reach into the slab."""
    za, zb = a[:, normal], b[:, normal]
    dz = zb - za
    flat = dz == 0
    with np.errstate(divide="ignore", invalid="ignore"):
        t_lo = np.where(flat, 0.0, (lo - za) / np.where(flat, 1.0, dz))
        t_hi = np.where(flat, 1.0, (hi - za) / np.where(flat, 1.0, dz))
    t0 = np.clip(np.minimum(t_lo, t_hi), 0.0, 1.0)
    t1 = np.clip(np.maximum(t_lo, t_hi), 0.0, 1.0)
    reach = np.where(flat, (za >= lo) & (za <= hi), t1 > t0)
    kept = np.flatnonzero(reach)
    d = (b - a)[kept]
    return a[kept] + t0[kept, None] * d, a[kept] + t1[kept, None] * d, kept


#: said when a click, a drag or a key would change the inlets of the run under way
LOCKED_HINT = (
    "The inlets of the run under way cannot change: stop it to move, add or delete one "
    "(the click moved the crosshair)"
)


def inlet_rgb(k: int, name: str | None = None) -> tuple[int, int, int]:
    """Inlet ``k``'s colour, 0..255 (the slice markers, the 3-D trees, the inlet table): a
    named artery's own (``model.forest.inlet_colour``)."""
    return tuple(int(round(255 * c)) for c in inlet_colour(k, name))


class OrthoViewer(QWidget):
    """Axial, coronal and sagittal views with controls; observes a :class:`Document`."""

    status = Signal(str)  # short messages for the status bar
    #: the slices shown moved (or the grid changed): {view name: (4, 3) corners in world mm}
    slicesMoved = Signal(object)

    def __init__(self, doc: Document, parent=None):
        super().__init__(parent)
        self.doc = doc
        self.views = {
            name: SliceView(name, colour=PLANE_COLOURS[name])
            for name in ("axial", "coronal", "sagittal")
        }
        self.planes = {}
        self.grid: DisplayGrid | None = None
        self.cursor_ijk: np.ndarray | None = None  # continuous index on self.grid
        self.window: tuple[float, float] = (0.0, 2.0)
        #: the WINDOW_PRESETS key the window came from; None once dragged or typed
        self.window_preset: str | None = "auto"
        self._mips: dict[str, np.ndarray] = {}
        self._value_range: tuple[float, float] = (0.0, 2.0)
        self._slices_sent = None
        #: the next click (not Shift+click) adds an inlet (A, or Add inlet)
        self.adding = False
        #: a run is under way: its inlets stay as they are (clicks only move the crosshair)
        self.inlets_locked = False
        #: the tree's segments (world mm ends, RGB, radius mm) for the slices (set_tree)
        self._segments: tuple | None = None
        self._segment_voxels: tuple | None = None  # (grid, ends in its voxel indices)
        self._build()
        for v in self.views.values():
            v.clicked.connect(self._on_clicked)
            v.hovered.connect(self._on_hovered)
            v.inletPicked.connect(self.show_inlet)
            v.inletDragged.connect(self._on_inlet_dragged)
            v.inletDropped.connect(self._on_inlet_dropped)
            v.addRequested.connect(self.arm_add)
            v.deleteRequested.connect(self.delete_selected)
            v.cancelRequested.connect(self.cancel_add)
            v.stepRequested.connect(self._on_step)
            v.windowDragged.connect(self._on_window_drag)
        doc.tissueChanged.connect(self._on_tissue)
        doc.angiogramChanged.connect(self._on_angiogram)
        doc.inletsChanged.connect(self._refresh_marks)
        doc.inletsRestored.connect(self._follow_root)
        for sig in (doc.inletsChanged, doc.tissueChanged, doc.angiogramChanged):
            sig.connect(self._show_root_status)
        self._show_root_status()

    # --- layout ---
    def _build(self) -> None:
        grid = QGridLayout(self)
        grid.setContentsMargins(0, 0, 0, 0)
        grid.setSpacing(2)
        grid.addWidget(self.views["axial"], 0, 0)
        grid.addWidget(self.views["coronal"], 0, 1)
        grid.addWidget(self.views["sagittal"], 1, 0)
        panel = QWidget()
        col = QVBoxLayout(panel)
        form = QFormLayout()
        self.background_box = QComboBox()
        self.background_box.addItems(BACKGROUNDS)
        self.background_box.setToolTip("What the slices show under the segmentation overlay")
        self.background_box.currentTextChanged.connect(self._on_background)
        form.addRow("Background", self.background_box)
        self.opacity_slider = QSlider(Qt.Orientation.Horizontal)
        self.opacity_slider.setRange(0, 100)
        self.opacity_slider.setValue(45)
        self.opacity_slider.setToolTip("Opacity of the grey/white segmentation overlay")
        self.opacity_slider.valueChanged.connect(self._render_all)
        form.addRow("Overlay", self.opacity_slider)
        self._build_window_controls(form)
        self.tree_box = QCheckBox("Show the tree on the slices")
        self.tree_box.setChecked(True)
        self.tree_box.setToolTip(
            f"The vessels within {SLAB_MM:g} mm of each slice, each in its inlet's colour (one "
            "tree: in its territories' colours, as in the 3-D view)"
        )
        self.tree_box.toggled.connect(self._refresh_marks)
        form.addRow(self.tree_box)
        self.pick_root_box = QCheckBox("Click moves the selected inlet")
        self.pick_root_box.setChecked(True)
        self.pick_root_box.setToolTip(
            "A click moves the selected inlet (the root) there; off: clicks only move the "
            "crosshair (Shift+click always does). A then a click adds an inlet; a click on an "
            "inlet's marker selects it, a drag moves it; Delete removes the selected one"
        )
        form.addRow(self.pick_root_box)
        self.goto_edit = QLineEdit()
        self.goto_edit.setPlaceholderText("x, y, z in mm")
        self.goto_edit.setToolTip("Move the crosshair to a world (scanner RAS) point in mm")
        self.goto_edit.returnPressed.connect(self._on_goto)
        form.addRow("Go to", self.goto_edit)
        col.addLayout(form)
        self.readout = QLabel(READOUT_HINT)
        self.readout.setObjectName("readout")
        self.readout.setTextInteractionFlags(Qt.TextInteractionFlag.TextSelectableByMouse)
        self.readout.setWordWrap(True)
        col.addWidget(self.readout)
        col.addStretch(1)
        grid.addWidget(panel, 1, 1)
        # the root's state, under the views it is picked in (and wrapping, never widening)
        self.root_line = QLabel("")
        self.root_line.setObjectName("root_state")
        self.root_line.setWordWrap(True)
        self.root_line.setTextInteractionFlags(Qt.TextInteractionFlag.TextSelectableByMouse)
        grid.addWidget(self.root_line, 2, 0, 1, 2)
        for i in (0, 1):
            grid.setColumnStretch(i, 1)
            grid.setRowStretch(i, 1)

    def _build_window_controls(self, form: QFormLayout) -> None:
        self.window_box = QComboBox()
        self.window_box.setObjectName("window_preset")
        for key, p in WINDOW_PRESETS.items():
            self.window_box.addItem(p.label, key)
            self.window_box.setItemData(
                self.window_box.count() - 1, p.why, Qt.ItemDataRole.ToolTipRole
            )
        self.window_box.addItem("Custom", None)
        self.window_box.setToolTip(
            "Window presets, from percentiles of what the views show (an angiogram's "
            "intensities have no fixed scale); a right drag or typed numbers make it Custom"
        )
        self.window_box.activated.connect(self._on_window_preset)
        # as narrow as the background's box: the panel must not widen the window
        self.window_box.setSizeAdjustPolicy(
            QComboBox.SizeAdjustPolicy.AdjustToMinimumContentsLengthWithIcon
        )
        self.window_box.setMinimumContentsLength(8)
        form.addRow("Window", self.window_box)
        unit = "in the background's intensities, as in the readout under the pointer"
        self.window_spin = QDoubleSpinBox()
        self.window_spin.setObjectName("window_width")
        self.window_spin.setToolTip(
            f"Window width: the width of the grey ramp, black at level - width/2 and white at "
            f"level + width/2 ({unit}); a right drag sideways changes it"
        )
        self.level_spin = QDoubleSpinBox()
        self.level_spin.setObjectName("window_level")
        self.level_spin.setToolTip(
            f"Level: the value shown mid-grey ({unit}); a right drag up or down changes it"
        )
        for spin, label in ((self.window_spin, "Width"), (self.level_spin, "Level")):
            spin.setKeyboardTracking(False)  # the image follows on Enter, not every keystroke
            spin.setAccelerated(True)
            spin.valueChanged.connect(self._on_window_typed)
            form.addRow(label, spin)

    # --- model -> view ---
    def _on_tissue(self) -> None:
        self._setup_grid(keep_cursor=False)

    def _on_angiogram(self) -> None:
        self._setup_grid(keep_cursor=True)
        model = self.window_box.model()
        for i in range(self.window_box.count()):
            key = self.window_box.itemData(i)
            needs_angiogram = key is not None and WINDOW_PRESETS[key].background is not None
            model.item(i).setEnabled(self.doc.angiogram is not None or not needs_angiogram)
        if self.doc.angiogram is None and self.background_box.currentText() != "labels":
            self.background_box.setCurrentText("labels")
        elif self.doc.angiogram is not None and self.background_box.currentText() == "labels":
            self.background_box.setCurrentText("angiogram")
        else:
            self.auto_window()

    def _setup_grid(self, keep_cursor: bool) -> None:
        t = self.doc.tissue
        if t is None:
            return
        world = self.cursor_world_mm if keep_cursor else None
        self.grid = DisplayGrid.for_volumes(t, self.doc.angiogram)
        g = self.grid
        self.planes = planes_for(g.shape, g.affine)
        for name, v in self.views.items():
            pl = self.planes[name]
            v.set_plane(pl, pl.pixel_aspect(g.voxel_size_mm), pl.edge_labels(g.affine))
        self._mips = {}
        self._slices_sent = None
        if world is None:
            world = (
                self.doc.root_mm
                if self.doc.root_mm is not None
                else (g.voxel_to_world_mm((np.asarray(g.shape, dtype=float) - 1) / 2))
            )
        self.cursor_ijk = g.world_mm_to_voxel(world)
        self.auto_window()

    def _on_background(self, text: str) -> None:
        if text != "labels" and self.doc.angiogram is None:
            self.status.emit("no angiogram open (File > Open angiogram)")
            self.background_box.setCurrentText("labels")
            return
        # the preset carries over when it suits the new background; a vessel preset becomes
        # the new background's own (slice <-> MIP); otherwise Auto
        key = self.window_preset
        meant = None if key is None else WINDOW_PRESETS[key].background
        if meant is not None and meant != text:
            fits = [k for k, p in WINDOW_PRESETS.items() if p.background == text]
            key = fits[0] if fits else None
        self.apply_window_preset(key or "auto")

    def _background_volume(self) -> np.ndarray | None:
        if self.grid is None:
            return None
        if self.background_box.currentText() == "labels" or self.doc.angiogram is None:
            return self.grid.labels
        return self.doc.angiogram.data

    def _shown_values(self) -> np.ndarray | None:
        """What the views show: the background volume, or its three projections."""
        vol = self._background_volume()
        if vol is None or self.background_box.currentText() != "angiogram MIP":
            return vol
        return np.concatenate([self._mip(name).ravel() for name in self.views])

    def auto_window(self) -> None:
        """The Auto preset: the 1st to 99.5th percentile of what is shown."""
        self.apply_window_preset("auto")

    def apply_window_preset(self, key: str) -> None:
        """Window with preset ``key`` of :data:`WINDOW_PRESETS`; a vessel preset also shows
        the background it is meant for."""
        p = WINDOW_PRESETS[key]
        if p.background is not None and self.doc.angiogram is None:
            self.status.emit(f"{p.label}: open an angiogram first (File > Open angiogram)")
            self._sync_window_controls()
            return
        self.window_preset = key
        if p.background is not None and self.background_box.currentText() != p.background:
            self.background_box.setCurrentText(p.background)  # comes back here
            return
        values = self._shown_values()
        if values is None:
            return
        self._value_range = (float(np.min(values)), float(np.max(values)))
        if values is self.grid.labels and key == "auto":
            lo, hi = 0.0, 2.5  # grey matter mid-grey, white matter light
        else:
            lo, hi = preset_window(values, key)
        self._set_window(lo, hi, key)

    def set_window(self, lo: float, hi: float) -> None:
        """Show values ``lo`` (black) to ``hi`` (white): a custom window."""
        self._set_window(lo, hi, None)

    def _set_window(self, lo: float, hi: float, preset: str | None) -> None:
        self.window = (float(lo), float(max(hi, lo + 1e-6)))
        self.window_preset = preset
        self._sync_window_controls()
        self._render_all()

    def _sync_window_controls(self) -> None:
        """The preset menu and the window/level numbers show :attr:`window`, with steps and
        decimals to suit the background's value range (0-1 or 0-4095 alike)."""
        lo, hi = self._value_range
        span = max(hi - lo, 1e-9)
        mag = int(np.floor(np.log10(span)))
        decimals = int(np.clip(3 - mag, 0, 8))
        width, level = window_level(*self.window)
        for spin, lim in (
            (self.window_spin, (10.0**-decimals, 10.0 * span)),
            (self.level_spin, (lo - 5.0 * span, hi + 5.0 * span)),
        ):
            spin.blockSignals(True)
            spin.setDecimals(decimals)
            spin.setSingleStep(10.0 ** (mag - 2))
            spin.setRange(*lim)
            spin.setValue(width if spin is self.window_spin else level)
            spin.blockSignals(False)
        self.window_box.setCurrentIndex(self.window_box.findData(self.window_preset))

    def _on_window_preset(self, index: int) -> None:
        key = self.window_box.itemData(index)
        if key is None:  # "Custom": the window as it is
            self._sync_window_controls()
        else:
            self.apply_window_preset(key)

    def _on_window_typed(self, _value: float) -> None:
        # the number not typed keeps its exact value (the boxes show rounded ones)
        width, level = window_level(*self.window)
        if self.sender() is self.window_spin:
            width = self.window_spin.value()
        else:
            level = self.level_spin.value()
        self.set_window(*level_window(width, level))

    def _mip(self, name: str) -> np.ndarray:
        if name not in self._mips:
            pl = self.planes[name]
            mip = maximum_intensity_projection(self.doc.angiogram, axis=pl.normal)
            self._mips[name] = pl.project(mip.image)
        return self._mips[name]

    def _slice_of(self, name: str) -> int:
        pl = self.planes[name]
        return int(np.clip(np.floor(self.cursor_ijk[pl.normal] + 0.5), 0, pl.n_slices - 1))

    def _render_all(self) -> None:
        if self.grid is None:
            return
        for name in self.views:
            self._render(name)
        self._refresh_marks()
        self._send_slices()

    def _send_slices(self) -> None:
        """Tell :attr:`slicesMoved` where the slices are, only when one of them moved."""
        shown = (id(self.grid), tuple(self._slice_of(name) for name in self.views))
        if shown == self._slices_sent:
            return
        self._slices_sent = shown
        self.slicesMoved.emit(self.slice_outlines_mm())

    def slice_outlines_mm(self) -> dict[str, np.ndarray]:
        """{view name: (4, 3) world mm corners of the slice it shows}."""
        return {
            name: self.grid.voxel_to_world_mm(pl.outline_voxels(self._slice_of(name)))
            for name, pl in self.planes.items()
        }

    def _render(self, name: str) -> None:
        pl = self.planes[name]
        k = self._slice_of(name)
        labels = pl.image(self.grid.labels, k)
        mode = self.background_box.currentText()
        if mode == "angiogram MIP" and self.doc.angiogram is not None:
            bg = self._mip(name)
        else:
            bg = pl.image(self._background_volume(), k)
        rgb = compose_rgb(bg, self.window, labels, self.opacity_slider.value() / 100.0)
        self.views[name].set_image(rgb, k)

    def _refresh_marks(self) -> None:
        g = self.grid
        if g is None or self.cursor_ijk is None:
            return
        marks = [
            InletMark(
                g.world_mm_to_voxel(i.xyz_mm), i.name, inlet_rgb(k, i.name), k == self.doc.selected
            )
            for k, i in enumerate(self.doc.inlets)
        ]
        for name, v in self.views.items():
            v.set_marks(self.cursor_ijk, marks)
            v.set_vessels(*self._vessels_near(name))

    # --- the tree on the slices ---
    def set_tree(self, tree, territory=None) -> None:
        """Draw ``tree`` (a model tree or a Forest; None: none) on the slices: a forest of
        several inlets each tree in its inlet's colour, one tree by ``territory`` (per node,
        as the 3-D mesh's) in the 3-D view's territory colours."""
        self._segment_voxels = None
        if tree is None:
            self._segments = None
        else:
            several = isinstance(tree, Forest) and tree.n_inlets > 1
            t = drawable(tree)
            parent = np.asarray(t.parent)
            kids = np.flatnonzero(parent >= 0)
            xyz = np.asarray(t.xyz_mm, dtype=float)
            if several:
                own = np.array([inlet_rgb(k, n) for k, n in enumerate(tree.names)], np.uint8)
                rgb = own[np.asarray(t.inlet)[kids]]
            else:
                palette = np.vstack([UNASSIGNED_RGB, TERRITORY_RGB])
                terr = np.zeros(len(parent), int) if territory is None else np.asarray(territory)
                rgb = palette[np.clip(terr[kids], 0, len(palette) - 1)]
            self._segments = (
                xyz[parent[kids]],
                xyz[kids],
                rgb,
                np.asarray(t.radius_mm, dtype=float)[kids],
            )
        self._refresh_marks()

    def _vessels_near(self, name: str):
        """(start, end, rgb, radius) of the vessel pieces within SLAB_MM of view ``name``'s
        slice, in display voxel indices (None, ... when there are none to draw)."""
        if self._segments is None or not self.tree_box.isChecked() or self.grid is None:
            return None, None, None, None
        g, pl = self.grid, self.planes[name]
        if self._segment_voxels is None or self._segment_voxels[0] is not g:
            a_mm, b_mm, rgb, radius = self._segments
            self._segment_voxels = (g, g.world_mm_to_voxel(a_mm), g.world_mm_to_voxel(b_mm))
        _g, a, b = self._segment_voxels
        _a, _b, rgb, radius = self._segments
        half = SLAB_MM / float(g.voxel_size_mm[pl.normal])
        k = self._slice_of(name)
        lo, hi = k - half, k + half
        za, zb = a[:, pl.normal], b[:, pl.normal]
        near = np.flatnonzero((np.minimum(za, zb) <= hi) & (np.maximum(za, zb) >= lo))
        p, q, kept = slab_pieces(a[near], b[near], pl.normal, lo, hi)
        return p, q, rgb[near[kept]], radius[near[kept]]

    def _show_root_status(self) -> None:
        st = self.doc.root_status()
        level, text = st.level, st.text
        if self.adding:
            level, text = "none", ADD_HINT
        elif len(self.doc.inlets) > 1:
            # which inlet the line is about: the selected one, in the slices' colour
            k = self.doc.selected
            text = f"{k + 1} of {len(self.doc.inlets)} inlets. {text}"
        fg, bg = ROOT_LINE_COLOURS[level]
        self.root_line.setText(text)
        self.root_line.setProperty("level", level)
        self.root_line.setStyleSheet(
            f"QLabel#root_state {{ color: {fg}; background: {bg}; padding: 4px 6px; "
            "border-radius: 3px; }"
        )

    # --- cursor ---
    def set_cursor_voxel(self, ijk) -> None:
        """Move the crosshair to continuous index ``ijk`` of the display grid."""
        if self.grid is None:
            return
        hi = np.asarray(self.grid.shape, dtype=float) - 1
        self.cursor_ijk = np.clip(np.asarray(ijk, dtype=float), 0.0, hi)
        self._render_all()
        self._show_readout(self.cursor_ijk)

    def set_cursor_world(self, xyz_mm) -> None:
        if self.grid is not None:
            self.set_cursor_voxel(self.grid.world_mm_to_voxel(xyz_mm))

    @property
    def cursor_world_mm(self) -> np.ndarray | None:
        if self.grid is None or self.cursor_ijk is None:
            return None
        return self.grid.voxel_to_world_mm(self.cursor_ijk)

    def _on_step(self, n: int) -> None:
        view = self.sender()
        if self.cursor_ijk is None or not isinstance(view, SliceView):
            return
        ijk = self.cursor_ijk.copy()
        ijk[self.planes[view.name].normal] = self._slice_of(view.name) + n
        self.set_cursor_voxel(ijk)

    def _on_window_drag(self, dwidth: float, dlevel: float) -> None:
        lo, hi = self.window
        width, level = hi - lo, (hi + lo) / 2
        width = max(width * (1.0 + 2.0 * dwidth), 1e-6)
        level += dlevel * width * 2.0
        self.set_window(level - width / 2, level + width / 2)

    def _on_goto(self) -> None:
        text = self.goto_edit.text()
        parts = [p for p in re.split(r"[,\s;]+", text.strip().strip("()[]")) if p]
        try:
            xyz = np.array([float(p) for p in parts], dtype=float)
            if xyz.shape != (3,) or not np.all(np.isfinite(xyz)):
                raise ValueError
        except ValueError:
            self.goto_edit.setStyleSheet("background: #ffd0d0")
            self.status.emit(f"go to: type three numbers in mm, e.g. -20, 5, 12 (got {text!r})")
            return
        self.goto_edit.setStyleSheet("")
        self.set_cursor_world(xyz)

    def show_inlet(self, k: int) -> None:
        """Select inlet ``k`` and bring the crosshair (and the slices) to it."""
        self.doc.select(k)
        if self.doc.root_mm is not None:
            self.set_cursor_world(self.doc.root_mm)

    def _follow_root(self) -> None:
        """Undo or redo moved the root: show it (the crosshair on it, its slices)."""
        if self.doc.root_mm is not None:
            self.set_cursor_world(self.doc.root_mm)

    # --- clicks and drags ---
    def set_inlets_locked(self, on: bool) -> None:
        """While a run is under way its inlets cannot change (as its parameters cannot)."""
        self.inlets_locked = bool(on)
        if on and self.adding:
            self._set_adding(False)

    def _locked(self) -> bool:
        if self.inlets_locked:
            self.status.emit(LOCKED_HINT)
        return self.inlets_locked

    def _on_clicked(self, ijk, navigate_only: bool) -> None:
        self.set_cursor_voxel(ijk)
        if navigate_only or (self.pick_root_box.isChecked() or self.adding) and self._locked():
            return
        if self.adding:
            self._set_adding(False)
            self.doc.add_inlet(self.grid.voxel_to_world_mm(ijk))
            self.status.emit(
                f"Added {inlet_called(self.doc.selected_inlet.name)}: rename it in the inlet table "
                "(Edit > Undo takes it back)"
            )
        elif self.pick_root_box.isChecked():
            self.doc.push_root(self.grid.voxel_to_world_mm(ijk))
            self._say_moved()

    def _say_moved(self) -> None:
        """The status bar names what a click or a drop moved (Edit > Undo takes it back)."""
        inlet = self.doc.selected_inlet
        if inlet is not None:
            where = ", ".join(f"{v:.1f}" for v in inlet.xyz_mm)
            self.status.emit(f"Moved {inlet_called(inlet.name)} to ({where}) mm (Edit > Undo)")

    def _on_inlet_dragged(self, k: int, ijk) -> None:
        if not self.inlets_locked:
            self.doc.drag_inlet(k, self.grid.voxel_to_world_mm(ijk))

    def _on_inlet_dropped(self, k: int, ijk) -> None:
        if not self._locked():
            self.doc.drop_inlet(k, self.grid.voxel_to_world_mm(ijk))
            self._say_moved()

    # --- adding and deleting inlets ---
    def arm_add(self) -> None:
        """The next click in a slice view (not Shift+click) adds an inlet there."""
        if self.doc.tissue is None:
            self.status.emit("Add inlet: open a tissue or the demo first (File menu)")
            return
        if self._locked():
            return
        self._set_adding(True)
        self.status.emit(ADD_HINT)

    def cancel_add(self) -> None:
        if self.adding:
            self._set_adding(False)
            self.status.emit("Add inlet cancelled")

    def _set_adding(self, on: bool) -> None:
        self.adding = bool(on)
        for v in self.views.values():
            if on:
                v.setCursor(Qt.CursorShape.CrossCursor)
            else:
                v.unsetCursor()
        self._show_root_status()

    def delete_selected(self) -> None:
        """Delete the selected inlet (one undo step)."""
        k = self.doc.selected
        if k is None:
            self.status.emit("No inlet to delete")
            return
        if self._locked():
            return
        name = self.doc.inlets[k].name
        self.doc.delete_inlet(k)
        self.status.emit(f"Deleted inlet {name} (Edit > Undo brings it back)")

    def _on_hovered(self, ijk) -> None:
        """The pointer is over ``ijk``, or (None) has left the image."""
        if ijk is None:
            self.readout.setText(READOUT_HINT)
        else:
            self._show_readout(ijk)

    def _show_readout(self, ijk) -> None:
        g, t = self.grid, self.doc.tissue
        if g is None:
            return
        idx = np.clip(np.floor(np.asarray(ijk) + 0.5).astype(int), 0, np.asarray(g.shape) - 1)
        x, y, z = g.voxel_to_world_mm(ijk)
        tv = np.clip(
            np.floor(t.world_mm_to_voxel((x, y, z)) + 0.5).astype(int), 0, np.asarray(t.shape) - 1
        )
        lab = int(t.labels[tuple(tv)])
        text = (
            f"tissue voxel ({tv[0]}, {tv[1]}, {tv[2]})\nworld ({x:.1f}, {y:.1f}, {z:.1f}) mm\n"
            f"{_LABEL_NAMES.get(lab, f'label {lab}')}"
        )
        if self.doc.angiogram is not None:
            text += f"\nangiogram {float(self.doc.angiogram.data[tuple(idx)]):.4g}"
        self.readout.setText(text)

    # --- view state (sessions) ---
    def view_state(self) -> dict:
        cur = self.cursor_world_mm
        return {
            "cursor_mm": None if cur is None else [float(v) for v in cur],
            "background": self.background_box.currentText(),
            "overlay_opacity": self.opacity_slider.value() / 100.0,
            "window": [float(self.window[0]), float(self.window[1])],
            "window_preset": self.window_preset,
            "pick_root": self.pick_root_box.isChecked(),
            "tree_on_slices": self.tree_box.isChecked(),
        }

    def restore_view_state(self, state: dict) -> None:
        if state.get("background") in BACKGROUNDS:
            self.background_box.setCurrentText(state["background"])
        if "overlay_opacity" in state:
            self.opacity_slider.setValue(round(float(state["overlay_opacity"]) * 100))
        if "pick_root" in state:
            self.pick_root_box.setChecked(bool(state["pick_root"]))
        if "tree_on_slices" in state:
            self.tree_box.setChecked(bool(state["tree_on_slices"]))
        if state.get("window"):
            key = state.get("window_preset")
            self._set_window(*state["window"], key if key in WINDOW_PRESETS else None)
        if state.get("cursor_mm") is not None:
            self.set_cursor_world(state["cursor_mm"])
