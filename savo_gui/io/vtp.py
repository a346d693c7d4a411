"""Write a tree's segments as VTK XML PolyData (.vtp) for ParaView.

The file is written directly (VTK's XML format is documented and simple), so this module needs
no VTK. Each segment is one polyline cell running along its chain of points, with its own copy
of the points so that point data can be constant per segment (ParaView's Tube filter, "Vary
Radius: By Absolute Scalar" on ``radius_mm``, then draws each vessel at its radius).

Cell data: ``segment``, ``parent_segment``, ``radius_mm``, ``length_mm``,
``flow_ml_per_min``, ``n_terminals`` plus whatever per-segment arrays are passed (the CLI
passes ``strahler``, ``mddso``, ``territory``); a float array that is entirely NaN (the flow of
an SWC tree) is left out. Point data: ``radius_mm``. Arrays are
base64-encoded little-endian binary (``format="binary"``, UInt64 headers) or ASCII.

A forest (one :class:`Segments` per inlet, with the inlets' names) is one file: segments are
numbered across the trees (``parent_segment`` too), the cell and point array ``inlet`` gives
each segment's inlet index (0..K-1, the order of the names) and the field data
``inlet_names`` the names (a VTK string array; ``territory_names`` likewise when given), so
ParaView can threshold or colour by inlet.

Format: https://docs.vtk.org/en/latest/design_documents/VTKFileFormats.html
"""

from __future__ import annotations

import base64
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from savo_gui.model.tree import Segments

from ..core.atomic import atomic_write_text

__all__ = ["write_vtp", "segment_polylines"]

_VTK_TYPES = {
    np.dtype("<f8"): "Float64",
    np.dtype("<f4"): "Float32",
    np.dtype("<i8"): "Int64",
    np.dtype("<i4"): "Int32",
    np.dtype("uint8"): "UInt8",
}


def segment_polylines(segs: Segments) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Points (p, 3) in mm, and VTK ``connectivity`` and ``offsets`` of one polyline per
    segment (start node, chain points, end node; points duplicated per segment)."""
    chains = [segs.chain_nodes(s) for s in range(segs.n)]
    nodes = np.concatenate(chains)
    offsets = np.cumsum([c.size for c in chains]).astype(np.int64)
    return segs.tree.xyz_mm[nodes], np.arange(nodes.size, dtype=np.int64), offsets


def _array_xml(name: str | None, arr: np.ndarray, ncomp: int, binary: bool) -> str:
    arr = np.ascontiguousarray(arr)
    if arr.dtype == bool:
        arr = arr.astype(np.uint8)
    elif np.issubdtype(arr.dtype, np.integer):
        arr = arr.astype("<i8")
    else:
        arr = arr.astype("<f8")
    vtype = _VTK_TYPES[arr.dtype]
    nm = f" Name={quoteattr(name)}" if name else ""
    fmt = "binary" if binary else "ascii"
    head = f'<DataArray type="{vtype}"{nm} NumberOfComponents="{ncomp}" format="{fmt}">'
    if binary:
        raw = arr.tobytes()
        body = base64.b64encode(np.uint64(len(raw)).tobytes() + raw).decode("ascii")
    elif arr.dtype.kind == "f":
        body = " ".join(repr(float(v)) for v in arr.ravel())
    else:
        body = " ".join(str(int(v)) for v in arr.ravel())
    return f"{head}{body}</DataArray>"


def _string_array_xml(name: str, values: Sequence[str]) -> str:
    """A VTK string array (ASCII: each string's UTF-8 bytes as numbers, each ended by 0)."""
    codes = []
    for v in values:
        codes += list(str(v).encode("utf-8")) + [0]
    return (
        f'<DataArray type="String" Name={quoteattr(name)} NumberOfTuples="{len(values)}" '
        f'format="ascii">{" ".join(str(c) for c in codes)}</DataArray>'
    )


def _join(segs_list: Sequence[Segments]):
    """Points, connectivity and offsets of several trees' segments, and per segment its tree
    index, its parent numbered across the trees, radius, length, flow, terminals."""
    pts, conn, offs, tree_of, cols = [], [], [], [], {k: [] for k in _BASE}
    n_pts = n_seg = 0
    for k, segs in enumerate(segs_list):
        p, c, o = segment_polylines(segs)
        pts.append(p)
        conn.append(c + n_pts)
        offs.append(o + n_pts)
        tree_of.append(np.full(segs.n, k, dtype=np.int64))
        base = _base_cells(segs)
        base["segment"] = base["segment"] + n_seg
        base["parent_segment"] = np.where(segs.parent < 0, -1, segs.parent + n_seg)
        for name in _BASE:
            cols[name].append(base[name])
        n_pts += p.shape[0]
        n_seg += segs.n
    joined = {k: np.concatenate(v) for k, v in cols.items()}
    return (
        np.vstack(pts),
        np.concatenate(conn),
        np.concatenate(offs),
        np.concatenate(tree_of),
        joined,
    )


_BASE = ("segment", "parent_segment", "radius_mm", "length_mm", "flow_ml_per_min", "n_terminals")


def _base_cells(segs: Segments) -> dict[str, np.ndarray]:
    return {
        "segment": np.arange(segs.n),
        "parent_segment": segs.parent,
        "radius_mm": segs.radius_mm,
        "length_mm": segs.length_mm,
        "flow_ml_per_min": segs.flow_ml_per_min,
        "n_terminals": segs.n_terminals,
    }


def write_vtp(
    path: str | os.PathLike,
    segs: Segments | Sequence[Segments],
    cell_data: Mapping[str, np.ndarray] | None = None,
    *,
    binary: bool = True,
    mirror_plane_x_mm: float | None = None,
    inlet_names: Sequence[str] | None = None,
    territory_names: Sequence[str] | None = None,
) -> Path:
    """Write ``segs`` as a .vtp file of polylines with per-segment arrays.

    Parameters
    ----------
    path : path-like
        Output ``.vtp`` file.
    segs : Segments or sequence of Segments
        The segments of the tree, or of each tree of a forest (then ``inlet_names`` names
        them, one per tree).
    cell_data : mapping of name -> (m,) array, optional
        Extra per-segment arrays (e.g. ``strahler``, ``mddso``, ``territory``); for a forest
        over all segments, tree after tree.
    binary : bool
        Base64 binary (default) or ASCII arrays.
    mirror_plane_x_mm : float, optional
        Also write the tree reflected about x = this value (the paper's symmetrised
        pictures); a cell array ``mirrored`` (0/1) tells the copies apart and ``territory``
        labels t > 0 of the copy become t + k (k the largest label).
    inlet_names : sequence of str, optional
        The inlets of a forest's trees: adds the cell and point array ``inlet`` (index) and
        the field data ``inlet_names``.
    territory_names : sequence of str, optional
        Names of the ``territory`` labels 1..n, as field data ``territory_names``.
    """
    path = Path(path)
    forest = not isinstance(segs, Segments)
    if forest:
        segs_list = list(segs)
        if inlet_names is None or len(inlet_names) != len(segs_list):
            raise ValueError("a forest's VTP needs one inlet name per tree (inlet_names)")
        pts, conn, offs, tree_of, cells = _join(segs_list)
        cells["inlet"] = tree_of
    else:
        pts, conn, offs = segment_polylines(segs)
        cells = _base_cells(segs)
        if inlet_names is not None:
            if len(inlet_names) != 1:
                raise ValueError("one tree has one inlet name")
            cells["inlet"] = np.zeros(segs.n, dtype=np.int64)
    m = cells["segment"].shape[0]
    for k, v in (cell_data or {}).items():
        v = np.asarray(v)
        if v.shape[0] != m:
            raise ValueError(f"cell array {k!r} has {v.shape[0]} values, the tree {m} segments")
        cells[k] = v
    # an array that is entirely unknown (flow of an SWC tree) says nothing: leave it out
    cells = {
        k: v
        for k, v in cells.items()
        if not (np.issubdtype(v.dtype, np.floating) and v.size and np.all(np.isnan(v)))
    }
    if not binary:
        for k, v in cells.items():
            if np.issubdtype(v.dtype, np.floating) and np.any(np.isnan(v)):
                raise ValueError(
                    f"cell array {k!r} holds NaN, which VTK's ASCII reader cannot parse; "
                    "write binary instead"
                )
    npts_seg = np.diff(np.concatenate(([0], offs)))
    point_radius = np.repeat(cells["radius_mm"], npts_seg)
    if mirror_plane_x_mm is not None:
        mp = pts.copy()
        mp[:, 0] = 2.0 * mirror_plane_x_mm - mp[:, 0]
        n0 = pts.shape[0]
        pts = np.vstack([pts, mp])
        conn = np.concatenate([conn, conn + n0])
        offs = np.concatenate([offs, offs + n0])
        point_radius = np.concatenate([point_radius, point_radius])
        mirrored = {}
        for k, v in cells.items():
            if k == "territory":
                kmax = int(np.max(v)) if v.size else 0
                mirrored[k] = np.concatenate([v, np.where(v > 0, v + kmax, v)])
            else:
                mirrored[k] = np.concatenate([v, v])
        mirrored["mirrored"] = np.repeat(np.array([0, 1]), m)
        cells = mirrored
    n_lines = offs.size
    points = [_array_xml("radius_mm", point_radius, 1, binary)]
    if "inlet" in cells:
        npts_cell = np.diff(np.concatenate(([0], offs)))
        points.append(_array_xml("inlet", np.repeat(cells["inlet"], npts_cell), 1, binary))
    field = []
    if inlet_names is not None:
        field.append(_string_array_xml("inlet_names", list(inlet_names)))
    if territory_names is not None:
        field.append(_string_array_xml("territory_names", list(territory_names)))
    field_xml = ["<FieldData>", *field, "</FieldData>"] if field else []
    parts = [
        '<?xml version="1.0"?>',
        '<VTKFile type="PolyData" version="1.0" byte_order="LittleEndian" header_type="UInt64">',
        "<PolyData>",
        *field_xml,
        f'<Piece NumberOfPoints="{pts.shape[0]}" NumberOfVerts="0" '
        f'NumberOfLines="{n_lines}" NumberOfStrips="0" NumberOfPolys="0">',
        '<PointData Scalars="radius_mm">',
        *points,
        "</PointData>",
        '<CellData Scalars="radius_mm">',
        *(_array_xml(k, v, 1, binary) for k, v in cells.items()),
        "</CellData>",
        "<Points>",
        _array_xml("Points", pts.ravel(), 3, binary),
        "</Points>",
        "<Lines>",
        _array_xml("connectivity", conn, 1, binary),
        _array_xml("offsets", offs, 1, binary),
        "</Lines>",
        "</Piece>",
        "</PolyData>",
        "</VTKFile>",
    ]
    atomic_write_text(path, "\n".join(parts) + "\n")
    return path
