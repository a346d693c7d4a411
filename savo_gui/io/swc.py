"""Read and write SWC trees (the BraVa format: ``id type x y z radius parent``, mm).

The reader is tolerant of the defects found in the real BraVa files and records every repair
in ``tree.meta["defects"]`` (one human-readable line each); see ``docs/analysis.md``:

* CRLF (and lone CR) line endings: lines are split on any of ``\\n``, ``\\r\\n``, ``\\r``.
* Blank lines (e.g. a trailing blank CR line) and ``#`` comment lines are skipped.
* A row with six columns (the parent column missing; the last line of CNG/BH0027): the point
  is taken to continue the previous row (parent = previous row's id), because SWC files list
  points depth-first and that is how the point's neighbour relates to it; the first row is
  taken as the root. Rows with fewer than six or more than seven columns are refused.
* Zero radii are kept as read (they are counted in the report; the segment radius leaves them
  out; the comparison discards trees that have any, as the paper does).
* Trifurcations and higher are kept (the analysis handles any number of children).
* Unbranched chains of points are kept as points; :class:`~savo_gui.model.tree.Segments`
  merges them into vessels.

Duplicate ids, a parent id that is not in the file, several roots or a cycle raise
:class:`SWCError` naming the file and line.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from savo_gui.model.tree import TreeError, VascularTree

from ..core.atomic import atomic_write_text

__all__ = ["read_swc", "write_swc", "SWCError"]


class SWCError(ValueError):
    """The file is not a readable SWC tree; the message names the file, line and problem."""


def read_swc(path: str | os.PathLike, name: str | None = None) -> VascularTree:
    """Read an SWC file into a :class:`VascularTree` (positions and radii in mm).

    Parameters
    ----------
    path : path-like
        The ``.swc`` file.
    name : str, optional
        Name of the tree (default: the file name without ``.swc``).

    Returns
    -------
    VascularTree
        ``ids`` holds the SWC ids, ``swc_type`` the type column, flow is unknown (NaN).
        ``meta`` holds ``source`` (the path), ``defects`` (repairs made, one line each) and
        ``n_zero_radius``.
    """
    path = Path(path)
    label = name or (path.name[:-4] if path.name.lower().endswith(".swc") else path.name)
    try:
        raw = path.read_bytes()
    except FileNotFoundError as e:
        raise SWCError(f"{path}: no such file") from e
    text = raw.decode("utf-8", errors="replace")
    defects: list[str] = []
    if "\r\n" in text:
        defects.append("CRLF line endings")
    lines = text.splitlines()
    ids, types, xyz, rad, par = [], [], [], [], []
    n_blank = 0
    for lineno, line in enumerate(lines, start=1):
        s = line.strip()
        if not s:
            n_blank += 1
            continue
        if s.startswith("#"):
            continue
        tok = s.split()
        if len(tok) not in (6, 7):
            raise SWCError(
                f"{path}:{lineno}: expected 7 columns 'id type x y z radius parent', got "
                f"{len(tok)}: {s[:80]!r}"
            )
        try:
            i = int(tok[0])
            t = int(float(tok[1]))
            x, y, z, r = (float(v) for v in tok[2:6])
            if len(tok) == 7:
                p = int(float(tok[6]))
            elif ids:
                p = ids[-1]
                defects.append(
                    f"line {lineno}: no parent column; taken as continuing the previous "
                    f"point (parent {p})"
                )
            else:
                p = -1
                defects.append(f"line {lineno}: no parent column on the first point; taken as root")
        except ValueError as e:
            raise SWCError(f"{path}:{lineno}: not a number in {s[:80]!r}") from e
        if not np.isfinite([x, y, z, r]).all():
            raise SWCError(f"{path}:{lineno}: non-finite coordinate or radius")
        if r < 0:
            raise SWCError(f"{path}:{lineno}: negative radius {r}")
        ids.append(i)
        types.append(t)
        xyz.append((x, y, z))
        rad.append(r)
        par.append(p)
    if n_blank:
        defects.append(f"{n_blank} blank line(s) skipped")
    if not ids:
        raise SWCError(f"{path}: no points")
    ids_a = np.asarray(ids, dtype=np.int64)
    par_a = np.asarray(par, dtype=np.int64)
    uniq, counts = np.unique(ids_a, return_counts=True)
    if np.any(counts > 1):
        raise SWCError(f"{path}: duplicate id(s) {uniq[counts > 1][:5].tolist()}")
    sorter = np.argsort(ids_a)
    is_root = par_a < 0
    pos = np.searchsorted(ids_a, par_a, sorter=sorter)
    pos = np.clip(pos, 0, ids_a.size - 1)
    found = ids_a[sorter[pos]] == par_a
    missing = ~is_root & ~found
    if np.any(missing):
        k = int(np.flatnonzero(missing)[0])
        raise SWCError(f"{path}: point {ids[k]} has parent {par[k]}, which is not in the file")
    parent_index = np.where(is_root, -1, sorter[pos])
    rad_a = np.asarray(rad)
    n_zero = int(np.count_nonzero(rad_a == 0))
    if n_zero:
        zero_ids = ids_a[rad_a == 0][:10].tolist()
        defects.append(f"{n_zero} zero radius point(s) kept as read (ids {zero_ids})")
    try:
        tree = VascularTree(
            np.asarray(xyz),
            parent_index,
            rad_a,
            None,
            ids=ids_a,
            swc_type=np.asarray(types),
            name=label,
            meta={"source": str(path), "format": "swc", "n_zero_radius": n_zero},
        )
    except TreeError as e:
        raise SWCError(f"{path}: {e}") from e
    multi = int(np.count_nonzero(tree.n_children >= 3))
    if multi:
        defects.append(f"{multi} point(s) with three or more children kept as multifurcations")
    tree.meta["defects"] = defects
    return tree


def write_swc(tree: VascularTree, path: str | os.PathLike, *, comment: str | None = None) -> Path:
    """Write ``tree`` as SWC: ids 1..n in topological order, parent -1 for the root.

    Each point's radius is its compartment radius (the root's own radius for the root),
    positions in mm, written with the shortest representation that reads back exactly.
    A ``#`` header names the source and units; flows are not part of SWC and are dropped.
    """
    path = Path(path)
    n = tree.n_nodes
    swc_id = np.arange(1, n + 1)
    swc_par = np.where(tree.parent < 0, -1, tree.parent + 1)
    head = [
        f"# SWC written by SAVO Studio from {tree.name}",
        "# columns: id type x_mm y_mm z_mm radius_mm parent (units mm)",
    ]
    if comment:
        head += [f"# {ln}" for ln in comment.splitlines()]
    rows = [
        f"{swc_id[i]} {int(tree.swc_type[i])} {float(x)!r} {float(y)!r} {float(z)!r} "
        f"{float(tree.radius_mm[i])!r} {swc_par[i]}"
        for i, (x, y, z) in enumerate(tree.xyz_mm)
    ]
    atomic_write_text(path, "\n".join(head + rows) + "\n")
    return path
