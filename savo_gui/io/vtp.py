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

__all__ = ["write_vtp", "segment_polylines", "read_vtp", "VTPError"]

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


class VTPError(ValueError):
    """The file is not a tree of polylines this reader understands; the message says why."""


_NP_TYPES = {
    "Float32": "<f4",
    "Float64": "<f8",
    "Int8": "<i1",
    "UInt8": "<u1",
    "Int16": "<i2",
    "UInt16": "<u2",
    "Int32": "<i4",
    "UInt32": "<u4",
    "Int64": "<i8",
    "UInt64": "<u8",
}


def _decode_block(raw: bytes, header: str, compressed: bool, path) -> bytes:
    """One binary array's bytes (VTK's layout: a header of sizes, then the data)."""
    import zlib

    h = np.dtype("<u8" if header == "UInt64" else "<u4")
    if not compressed:
        n = int(np.frombuffer(raw[: h.itemsize], h)[0])
        return raw[h.itemsize : h.itemsize + n]
    nblocks = int(np.frombuffer(raw[: h.itemsize], h)[0])
    sizes = np.frombuffer(raw[: h.itemsize * (3 + nblocks)], h)[3:]
    pos = h.itemsize * (3 + nblocks)
    out = []
    for s in sizes:
        out.append(zlib.decompress(raw[pos : pos + int(s)]))
        pos += int(s)
    return b"".join(out)


def _inline_bytes(text: str, header: str, compressed: bool) -> bytes:
    """An inline binary array's header and data, decoded. VTK encodes the header and the data
    as two base64 strings one after the other (this module's writer as one): a padding "="
    before the end tells them apart."""
    import base64

    body = text.rstrip("=")
    if "=" not in body:
        return base64.b64decode(text)
    hb = 8 if header == "UInt64" else 4
    first = base64.b64decode(text[: 4 * -(-3 * hb // 3)])  # the first three sizes
    n_head = hb * (3 + int.from_bytes(first[:hb], "little")) if compressed else hb
    k = 4 * -(-n_head // 3)  # base64 characters of the header
    return base64.b64decode(text[:k])[:n_head] + base64.b64decode(text[k:])


def read_vtp(path: str | os.PathLike, root_mm=None, name: str | None = None):
    """A tree of polylines from a VTK XML PolyData file (centrelines from another tool, or
    this module's own files), as a :class:`~savo_gui.model.tree.VascularTree`.

    Polyline points at the same position (to 1e-9 mm) are one node; consecutive points of a
    line are joined. The root is the node nearest ``root_mm`` (mm) when given, else the end
    point (one neighbour) with the largest point radius (``radius_mm``, ``Radius`` or
    ``radius``), else the first point of the first line. Radii come from that point array
    (0 without one). ASCII, inline binary and appended (raw or base64) arrays are read, zlib
    compressed or not. A graph with a loop or in several pieces raises :class:`VTPError`.
    """
    import xml.etree.ElementTree as ET

    from savo_gui.model.tree import VascularTree

    path = Path(path)
    try:
        text = path.read_bytes()
    except OSError as e:
        raise VTPError(f"{path}: cannot read it ({e.strerror or e})") from e
    # appended raw data is not XML: cut it off before parsing
    app = text.find(b"<AppendedData")
    appended = b""
    if app >= 0:
        start = text.index(b"_", text.index(b">", app)) + 1  # the data begin after "_"
        appended = text[start : text.rfind(b"</AppendedData>")]  # sizes come from headers
        text = text[:app] + b"</VTKFile>"
    try:
        root = ET.fromstring(text)
    except ET.ParseError as e:
        raise VTPError(f"{path}: not a VTK XML file ({e})") from e
    if root.get("type") != "PolyData":
        raise VTPError(f"{path}: a VTK {root.get('type')} file, not PolyData")
    header = root.get("header_type", "UInt32")
    compressed = root.get("compressor") is not None
    app_enc = None
    for el in root.iter("AppendedData"):
        app_enc = el.get("encoding")
    if app >= 0:
        m = text[app:].split(b">")[0]
        app_enc = "base64" if b'encoding="base64"' in m else "raw"

    def array(el) -> np.ndarray:
        dt = np.dtype(_NP_TYPES[el.get("type")])
        fmt = el.get("format", "ascii")
        if fmt == "ascii":
            return np.array((el.text or "").split(), dtype=dt)
        if fmt == "binary":
            raw = _inline_bytes("".join((el.text or "").split()), header, compressed)
            return np.frombuffer(_decode_block(raw, header, compressed, path), dt)
        if fmt == "appended":
            off = int(el.get("offset", "0"))
            if app_enc == "base64":
                raise VTPError(f"{path}: base64 appended data is not supported; save it raw")
            return np.frombuffer(_decode_block(appended[off:], header, compressed, path), dt)
        raise VTPError(f"{path}: unknown array format {fmt!r}")

    piece = next(root.iter("Piece"), None)
    if piece is None:
        raise VTPError(f"{path}: no Piece")
    pts_el = piece.find("Points/DataArray")
    lines = piece.find("Lines")
    if pts_el is None or lines is None:
        raise VTPError(f"{path}: no points or no lines (a tree is written as polylines)")
    pts = array(pts_el).astype(np.float64).reshape(-1, 3)
    named = {el.get("Name"): el for el in lines.iter("DataArray")}
    conn = array(named["connectivity"]).astype(np.int64)
    offs = array(named["offsets"]).astype(np.int64)
    rad_pt = np.zeros(len(pts))
    pdata = piece.find("PointData")
    if pdata is not None:
        for el in pdata.iter("DataArray"):
            if el.get("Name") in ("radius_mm", "Radius", "radius"):
                rad_pt = array(el).astype(np.float64).reshape(len(pts), -1)[:, 0]
                break
    # one node per distinct position
    key = np.round(pts, 9)
    uniq, node_of = np.unique(key, axis=0, return_inverse=True)
    node_of = node_of.reshape(-1)
    n = len(uniq)
    rad = np.zeros(n)
    np.maximum.at(rad, node_of, rad_pt)
    starts = np.concatenate(([0], offs[:-1]))
    edges = set()
    for a, b in zip(starts, offs):
        ids = node_of[conn[a:b]]
        for u, v in zip(ids[:-1], ids[1:]):
            if u != v:
                edges.add((min(u, v), max(u, v)))
    adj: list[list[int]] = [[] for _ in range(n)]
    for u, v in edges:
        adj[u].append(v)
        adj[v].append(u)
    if root_mm is not None:
        r = int(np.argmin(np.linalg.norm(uniq - np.asarray(root_mm, float), axis=1)))
    else:
        ends = [v for v in range(n) if len(adj[v]) == 1]
        r = max(ends, key=lambda v: rad[v]) if ends and rad.max() > 0 else int(node_of[conn[0]])
    parent = np.full(n, -2, np.int64)
    parent[r] = -1
    stack = [r]
    while stack:
        u = stack.pop()
        for v in adj[u]:
            if parent[v] == -2:
                parent[v] = u
                stack.append(v)
    if np.any(parent == -2):
        raise VTPError(f"{path}: the lines are not one connected tree")
    if len(edges) != n - 1:
        raise VTPError(f"{path}: the lines hold a loop ({len(edges)} joins of {n} points)")
    tree = VascularTree(uniq, parent, rad, name=name or path.stem)
    tree.meta["source"] = str(path)
    return tree
