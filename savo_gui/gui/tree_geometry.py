"""Render geometry for trees and tissue, built with VTK filters and never touching a plotter.

These functions run in the anneal worker thread (VTK's filters release the GIL), so the GUI
thread only swaps finished meshes into its actors. Each tree segment (parent -> node) becomes
its own two-point line, so a segment's tube has one radius and one colour; the point arrays
``territory``, ``inlet``, ``log_radius`` and ``order`` let the view recolour without
rebuilding. A forest (:class:`~savo_gui.model.forest.Forest`, one tree per inlet) is drawn as
one mesh of all its trees (:func:`drawable`), each segment carrying its tree's inlet index, and
the mesh's field data ``n_inlets`` says how many inlets it holds.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pyvista as pv
from vtkmodules.vtkFiltersCore import vtkTubeFilter

from savo_gui.model.forest import Forest

__all__ = [
    "segment_lines",
    "tube_mesh",
    "tree_mesh",
    "drawable",
    "tree_fill_mm2",
    "detail_masks",
    "live_detail",
    "max_live_level",
    "tissue_surface",
    "mirror_plane_x",
    "three_vessel_tree",
]


def segment_lines(
    pos_mm: np.ndarray,
    parent: np.ndarray,
    radius_mm: np.ndarray,
    node_arrays: dict[str, np.ndarray] | None = None,
) -> pv.PolyData:
    """One two-point line per segment (every node with a parent), point data per segment.

    Parameters
    ----------
    pos_mm : (N, 3) float
        Node positions, world mm.
    parent : (N,) int
        Parent index, -1 for the inlet.
    radius_mm : (N,) float
        Radius of the segment ending at each node, mm.
    node_arrays : dict of (N,) arrays, optional
        Per-node values (of the segment ending at the node) copied onto both points.
    """
    parent = np.asarray(parent)
    kids = np.flatnonzero(parent >= 0)
    m = kids.size
    pts = np.empty((2 * m, 3), dtype=np.float64)
    pts[0::2] = pos_mm[parent[kids]]
    pts[1::2] = pos_mm[kids]
    lines = np.empty((m, 3), dtype=np.int64)
    lines[:, 0] = 2
    lines[:, 1] = np.arange(0, 2 * m, 2)
    lines[:, 2] = lines[:, 1] + 1
    poly = pv.PolyData(pts, lines=lines.ravel())
    poly.point_data["radius_mm"] = np.repeat(np.asarray(radius_mm, dtype=np.float64)[kids], 2)
    for name, values in (node_arrays or {}).items():
        poly.point_data[name] = np.repeat(np.asarray(values, dtype=np.float64)[kids], 2)
    return poly


def tube_mesh(lines: pv.PolyData, radius_scale: float = 1.0, n_sides: int = 8) -> pv.PolyData:
    """Tubes around ``lines`` with radius ``radius_mm * radius_scale`` (point data kept)."""
    lines.point_data["tube_radius"] = lines.point_data["radius_mm"] * float(radius_scale)
    lines.point_data.active_scalars_name = "tube_radius"
    tf = vtkTubeFilter()
    tf.SetInputData(lines)
    tf.SetNumberOfSides(int(n_sides))
    tf.SetVaryRadiusToVaryRadiusByAbsoluteScalar()
    tf.CappingOff()
    tf.SetGenerateTCoordsToOff()
    tf.Update()
    return pv.wrap(tf.GetOutput())


def drawable(tree):
    """What :func:`tree_mesh` draws of ``tree``: a model tree as it is; a forest as one tree
    of all its trees' nodes (its trees one after another, parents renumbered) with ``inlet``,
    each node's inlet index."""
    if not isinstance(tree, Forest):
        return tree
    offsets = np.cumsum([0] + [t.n_nodes for t in tree.trees])
    parent = np.concatenate(
        [np.where(t.parent < 0, -1, t.parent + off) for t, off in zip(tree.trees, offsets)]
    )
    return SimpleNamespace(
        parent=parent,
        xyz_mm=np.concatenate([t.xyz_mm for t in tree.trees]),
        radius_mm=np.concatenate([t.radius_mm for t in tree.trees]),
        n_terminals=np.concatenate([t.n_terminals for t in tree.trees]),
        inlet=np.concatenate([np.full(t.n_nodes, k) for k, t in enumerate(tree.trees)]),
        n_inlets=tree.n_inlets,
        names=tree.names,
    )


def tree_mesh(
    tree,
    territory: np.ndarray | None = None,
    order: np.ndarray | None = None,
    radius_scale: float = 1.0,
    n_sides: int = 8,
    lines_up_to: int = 0,
    hide_up_to: int = 0,
) -> pv.PolyData:
    """Tube mesh of a tree (the model tree, :class:`~savo_gui.model.tree.VascularTree`, or a
    :class:`~savo_gui.model.forest.Forest`: :func:`drawable`) with colour arrays.

    ``territory`` (per node, 0 for the trunk) and ``order`` (per node) come from the analysis
    layer; missing ones are filled with 0 so the mesh always carries every array. ``inlet``
    is each node's inlet index (0 for a single tree).

    Level of detail, for the live view (pictures use the defaults, every segment a tube):
    segments feeding at most ``hide_up_to`` terminals are left out, those feeding at most
    ``lines_up_to`` are drawn as lines instead of tubes (one polydata holds both). Most of a
    tree's segments are its thinnest, a pixel or two wide on screen, and most of the
    triangles and pixels drawn are theirs.
    """
    tree = drawable(tree)
    n = len(tree.parent)
    arrays = {
        "territory": np.zeros(n) if territory is None else territory,
        "inlet": getattr(tree, "inlet", np.zeros(n)),
        "order": np.zeros(n) if order is None else order,
        "log_radius": np.log10(np.maximum(np.asarray(tree.radius_mm, dtype=float), 1e-6)),
    }
    mesh = _tree_mesh(tree, arrays, radius_scale, n_sides, lines_up_to, hide_up_to)
    mesh.field_data["n_inlets"] = np.array([getattr(tree, "n_inlets", 1)], dtype=np.int64)
    # the inlets' names: a named artery keeps its colour whatever its place (forest.inlet_colour)
    mesh.field_data["inlet_names"] = np.array(list(getattr(tree, "names", ("root",))))
    return mesh


def _tree_mesh(tree, arrays, radius_scale, n_sides, lines_up_to, hide_up_to) -> pv.PolyData:
    parent = np.asarray(tree.parent)
    nterm = np.asarray(tree.n_terminals)
    if lines_up_to <= 0 and hide_up_to <= 0:
        lines = segment_lines(tree.xyz_mm, parent, tree.radius_mm, arrays)
        return tube_mesh(lines, radius_scale=radius_scale, n_sides=n_sides)
    as_tube, as_line = detail_masks(nterm, lines_up_to, hide_up_to)
    tubes = tube_mesh(
        segment_lines(tree.xyz_mm, np.where(as_tube, parent, -1), tree.radius_mm, arrays),
        radius_scale=radius_scale,
        n_sides=n_sides,
    )
    hair = segment_lines(tree.xyz_mm, np.where(as_line, parent, -1), tree.radius_mm, arrays)
    if hair.n_cells == 0:
        return tubes
    if tubes.n_cells == 0:
        return hair
    for name in tubes.point_data.keys():
        if name not in hair.point_data:
            tubes.point_data.remove(name)
    return tubes.merge(hair, merge_points=False)


def detail_masks(n_terminals, lines_up_to: int, hide_up_to: int):
    """(drawn as a tube, drawn as a line) per node for a level of detail: the segments feeding
    at most ``hide_up_to`` terminals are left out, those feeding at most ``lines_up_to`` are
    lines (both 0: every segment a tube)."""
    nterm = np.asarray(n_terminals)
    as_tube = nterm > max(lines_up_to, hide_up_to)
    return as_tube, ~as_tube & (nterm > hide_up_to)


#: the width (mm) a vessel drawn as a line counts for in :func:`tree_fill_mm2`: about a pixel
#: of a hemisphere filling the view
LINE_WIDTH_MM = 0.25


def tree_fill_mm2(
    tree, radius_scale: float = 1.0, lines_up_to: int = 0, hide_up_to: int = 0
) -> float:
    """The area (mm^2) the tree's mesh at this level of detail covers when seen side-on: the
    sum of each tube's 2 r L and each line's width times L, hidden vessels left out.

    A 3-D render of a tree is paid per pixel drawn (a software rasteriser is fill-bound: a
    random tree of long wide tubes took 1.1 s to draw, an annealed one of as many triangles
    0.12 s), so the window predicts a mesh's render time from this ratio to the last one's.
    """
    tree = drawable(tree)
    parent = np.asarray(tree.parent)
    nterm = np.asarray(tree.n_terminals)
    xyz = np.asarray(tree.xyz_mm, dtype=float)
    seg = parent >= 0
    length = np.zeros(len(parent))
    length[seg] = np.linalg.norm(xyz[seg] - xyz[parent[seg]], axis=1)
    r = np.asarray(tree.radius_mm, dtype=float) * float(radius_scale)
    tube, line = detail_masks(nterm, lines_up_to, hide_up_to)
    tubes = np.sum((2.0 * r * length)[seg & tube])
    return float(tubes + LINE_WIDTH_MM * np.sum(length[seg & line]))


def max_live_level(n_end: int) -> int:
    """The highest live detail level for a tree of ``n_end`` terminals: one that still draws
    the vessels feeding more than n_end / 32 terminals (some 60 of them), those feeding more
    than n_end / 2 as tubes and the others as lines (a random tree's long wide tubes are what
    costs most to draw)."""
    return max(0, int(np.floor(np.log2(max(n_end, 64) / 64))) + 2)


def live_detail(level: int) -> tuple[int, int]:
    """(lines_up_to, hide_up_to) of live detail ``level`` (0 = every vessel drawn, thin ones
    as lines; each level up doubles both thresholds)."""
    level = max(0, int(level))
    return 8 * 2**level, (0 if level == 0 else 2 ** (level - 1))


def tissue_surface(
    tissue, smooth_iterations: int = 30, max_triangles: int | None = None
) -> pv.PolyData:
    """The tissue's outer surface in world mm: the 0.5 contour of the mask, lightly smoothed
    and, with ``max_triangles``, decimated to about that many triangles."""
    mask = np.pad(tissue.mask.astype(np.float32), 1)
    img = pv.ImageData(dimensions=mask.shape, spacing=(1.0, 1.0, 1.0), origin=(-1.0, -1.0, -1.0))
    img.point_data["mask"] = mask.ravel(order="F")
    surf = img.contour([0.5], scalars="mask").triangulate()
    if max_triangles and surf.n_cells > max_triangles:
        surf = surf.decimate(1.0 - max_triangles / surf.n_cells)
    if smooth_iterations:
        surf = surf.smooth_taubin(n_iter=smooth_iterations, pass_band=0.1)
    surf.points = tissue.voxel_to_world_mm(np.asarray(surf.points, dtype=np.float64))
    return surf.compute_normals(auto_orient_normals=True)


def mirror_plane_x(tissue) -> float:
    """World x of the mid-sagittal plane a hemisphere is mirrored about.

    A single hemisphere's medial face is the box face (in world x) nearer x = 0, the scanner
    midline; for the analytic test hemisphere that is its flat cut at x = 0.
    """
    lo, hi = tissue.bounds_mm
    return float(lo[0] if abs(lo[0]) < abs(hi[0]) else hi[0])


def three_vessel_tree(centre_mm):
    """A trunk and two branches (5 mm each) at ``centre_mm``, one territory per vessel: a
    model-tree-like one for warming shaders and for tests."""
    from types import SimpleNamespace

    c = np.asarray(centre_mm, dtype=float)
    return SimpleNamespace(
        parent=np.array([-1, 0, 1, 1]),
        n_terminals=np.array([2, 2, 1, 1]),
        xyz_mm=c + np.array([[0.0, 0, 0], [5, 0, 0], [5, 5, 0], [5, 0, 5]]),
        radius_mm=np.array([1.0, 1.0, 0.5, 0.5]),
        territory=np.array([0, 1, 2, 3]),
    )
