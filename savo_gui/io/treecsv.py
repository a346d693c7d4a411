"""Read and write a ``tree.csv`` (see docs/run-directory.md): the one reader and writer.

Header ``node,parent,x_mm,y_mm,z_mm,radius_mm,flow_ml_per_min,n_terminals``; one row per node;
node 0 is the inlet with parent -1; radius and flow of a row belong to the segment
parent -> node (the inlet's row repeats the root segment's). Floats are written ``%.17g`` so
the engine's float64 values come back exactly; ``n_terminals`` is checked on reading.

Run directories (``io.rundir``), ``savo analyse``/``export``, the GUI and ensembles all use
these functions and get a :class:`~savo_gui.model.tree.VascularTree`; every problem with a
file's content (or with reading it) is a :class:`TreeCSVError`. The reader is tolerant of
what people do to CSV files by hand: rows in any order, blank lines, ``#`` comments, spaces
around fields and names, an empty flow (NaN), a header given as a ``#`` comment.
"""

from __future__ import annotations

import csv
import os
from pathlib import Path

import numpy as np

from savo_gui.core.atomic import atomic_write_text
from savo_gui.model.tree import TreeError, VascularTree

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


def _int(s: str) -> int:
    """An integer field; ``3.0`` (a spreadsheet's rewrite of ``3``) is read as 3."""
    try:
        return int(s)
    except ValueError:
        v = float(s)
        if not v.is_integer():
            raise ValueError(f"{s.strip()!r} is not a whole number") from None
        return int(v)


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
    """Write a :class:`VascularTree` as tree.csv (a run directory's, an export's).

    Rows are :meth:`VascularTree.node_table`: when the tree's ``ids`` are 0..n-1 with the root
    as 0 (a tree from the engine, where node = engine index, or one read from tree.csv) they
    are the node numbers and rows are written in that order, so the engine's files are
    exactly as before and reading and writing a file reproduces it byte for byte. Otherwise
    nodes are numbered in the tree's topological order. ``n_terminals`` comes from the
    topology. A full disk or an unwritable folder raises :class:`OSError`.
    """
    t = tree.node_table()
    return write_tree_csv_arrays(
        path,
        xyz_mm=t.xyz_mm,
        parent=t.parent,
        radius_mm=t.radius_mm,
        flow_ml_per_min=t.flow_ml_per_min,
        n_terminals=t.n_terminals,
    )


def read_tree_csv(
    path: str | os.PathLike, name: str | None = None, *, check_n_terminals: bool = True
) -> VascularTree:
    """Read a tree.csv into a :class:`VascularTree` (the one reader: run directories, analysis,
    the GUI, ensembles).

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

    Raises
    ------
    TreeCSVError
        For every problem: no file, an unreadable one, a wrong header, a malformed row, node
        numbers that are not 0..n-1, parents that do not make one tree rooted at node 0, an
        ``n_terminals`` column at odds with the topology.
    """
    path = Path(path)
    if path.is_dir():
        path = path / "tree.csv"
    label = name or (path.parent.name if path.name == "tree.csv" else path.stem)
    try:
        # utf-8-sig: a byte-order mark (spreadsheet programs write one) is not part of "node"
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError as e:
        raise TreeCSVError(f"{path}: no such file") from e
    except IsADirectoryError as e:
        raise TreeCSVError(f"{path}: a directory, not a tree.csv") from e
    except OSError as e:
        raise TreeCSVError(f"{path}: cannot read it ({e.strerror or e})") from e
    except UnicodeDecodeError as e:
        raise TreeCSVError(f"{path}: not a text file ({e.reason} at byte {e.start})") from e
    header = None
    rows = []
    for lineno, line in enumerate(text.splitlines(), start=1):
        body, hashed, _comment = line.partition("#")
        if header is None and hashed and not body.strip():
            # a header written as a comment ("# node,parent,...") still names the columns
            if tuple(h.strip() for h in _comment.split(",")) == TREE_CSV_COLUMNS:
                header = TREE_CSV_COLUMNS
            continue
        if not body.strip():
            continue  # blank lines and comment lines
        row = next(csv.reader([body]))
        if all(not c.strip() for c in row):
            continue
        if header is None:
            header = tuple(h.strip() for h in row)
            if header != TREE_CSV_COLUMNS:
                raise TreeCSVError(
                    f"{path}: header must be {','.join(TREE_CSV_COLUMNS)}, got {','.join(header)}"
                )
            continue
        if len(row) != len(TREE_CSV_COLUMNS):
            raise TreeCSVError(f"{path}:{lineno}: expected 8 fields, got {len(row)}")
        try:
            rows.append(
                (
                    _int(row[0]),
                    _int(row[1]),
                    float(row[2]),
                    float(row[3]),
                    float(row[4]),
                    float(row[5]),
                    float(row[6]) if row[6].strip() else float("nan"),
                    _int(row[7]),
                )
            )
        except ValueError as e:
            raise TreeCSVError(f"{path}:{lineno}: {e}") from e
    if header is None:
        raise TreeCSVError(f"{path}: empty file")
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
