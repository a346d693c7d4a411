"""Read and write a run directory's ``tree.csv`` (see docs/run-directory.md).

Header ``node,parent,x_mm,y_mm,z_mm,radius_mm,flow_ml_per_min,n_terminals``; one row per node;
node 0 is the inlet with parent -1; radius and flow of a row belong to the segment
parent -> node (the inlet's row repeats the root segment's). Floats are written ``%.17g`` so
the engine's float64 values come back exactly; ``n_terminals`` is checked on reading.
"""

from __future__ import annotations

import csv
import os
from pathlib import Path

import numpy as np

from savo_gui.analysis.tree import TreeError, VascularTree
from savo_gui.core.atomic import atomic_write_text

__all__ = [
    "TREE_CSV_COLUMNS",
    "TreeCSVError",
    "read_tree_csv",
    "write_tree_csv",
    "write_tree_csv_arrays",
    "format_tree_csv_rows",
]

TREE_CSV_COLUMNS = (
    "node",
    "parent",
    "x_mm",
    "y_mm",
    "z_mm",
    "radius_mm",
    "flow_ml_per_min",
    "n_terminals",
)


class TreeCSVError(ValueError):
    """The file does not follow the tree.csv contract; the message says where and why."""


def _g(v: float) -> str:
    return "" if not np.isfinite(v) else f"{v:.17g}"


def format_tree_csv_rows(
    node: np.ndarray,
    parent: np.ndarray,
    xyz_mm: np.ndarray,
    radius_mm: np.ndarray,
    flow_ml_per_min: np.ndarray,
    n_terminals: np.ndarray,
) -> list[str]:
    """The lines of a tree.csv (header first, no line terminators), rows in the given order."""
    lines = [",".join(TREE_CSV_COLUMNS)]
    for k in range(len(node)):
        x, y, z = xyz_mm[k]
        lines.append(
            f"{int(node[k])},{int(parent[k])},{_g(x)},{_g(y)},{_g(z)},"
            f"{_g(radius_mm[k])},{_g(flow_ml_per_min[k])},{int(n_terminals[k])}"
        )
    return lines


def write_tree_csv_arrays(
    path: str | os.PathLike,
    *,
    xyz_mm: np.ndarray,
    parent: np.ndarray,
    radius_mm: np.ndarray,
    flow_ml_per_min: np.ndarray,
    n_terminals: np.ndarray,
) -> Path:
    """Write tree.csv from per-node arrays indexed by node number (node 0 = the inlet).

    This is the engine's entry point: arrays need not be in topological order. Positions
    and radii in mm, flow in ml/min (NaN is written as an empty field), all ``%.17g``.
    Written to a temporary file and renamed, so a reader never sees half a file.
    """
    path = Path(path)
    xyz = np.asarray(xyz_mm, dtype=np.float64)
    par = np.asarray(parent, dtype=np.int64)
    n = par.shape[0]
    if xyz.shape != (n, 3):
        raise TreeCSVError(f"xyz_mm must have shape ({n}, 3), got {xyz.shape}")
    if n == 0 or par[0] != -1:
        raise TreeCSVError("node 0 must be the inlet with parent -1")
    lines = format_tree_csv_rows(
        np.arange(n),
        par,
        xyz,
        np.asarray(radius_mm, dtype=np.float64),
        np.asarray(flow_ml_per_min, dtype=np.float64),
        np.asarray(n_terminals, dtype=np.int64),
    )
    return atomic_write_text(path, "\n".join(lines) + "\n")


def write_tree_csv(tree: VascularTree, path: str | os.PathLike) -> Path:
    """Write a :class:`VascularTree` as tree.csv.

    If the tree's ``ids`` are 0..n-1 with the root as 0 (a tree read from tree.csv), they are
    kept as node numbers and rows are written in node order, so reading and writing a file
    reproduces it byte for byte. Otherwise nodes are numbered in the tree's topological order.
    ``n_terminals`` is recomputed from the topology.
    """
    n = tree.n_nodes
    ids = tree.ids
    keep = ids[0] == 0 and np.array_equal(np.sort(ids), np.arange(n))
    num = ids if keep else np.arange(n)
    par_num = np.where(tree.parent < 0, -1, num[np.maximum(tree.parent, 0)])
    order = np.argsort(num)
    return write_tree_csv_arrays(
        path,
        xyz_mm=tree.xyz_mm[order],
        parent=par_num[order],
        radius_mm=tree.radius_mm[order],
        flow_ml_per_min=tree.flow_ml_per_min[order],
        n_terminals=tree.n_terminals[order],
    )


def read_tree_csv(
    path: str | os.PathLike, name: str | None = None, *, check_n_terminals: bool = True
) -> VascularTree:
    """Read a run directory's tree.csv into a :class:`VascularTree`.

    Parameters
    ----------
    path : path-like
        The ``tree.csv`` file (or a run directory holding one).
    name : str, optional
        Tree name (default: the run directory's name).
    check_n_terminals : bool
        Refuse a file whose ``n_terminals`` column disagrees with its topology.

    Returns
    -------
    VascularTree
        ``ids`` are the node numbers; ``meta["source"]`` the path; ``meta["defects"]`` notes
        departures from the contract that were tolerated (an inlet with more than one child).
    """
    path = Path(path)
    if path.is_dir():
        path = path / "tree.csv"
    label = name or (path.parent.name if path.name == "tree.csv" else path.stem)
    try:
        fh = open(path, newline="", encoding="utf-8")
    except FileNotFoundError as e:
        raise TreeCSVError(f"{path}: no such file") from e
    with fh:
        reader = csv.reader(fh)
        try:
            header = next(reader)
        except StopIteration as e:
            raise TreeCSVError(f"{path}: empty file") from e
        header = [h.strip() for h in header]
        if tuple(header) != TREE_CSV_COLUMNS:
            raise TreeCSVError(
                f"{path}: header must be {','.join(TREE_CSV_COLUMNS)}, got {','.join(header)}"
            )
        rows = []
        for lineno, row in enumerate(reader, start=2):
            if not row or all(not c.strip() for c in row):
                continue
            if len(row) != len(TREE_CSV_COLUMNS):
                raise TreeCSVError(f"{path}:{lineno}: expected 8 fields, got {len(row)}")
            try:
                rows.append(
                    (
                        int(row[0]),
                        int(row[1]),
                        float(row[2]),
                        float(row[3]),
                        float(row[4]),
                        float(row[5]),
                        float(row[6]) if row[6].strip() else float("nan"),
                        int(row[7]),
                    )
                )
            except ValueError as e:
                raise TreeCSVError(f"{path}:{lineno}: {e}") from e
    if not rows:
        raise TreeCSVError(f"{path}: no nodes")
    a = np.array([r[:2] for r in rows], dtype=np.int64)
    f = np.array([r[2:7] for r in rows], dtype=np.float64)
    nt = np.array([r[7] for r in rows], dtype=np.int64)
    node, par = a[:, 0], a[:, 1]
    n = node.size
    if not np.array_equal(np.sort(node), np.arange(n)):
        raise TreeCSVError(f"{path}: node numbers must be 0..{n - 1}, each once")
    order = np.argsort(node)
    node, par, f, nt = node[order], par[order], f[order], nt[order]
    if par[0] != -1:
        raise TreeCSVError(f"{path}: node 0 (the inlet) must have parent -1, has {par[0]}")
    badmask = (par >= n) | (par < -1)
    badmask[1:] |= par[1:] < 0
    if np.any(badmask):
        bad = int(np.flatnonzero(badmask)[0])
        raise TreeCSVError(f"{path}: node {bad} has parent {par[bad]}, not a node")
    try:
        tree = VascularTree(
            f[:, :3],
            par,
            f[:, 3],
            f[:, 4],
            ids=node,
            name=label,
            meta={"source": str(path), "format": "tree.csv"},
        )
    except TreeError as e:
        raise TreeCSVError(f"{path}: {e}") from e
    if check_n_terminals:
        want = np.empty(n, dtype=np.int64)
        want[tree.ids] = tree.n_terminals
        if not np.array_equal(want, nt):
            k = int(np.flatnonzero(want != nt)[0])
            raise TreeCSVError(
                f"{path}: node {k} says n_terminals {nt[k]} but {want[k]} terminals lie "
                "downstream of it"
            )
    if tree.n_children[0] != 1:
        tree.meta["defects"].append(
            f"the inlet has {int(tree.n_children[0])} children (the contract says one)"
        )
    return tree
