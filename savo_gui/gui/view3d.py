"""The embedded 3-D view: translucent tissue surface, the tree as tubes, the inlets' markers
(a sphere each, in its inlet's colour; the selected one larger), the outlines of the three
slices the slice views show, and the anatomical directions (a cube in the corner, letters at
the edges).

The tree's mesh is built off the GUI thread (:mod:`.tree_geometry`);
:meth:`TreeView3D.set_tree_mesh` only shallow-copies it into the one polydata the actors
already show, so updates are in place and nothing accumulates. Colouring is chosen per actor
(mapper colour array and lookup table), so switching territory / radius / order, or mirroring
to the whole brain (a second actor with a reflection matrix), costs no geometry. A mesh of a
forest of several inlets (field data ``n_inlets`` > 1) is coloured by inlet in the territory
mode: each tree in its inlet's colour.
"""

from __future__ import annotations

import errno
import time

import numpy as np
import pyvista as pv
from matplotlib import colormaps
from PySide6.QtCore import QTimer, Signal
from PySide6.QtGui import QImage
from PySide6.QtWidgets import (
    QCheckBox,
    QComboBox,
    QDoubleSpinBox,
    QHBoxLayout,
    QLabel,
    QPushButton,
    QVBoxLayout,
    QWidget,
)
from vtkmodules.vtkCommonCore import vtkLookupTable
from vtkmodules.vtkCommonMath import vtkMatrix4x4
from vtkmodules.vtkRenderingAnnotation import vtkCornerAnnotation
from vtkmodules.vtkRenderingFreeType import vtkVectorText

from savo_gui.model.forest import ROOT_NAME, Inlet, inlet_colour

from .slicing import PLANE_COLOURS, direction_letter
from .threads import RenderGate
from .tree_colours import MIRROR_TERRITORY_RGB, TERRITORY_RGB, UNASSIGNED_RGB
from .tree_geometry import (
    live_detail,
    mirror_plane_x,
    three_vessel_tree,
    tissue_surface,
    tree_mesh,
)
from .vtk_widget import NativeInteractor

__all__ = [
    "TreeView3D",
    "TERRITORY_RGB",
    "MIRROR_TERRITORY_RGB",
    "CAMERA_VIEWS",
    "COLOUR_MODES",
    "next_live_level",
    "RENDER_BUDGET_MS",
]

#: "native": VTK draws into a native child window (:class:`.vtk_widget.NativeInteractor`);
#: "qopengl": pyvistaqt's QOpenGLWidget, whose window pays OpenGL composition on every repaint
VIEW_BACKENDS = ("native", "qopengl")
VIEW_BACKEND = "native"

#: a render waits (the event loop free meanwhile) up to this long for helper threads to finish
#: the unit of work they are in (:class:`.threads.RenderGate`)
GATE_WAIT_MS = 60.0

#: the live view aims to render within this (the event loop must not stall for 50 ms)
RENDER_BUDGET_MS = 25.0


def next_live_level(
    level: int, render_ms: float, budget_ms: float, max_level: int, memory: dict | None = None
) -> int:
    """Detail level for the next live mesh after the tree at ``level`` took ``render_ms`` to
    draw: up (less drawn) when over budget, down (more drawn) when well under it, but not back
    down to a level ``memory`` (level -> its last render time; the caller empties it now and
    then, as the tree changes) saw over budget, which would only oscillate."""
    if memory is not None:
        memory[level] = render_ms
    if render_ms > budget_ms:
        return min(level + 1, max_level)
    if render_ms < budget_ms / 4 and level > 0:
        if memory is not None and memory.get(level - 1, 0.0) > budget_ms:
            return level
        return level - 1
    return level


COLOUR_MODES = ("territory", "radius", "order")
#: name -> (direction from the focal point to the camera, view-up), RAS world axes
CAMERA_VIEWS = {
    "bottom": ((0.0, 0.0, -1.0), (0.0, 1.0, 0.0)),
    "side": ((-1.0, 0.0, 0.0), (0.0, 0.0, 1.0)),  # from the hemisphere's lateral side
    "top": ((0.0, 0.0, 1.0), (0.0, 1.0, 0.0)),
}
_BACKGROUND = (0.97, 0.97, 0.98)  # light, as the paper's POV-Ray figures
#: the translucent tissue surface is decimated to about this many triangles (render cost)
SURFACE_TRIANGLES = 12_000
#: the orientation cube's corner of the view (x0, y0, x1, y1 as fractions of the view)
MARKER_VIEWPORT = (0.0, 0.0, 0.17, 0.17)


#: the letter on each face of the orientation cube: (axis, sign of the face's outward normal)
#: -> letter, and the direction that is up on that face as read (world RAS: +x right, +y
#: anterior, +z superior; S and I upright with anterior up, as the Bottom and Top views show)
CUBE_FACES = {
    (0, +1): ("R", (0, 0, 1)),
    (0, -1): ("L", (0, 0, 1)),
    (1, +1): ("A", (0, 0, 1)),
    (1, -1): ("P", (0, 0, 1)),
    (2, +1): ("S", (0, 1, 0)),
    (2, -1): ("I", (0, 1, 0)),
}
_FACE_GREYS = (225, 205, 185)  # x, y, z faces: shades enough to see the cube's corners


def orientation_cube_mesh() -> pv.PolyData:
    """The orientation cube as one mesh: a unit cube with light grey faces and each face's
    letter (:data:`CUBE_FACES`) flat on it in dark grey, readable from outside. Cell arrays:
    "rgb" (colours) and "letter" (the letter's code point, 0 on the cube's faces).

    One mesh is one draw call: VTK's vtkAnnotatedCubeActor (a cube and six text actors, lit)
    added 3.6 ms of CPU to every render on llvmpipe, this 0.4 ms (docs/gui.md)."""
    parts, letters = [pv.Cube()], [0] * 6
    rgb = [(_FACE_GREYS[a],) * 3 for a in (0, 0, 1, 1, 2, 2)]  # pv.Cube's faces: -x +x -y ...
    for (axis, sign), (letter, up) in CUBE_FACES.items():
        text = vtkVectorText()
        text.SetText(letter)
        text.Update()
        glyph = pv.wrap(text.GetOutput()).triangulate()
        pts = glyph.points - (glyph.bounds[0] + glyph.bounds[1]) / 2 * np.array([1, 0, 0])
        pts[:, 1] -= (glyph.bounds[2] + glyph.bounds[3]) / 2
        pts *= 0.6 / max(glyph.bounds[3] - glyph.bounds[2], 1e-9)  # 0.6 of the face high
        n = np.zeros(3)
        n[axis] = sign
        u = np.asarray(up, dtype=float)
        x = np.cross(u, n)  # the text's left-to-right, seen from outside
        glyph.points = np.outer(pts[:, 0], x) + np.outer(pts[:, 1], u) + 0.505 * n
        parts.append(glyph)
        letters += [ord(letter)] * glyph.n_cells
        rgb += [(40, 40, 50)] * glyph.n_cells
    mesh = pv.merge(parts, merge_points=False)
    mesh.clear_data()
    mesh.cell_data["rgb"] = np.array(rgb, dtype=np.uint8)
    mesh.cell_data["letter"] = np.array(letters, dtype=np.int32)
    return mesh


def orientation_cube() -> pv.Actor:
    """:func:`orientation_cube_mesh` as an actor with flat colours (no lighting)."""
    mapper = pv.DataSetMapper(orientation_cube_mesh())
    mapper.SetScalarModeToUseCellFieldData()
    mapper.SelectColorArray("rgb")
    mapper.SetColorModeToDirectScalars()
    mapper.ScalarVisibilityOn()
    actor = pv.Actor(mapper=mapper)
    actor.prop.lighting = False
    return actor


#: vtkCornerAnnotation's slots for the left, right, upper and lower edges
_EDGE_SLOTS = {"left": 6, "right": 5, "top": 7, "bottom": 4}


def edge_letters(direction_of_projection, view_up) -> dict[str, str]:
    """The anatomical letters at the view's edges for a camera looking along
    ``direction_of_projection`` with ``view_up`` up (as the slice views' edge letters)."""
    dop = np.asarray(direction_of_projection, dtype=float)
    up = np.asarray(view_up, dtype=float)
    up = up - dop * np.dot(up, dop) / np.dot(dop, dop)  # the part of view-up on the screen
    right = np.cross(dop, up)
    return {
        "left": direction_letter(-right),
        "right": direction_letter(right),
        "top": direction_letter(up),
        "bottom": direction_letter(-up),
    }


def slice_outlines(outlines: dict) -> pv.PolyData:
    """One polydata of closed lines, one per slice ({view name: (4, 3) corners in mm}),
    coloured by :data:`~.slicing.PLANE_COLOURS` (cell array "rgb")."""
    names = list(outlines)
    points = np.concatenate([np.asarray(outlines[n], dtype=float) for n in names])
    lines = np.concatenate(
        [[5, 4 * i, 4 * i + 1, 4 * i + 2, 4 * i + 3, 4 * i] for i in range(len(names))]
    )
    mesh = pv.PolyData(points, lines=lines)
    mesh.cell_data["rgb"] = np.array([PLANE_COLOURS[n] for n in names], dtype=np.uint8)
    return mesh


def _inlet_lut(names) -> vtkLookupTable:
    """Inlet k (0..n-1) in its colour (``model.forest.inlet_colour``: a named artery's own)."""
    n = len(names)
    lut = vtkLookupTable()
    lut.SetNumberOfTableValues(n)
    lut.SetTableRange(-0.5, n - 0.5)
    for k, name in enumerate(names):
        lut.SetTableValue(k, *inlet_colour(k, name), 1.0)
    lut.Build()
    return lut


def _territory_lut(rgb: np.ndarray) -> vtkLookupTable:
    lut = vtkLookupTable()
    lut.SetNumberOfTableValues(1 + len(rgb))
    lut.SetTableRange(-0.5, len(rgb) + 0.5)
    lut.SetTableValue(0, *(UNASSIGNED_RGB / 255.0), 1.0)
    for i, c in enumerate(rgb):
        lut.SetTableValue(i + 1, *(c / 255.0), 1.0)
    lut.Build()
    return lut


def _cmap_lut(name: str, n: int = 256) -> vtkLookupTable:
    cm = colormaps[name]
    lut = vtkLookupTable()
    lut.SetNumberOfTableValues(n)
    for i in range(n):
        lut.SetTableValue(i, *cm(i / (n - 1))[:3], 1.0)
    lut.Build()
    return lut


def save_png(img: np.ndarray, path) -> None:
    """Write an (H, W, 3) uint8 image as PNG (Qt's writer); OSError if it cannot."""
    img = np.ascontiguousarray(img, dtype=np.uint8)
    h, w, _ = img.shape
    q = QImage(img.data, w, h, 3 * w, QImage.Format.Format_RGB888)
    if not q.save(str(path), "PNG"):
        raise OSError(errno.EACCES, "cannot write the PNG here", str(path))


def read_png(path) -> np.ndarray:
    """(H, W, 3) uint8 of a PNG file (for checking written screenshots)."""
    q = QImage(str(path)).convertToFormat(QImage.Format.Format_RGB888)
    a = np.frombuffer(q.constBits(), np.uint8).reshape(q.height(), q.bytesPerLine())
    return a[:, : 3 * q.width()].reshape(q.height(), q.width(), 3).copy()


class TreeView3D(QWidget):
    """The 3-D plotter (:data:`VIEW_BACKEND`) with a small toolbar; the GUI thread owns every
    VTK object here."""

    screenshotRequested = Signal()
    radiusScaleChanged = Signal(float)
    markerShownChanged = Signal(bool)
    slicesShownChanged = Signal(bool)

    def __init__(self, parent=None, gate: RenderGate | None = None):
        super().__init__(parent)
        #: helper threads (the live plots) keep their work out of this view's renders
        self.gate = gate if gate is not None else RenderGate()
        lay = QVBoxLayout(self)
        lay.setContentsMargins(0, 0, 0, 0)
        bar = QHBoxLayout()
        self.colour_box = QComboBox()
        self.colour_box.addItems(COLOUR_MODES)
        self.colour_box.setToolTip("Colour the tree by territory (k = 3), radius or Strahler order")
        self.colour_box.currentTextChanged.connect(self.set_colour_mode)
        bar.addWidget(QLabel("Colour"))
        bar.addWidget(self.colour_box)
        self.camera_buttons = {}
        for name in CAMERA_VIEWS:
            b = QPushButton(name.capitalize())
            b.setToolTip(f"The paper's {name} view")
            b.clicked.connect(getattr(self, f"view_{name}"))
            bar.addWidget(b)
            self.camera_buttons[name] = b
        self.mirror_box = QCheckBox("Mirror")
        self.mirror_box.setToolTip(
            "Mirror the hemisphere about the mid-sagittal plane (whole brain)"
        )
        self.mirror_box.toggled.connect(self.set_mirrored)
        bar.addWidget(self.mirror_box)
        self.radius_spin = QDoubleSpinBox()
        self.radius_spin.setRange(0.5, 10.0)
        self.radius_spin.setSingleStep(0.5)
        self.radius_spin.setValue(2.0)
        self.radius_spin.setSuffix(" x r")
        self.radius_spin.setToolTip("Tube radius scale (the paper's figures double the radius)")
        self.radius_spin.valueChanged.connect(self.radiusScaleChanged)
        bar.addWidget(self.radius_spin)
        # shown by the window in its status bar (the toolbar has no room to spare)
        self.detail_label = QLabel("")
        self.detail_label.setToolTip(
            "While annealing, the 3-D view leaves out the thinnest vessels when drawing them "
            "all would hold up the window; pause or stop for every vessel as a tube"
        )
        self.screenshot_button = QPushButton("Screenshot")
        self.screenshot_button.clicked.connect(self.screenshotRequested)
        bar.addWidget(self.screenshot_button)
        bar.addStretch(1)
        lay.addLayout(bar)
        # no MSAA (4x the fill cost on Mesa's llvmpipe) and no 5 Hz auto-render timer: the
        # view renders when something changed, at most once per event-loop pass
        # three lights, not pyvista's five-light kit: every light is paid per pixel drawn
        if VIEW_BACKEND == "qopengl":
            from pyvistaqt import QtInteractor

            self.plotter = QtInteractor(
                self, multi_samples=0, auto_update=False, lighting="three lights"
            )
        else:
            self.plotter = NativeInteractor(self, multi_samples=0, lighting="three lights")
            # an expose queues a render like any other change (one per pass, between the
            # plots' draws) instead of rendering inside the paint event
            self.plotter.on_paint = self.request_render
        self.plotter.set_background(_BACKGROUND)
        # plain alpha blending with back faces culled on the surface: order-independent
        # transparency costs extra full-screen passes, several times the render on llvmpipe
        self.plotter.renderer.SetUseOIT(False)
        lay.addWidget(self.plotter.interactor, 1)
        # drawn in a small renderer of its own in the corner, turning with the camera
        self.marker = self.plotter.add_orientation_widget(
            orientation_cube(), interactive=False, viewport=MARKER_VIEWPORT
        )
        # and the letters at the edges, as in the slice views (the paper's views look straight
        # at one face of the cube: it alone cannot say which way is up)
        self.edge_annotation = vtkCornerAnnotation()
        self.edge_annotation.SetMaximumFontSize(18)
        self.edge_annotation.SetMinimumFontSize(11)
        tp = self.edge_annotation.GetTextProperty()
        tp.SetColor(0.3, 0.3, 0.36)
        tp.SetBold(True)
        self.edge_annotation.SetPickable(False)
        self.plotter.renderer.AddViewProp(self.edge_annotation)
        self._edge_text: dict[str, str] = {}
        # before every render, the interactor's own (a mouse drag) included
        self.plotter.renderer.AddObserver("StartEvent", self._update_edge_letters)
        self._outlines: dict | None = None
        self._slices = pv.PolyData()
        self._slices_actor = None
        self.slices_shown = True
        self._surface_actor = None
        self._mirror_surface_actor = None
        self._tree = pv.PolyData()
        self._tree_actor = None
        self._mirror_tree_actor = None
        self._root_actor = None  # the selected inlet's sphere
        self._inlet_actors: list = []  # one sphere per inlet
        self._n_inlets = 1  # of the tree shown (its mesh's field data n_inlets)
        self._inlet_names: tuple = ("root",)  # and their names (their colours)
        self._mirror_matrix = vtkMatrix4x4()
        self._lateral_sign = -1.0
        self.colour_mode = "territory"
        self.mirrored = False
        self.n_updates = 0
        self.n_renders = 0
        self.last_render_ms = 0.0
        self.base_render_ms: float | None = None
        self._render_queued = False
        self._queued_at = 0.0
        self._closed = False
        self._on_drawn: list = []  # callbacks for the next render (see set_tree_mesh)

    # --- tissue, root ---
    def set_tissue(self, tissue) -> None:
        for a in (self._surface_actor, self._mirror_surface_actor):
            if a is not None:
                self.plotter.remove_actor(a, render=False)
        surf = tissue_surface(tissue, max_triangles=SURFACE_TRIANGLES)
        x0 = mirror_plane_x(tissue)
        # a left hemisphere (below the mid-plane in x) is seen from the left, -x
        centre_x = float(np.mean(tissue.voxel_to_world_mm(np.argwhere(tissue.mask))[:, 0]))
        self._lateral_sign = -1.0 if centre_x < x0 else 1.0
        m = np.eye(4)
        m[0, 0], m[0, 3] = -1.0, 2.0 * x0
        for i in range(4):
            for j in range(4):
                self._mirror_matrix.SetElement(i, j, m[i, j])
        # the surface carries its normals (tissue_surface); phong interpolation uses them
        kw = dict(color=(0.45, 0.47, 0.52), opacity=0.14, pickable=False, render=False)
        self._surface_actor = self.plotter.add_mesh(surf, name="tissue", **kw)
        self._mirror_surface_actor = self.plotter.add_mesh(surf, name="tissue_mirror", **kw)
        self._mirror_surface_actor.SetUserMatrix(self._mirror_matrix)
        for a in (self._surface_actor, self._mirror_surface_actor):
            a.GetProperty().BackfaceCullingOn()
            a.GetProperty().SetInterpolationToPhong()
        self._mirror_surface_actor.SetVisibility(self.mirrored)
        self.clear_tree()
        self.view_bottom()
        self._prewarm_centre = np.mean(np.asarray(tissue.bounds_mm, dtype=float), axis=0)
        QTimer.singleShot(0, self._prewarm)

    def _prewarm(self) -> None:
        """Draw a three-vessel tree once (a tube and lines, coloured as a live tree is) and take
        it away, so that OpenGL compiles the shaders a tree needs now, while nothing runs (on
        llvmpipe that is ~100 ms, which would otherwise stall the window as an anneal starts)."""
        if self._closed or self._tree_actor is not None or not self.isVisible():
            return
        tree = three_vessel_tree(self._prewarm_centre)
        counts = (self.n_updates, self.n_renders)
        self.set_tree_mesh(tree_mesh(tree, territory=tree.territory, lines_up_to=1))
        self._render_now()
        self.clear_tree()
        self._render_now()
        self.n_updates, self.n_renders = counts

    def set_root(self, root_mm) -> None:
        """One inlet at ``root_mm`` (None: none), as before inlets had names."""
        self.set_inlets(() if root_mm is None else (Inlet(ROOT_NAME, root_mm),), 0)

    def set_inlets(self, inlets, selected: int | None = None) -> None:
        """A sphere at each inlet (a sequence of Inlet): black for a single root, as before;
        each in its inlet's colour for several, the selected one larger."""
        for a in self._inlet_actors:
            self.plotter.remove_actor(a, render=False)
        self._inlet_actors, self._root_actor = [], None
        for k, inlet in enumerate(inlets):
            chosen = k == selected or len(inlets) == 1
            sphere = pv.Sphere(
                radius=2.0 if chosen else 1.5, center=tuple(float(v) for v in inlet.xyz_mm)
            )
            colour = "black" if len(inlets) == 1 else inlet_colour(k, inlet.name)
            actor = self.plotter.add_mesh(sphere, color=colour, name=f"inlet_{k}", render=False)
            self._inlet_actors.append(actor)
            if chosen:
                self._root_actor = actor
        self.request_render()

    # --- the slices and the orientation cube ---
    def set_slice_planes(self, outlines: dict | None) -> None:
        """Outline the slices shown ({view name: (4, 3) corners in world mm}; None: none).
        Renders only when they are shown (the slice views send only moves of a slice)."""
        self._outlines = outlines
        if self.slices_shown:
            self._show_outlines()

    def _show_outlines(self) -> None:
        if self._outlines is None:
            self._slices.shallow_copy(pv.PolyData())
        else:
            self._slices.shallow_copy(slice_outlines(self._outlines))
            if self._slices_actor is None:
                self._slices_actor = self.plotter.add_mesh(
                    self._slices,
                    scalars="rgb",
                    rgb=True,
                    line_width=2.0,
                    lighting=False,
                    pickable=False,
                    show_scalar_bar=False,
                    name="slices",
                    render=False,
                )
                # the camera frames the tissue and the tree, not the (larger) image box
                self._slices_actor.SetUseBounds(False)
        self._slices.Modified()
        self.request_render()

    def set_slices_shown(self, on: bool) -> None:
        """Show or hide the outlines of the slices (View > Slices in the 3-D view)."""
        self.slices_shown = bool(on)
        self.slicesShownChanged.emit(self.slices_shown)
        if self._slices_actor is not None:
            self._slices_actor.SetVisibility(self.slices_shown)
        if self.slices_shown:
            self._show_outlines()
        else:
            self.request_render()

    def set_marker_shown(self, on: bool) -> None:
        """Show or hide the orientation cube."""
        self.marker.SetEnabled(bool(on))
        self.edge_annotation.SetVisibility(bool(on))
        self.markerShownChanged.emit(bool(on))
        self.request_render()

    @property
    def marker_shown(self) -> bool:
        return bool(self.marker.GetEnabled())

    def _update_edge_letters(self, *_args) -> None:
        cam = self.plotter.renderer.GetActiveCamera()
        letters = edge_letters(cam.GetDirectionOfProjection(), cam.GetViewUp())
        if letters != self._edge_text:
            self._edge_text = letters
            for edge, letter in letters.items():
                self.edge_annotation.SetText(_EDGE_SLOTS[edge], letter)

    # --- the tree ---
    def clear_tree(self) -> None:
        for a in (self._tree_actor, self._mirror_tree_actor):
            if a is not None:
                self.plotter.remove_actor(a, render=False)
        self._tree = pv.PolyData()
        self._tree_actor = self._mirror_tree_actor = None
        self.request_render()

    def _add_tree_actors(self) -> None:
        # no smooth_shading: pyvista would put a normals filter between the polydata and the
        # mapper, rerun on every update; the tubes carry their own normals (TubeNormals)
        kw = dict(color="white", show_scalar_bar=False, render=False)
        self._tree_actor = self.plotter.add_mesh(self._tree, name="tree", **kw)
        self._mirror_tree_actor = self.plotter.add_mesh(self._tree, name="tree_mirror", **kw)
        for a in (self._tree_actor, self._mirror_tree_actor):
            a.GetProperty().SetInterpolationToPhong()
            a.GetProperty().SetSpecular(0.0)  # matte: the paper's figures; cheaper per pixel
            # the tubes' inner faces are never seen (only through an open end, a pixel or
            # two): not drawing them took 40 % off a random tree's render (docs/gui.md)
            a.GetProperty().BackfaceCullingOn()
        self._mirror_tree_actor.SetUserMatrix(self._mirror_matrix)
        self._apply_colours()

    def set_tree_mesh(self, mesh: pv.PolyData, on_drawn=None) -> None:
        """Show ``mesh`` (from :func:`~.tree_geometry.tree_mesh`) in place of the last tree;
        ``on_drawn()`` is called once it has been rendered (or the view closed)."""
        if on_drawn is not None:
            self._on_drawn.append(on_drawn)
        self._tree.shallow_copy(mesh)
        n = mesh.field_data["n_inlets"] if "n_inlets" in mesh.field_data else [1]
        names = (
            tuple(str(x) for x in mesh.field_data["inlet_names"])
            if "inlet_names" in mesh.field_data
            else tuple(f"inlet {k + 1}" for k in range(int(n[0])))
        )
        by_inlet = int(n[0]) != self._n_inlets or names != self._inlet_names
        self._n_inlets = int(n[0])
        self._inlet_names = names
        if self._tree_actor is None:
            self._add_tree_actors()
        elif by_inlet:  # a forest after a tree, or the other way: other colours
            self._apply_colours()
        else:
            self._apply_ranges()
        self._tree.Modified()
        self.n_updates += 1
        self.request_render()

    def set_colour_mode(self, mode: str) -> None:
        if mode not in COLOUR_MODES:
            raise ValueError(f"colour mode must be one of {COLOUR_MODES}, got {mode!r}")
        self.colour_mode = mode
        if self.colour_box.currentText() != mode:
            self.colour_box.setCurrentText(mode)
        self._apply_colours()
        self.request_render()

    @property
    def by_inlet(self) -> bool:
        """Whether the tree is coloured by inlet: the territory mode, for a forest of several
        inlets."""
        return self.colour_mode == "territory" and self._n_inlets > 1

    def _array_name(self) -> str:
        if self.by_inlet:
            return "inlet"
        return {"territory": "territory", "radius": "log_radius", "order": "order"}[
            self.colour_mode
        ]

    def _apply_colours(self) -> None:
        if self._tree_actor is None:
            return
        for actor, mirror in ((self._tree_actor, False), (self._mirror_tree_actor, True)):
            mapper = actor.GetMapper()
            mapper.SetScalarModeToUsePointFieldData()
            mapper.SelectColorArray(self._array_name())
            mapper.ScalarVisibilityOn()
            mapper.SetColorModeToMapScalars()
            mapper.SetInterpolateScalarsBeforeMapping(False)
            if self.by_inlet:
                lut = _inlet_lut(self._inlet_names)
            elif self.colour_mode == "territory":
                lut = _territory_lut(MIRROR_TERRITORY_RGB if mirror else TERRITORY_RGB)
            else:
                lut = _cmap_lut("viridis" if self.colour_mode == "radius" else "plasma")
            mapper.SetLookupTable(lut)
            mapper.SetUseLookupTableScalarRange(self.colour_mode == "territory")
            actor.SetVisibility(not mirror or self.mirrored)
        self._apply_ranges()

    def _apply_ranges(self) -> None:
        if self._tree_actor is None or self.colour_mode == "territory":
            return
        name = self._array_name()
        if self._tree.n_points and name in self._tree.point_data:
            a = self._tree.point_data[name]
            lo, hi = float(np.min(a)), float(np.max(a))
        else:
            lo, hi = 0.0, 1.0
        for actor in (self._tree_actor, self._mirror_tree_actor):
            actor.GetMapper().SetScalarRange(lo, max(hi, lo + 1e-9))

    def set_mirrored(self, on: bool) -> None:
        self.mirrored = bool(on)
        if self.mirror_box.isChecked() != self.mirrored:
            self.mirror_box.setChecked(self.mirrored)
        for a in (self._mirror_surface_actor, self._mirror_tree_actor):
            if a is not None:
                a.SetVisibility(self.mirrored)
        self.plotter.reset_camera(render=False)
        self.request_render()

    # --- camera ---
    def set_camera(self, name: str) -> None:
        """One of :data:`CAMERA_VIEWS`; "side" looks at the hemisphere's lateral face."""
        direction, up = CAMERA_VIEWS[name]
        if name == "side":
            direction = (self._lateral_sign, 0.0, 0.0)
        self.plotter.view_vector(direction, viewup=up, render=False)
        self.plotter.reset_camera(render=False)
        self.request_render()

    def view_bottom(self) -> None:
        self.set_camera("bottom")

    def view_side(self) -> None:
        self.set_camera("side")

    def view_top(self) -> None:
        self.set_camera("top")

    # --- pictures and state ---
    def screenshot(self, path=None) -> np.ndarray:
        """Render and return the view as (H, W, 3) uint8; also write a PNG when ``path``."""
        self._render_now()
        img = self.plotter.screenshot(filename=None, return_img=True)
        if path is not None:
            save_png(img, path)
        return img

    def world_to_pixel(self, xyz) -> tuple[float, float]:
        """(column, row) of world point ``xyz`` in :meth:`screenshot` images."""
        ren = self.plotter.renderer
        ren.SetWorldPoint(float(xyz[0]), float(xyz[1]), float(xyz[2]), 1.0)
        ren.WorldToDisplay()
        x, y, _ = ren.GetDisplayPoint()
        h = self.plotter.window_size[1]
        return float(x), float(h - 1 - y)

    def view_state(self) -> dict:
        cam = self.plotter.camera
        return {
            "colour_by": self.colour_mode,
            "mirrored": self.mirrored,
            "radius_scale": self.radius_spin.value(),
            "slice_planes": self.slices_shown,
            "orientation_marker": self.marker_shown,
            "camera": {
                "position": list(cam.position),
                "focal_point": list(cam.focal_point),
                "up": list(cam.up),
            },
        }

    def restore_view_state(self, state: dict) -> None:
        if state.get("colour_by") in COLOUR_MODES:
            self.set_colour_mode(state["colour_by"])
        if "mirrored" in state:
            self.set_mirrored(bool(state["mirrored"]))
        if "radius_scale" in state:
            self.radius_spin.setValue(float(state["radius_scale"]))
        if "slice_planes" in state:
            self.set_slices_shown(bool(state["slice_planes"]))
        if "orientation_marker" in state:
            self.set_marker_shown(bool(state["orientation_marker"]))
        cam = state.get("camera")
        if cam:
            self.plotter.camera.position = cam["position"]
            self.plotter.camera.focal_point = cam["focal_point"]
            self.plotter.camera.up = cam["up"]
            self.request_render()

    # --- rendering ---
    def request_render(self) -> None:
        """Render once the event loop is free (many changes in one pass: one render)."""
        if not self._render_queued and not self._closed:
            self._render_queued = True
            self._queued_at = time.perf_counter()
            QTimer.singleShot(0, self._render_when_free)

    def _render_when_free(self) -> None:
        """Render once no helper thread is mid-way through a unit of work (they start none
        while the gate is held), or after :data:`GATE_WAIT_MS`; the event loop runs between
        the checks, so waiting here is not a stall."""
        self.gate.hold()
        waited_ms = 1e3 * (time.perf_counter() - self._queued_at)
        if self.gate.busy and waited_ms < GATE_WAIT_MS and not self._closed:
            QTimer.singleShot(2, self._render_when_free)
            return
        try:
            self._render_now()
        finally:
            self.gate.release()

    def _render_now(self) -> None:
        self._render_queued = False
        try:
            self._render_scene()
        finally:
            self._fire_drawn()

    def _fire_drawn(self) -> None:
        drawn, self._on_drawn = self._on_drawn, []
        for fn in drawn:
            fn()

    def _render_scene(self) -> None:
        if not self._closed:
            t0 = time.perf_counter()
            self.plotter.render()
            self.last_render_ms = 1e3 * (time.perf_counter() - t0)
            self.n_renders += 1
            if self._tree_actor is None:  # what the scene costs without a tree
                b = self.base_render_ms
                self.base_render_ms = (
                    self.last_render_ms if b is None else (0.7 * b + 0.3 * self.last_render_ms)
                )

    @property
    def tree_render_ms(self) -> float:
        """The part of the last render's time spent on the tree (beyond the bare scene)."""
        return max(0.0, self.last_render_ms - (self.base_render_ms or 0.0))

    @property
    def tree_budget_ms(self) -> float:
        """What the tree may take of :data:`RENDER_BUDGET_MS` (at least 10 ms)."""
        return max(10.0, RENDER_BUDGET_MS - (self.base_render_ms or 0.0))

    def show_detail(self, level: int | None) -> None:
        """Say in the toolbar how much of the tree the live view draws."""
        if level is None:
            self.detail_label.setText("")
        elif level == 0:
            self.detail_label.setText("3-D live: all vessels")
        else:
            hide = live_detail(level)[1]
            self.detail_label.setText(f"3-D live: vessels feeding > {hide} terminals")

    def close_plotter(self) -> None:
        """Release the render window (call before the widget goes away)."""
        self._closed = True
        self._fire_drawn()
        self.plotter.close()
