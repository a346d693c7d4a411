"""Read and write a ``tree.csv`` (see docs/run-directory.md): the one reader and writer.

Header ``node,parent,x_mm,y_mm,z_mm,radius_mm,flow_ml_per_min,n_terminals`` and, for a forest
(several inlets, :class:`~savo_gui.model.forest.Forest`), a ninth column ``inlet``: the inlet's
name on every row. One row per node; the inlets are nodes 0..K-1 with parent -1 (one inlet:
node 0); radius and flow of a row belong to the segment parent -> node (an inlet's row repeats
its root segment's). Floats are written ``%.17g`` so the engine's float64 values come back
exactly; ``n_terminals`` (per tree) is checked on reading.

:func:`read_forest` reads any tree.csv as a forest (a file without the ``inlet`` column is one
inlet named ``"root"``); :func:`read_tree_csv` reads a one-inlet file (with or without the
column) as a tree and refuses a file of several inlets, naming :func:`read_forest`.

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
from savo_gui.model.forest import ROOT_NAME, Forest, Inlet, InletError
from savo_gui.model.tree import TreeError, VascularTree

__all__ = [
    "TREE_CSV_COLUMNS",
    "FOREST_CSV_COLUMNS",
    "TreeCSVError",
    "read_tree_csv",
    "read_forest",
    "write_tree_csv",
    "write_forest",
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
#: the header of a forest's tree.csv: the tree columns, then the inlet's name
FOREST_CSV_COLUMNS = (*TREE_CSV_COLUMNS, "inlet")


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
    inlet: list[str] | None = None,
) -> list[str]:
    """The lines of a tree.csv (header first, no line terminators), rows in the given order;
    ``inlet`` (a name per row) adds the forest's ``inlet`` column."""
    lines = [",".join(TREE_CSV_COLUMNS if inlet is None else FOREST_CSV_COLUMNS)]
    for k in range(len(node)):
        x, y, z = xyz_mm[k]
        line = (
            f"{int(node[k])},{int(parent[k])},{_g(x)},{_g(y)},{_g(z)},"
            f"{_g(radius_mm[k])},{_g(flow_ml_per_min[k])},{int(n_terminals[k])}"
        )
        lines.append(line if inlet is None else f"{line},{inlet[k]}")
    return lines


def write_tree_csv_arrays(
    path: str | os.PathLike,
    *,
    xyz_mm: np.ndarray,
    parent: np.ndarray,
    radius_mm: np.ndarray,
    flow_ml_per_min: np.ndarray,
    n_terminals: np.ndarray,
    inlet: np.ndarray | None = None,
    inlet_names=None,
) -> Path:
    """Write tree.csv from per-node arrays indexed by node number (node 0 = the inlet).

    This is the engine's entry point: arrays need not be in topological order. Positions
    and radii in mm, flow in ml/min (NaN is written as an empty field), all ``%.17g``.
    ``inlet`` (each node's inlet index) with ``inlet_names`` writes a forest: the inlets are
    nodes 0..K-1 (parent -1) and every row gets its inlet's name. Written to a temporary file
    and renamed, so a reader never sees half a file.
    """
    path = Path(path)
    xyz = np.asarray(xyz_mm, dtype=np.float64)
    par = np.asarray(parent, dtype=np.int64)
    n = par.shape[0]
    if xyz.shape != (n, 3):
        raise TreeCSVError(f"xyz_mm must have shape ({n}, 3), got {xyz.shape}")
    names = None
    if inlet is None:
        if n == 0 or par[0] != -1:
            raise TreeCSVError("node 0 must be the inlet with parent -1")
    else:
        names = [str(v) for v in inlet_names]
        k = len(names)
        idx = np.asarray(inlet, dtype=np.int64)
        if idx.shape != (n,) or np.any((idx < 0) | (idx >= k)):
            raise TreeCSVError(f"inlet must give each of the {n} nodes an index 0..{k - 1}")
        if not np.array_equal(np.flatnonzero(par == -1), np.arange(k)) or np.any(
            idx[:k] != np.arange(k)
        ):
            raise TreeCSVError(f"nodes 0..{k - 1} must be the {k} inlets, in order, parent -1")
        names = [names[i] for i in idx]
    lines = format_tree_csv_rows(
        np.arange(n),
        par,
        xyz,
        np.asarray(radius_mm, dtype=np.float64),
        np.asarray(flow_ml_per_min, dtype=np.float64),
        np.asarray(n_terminals, dtype=np.int64),
        names,
    )
    return atomic_write_text(path, "\n".join(lines) + "\n")


def write_tree_csv(tree: VascularTree | Forest, path: str | os.PathLike) -> Path:
    """Write a :class:`VascularTree` as tree.csv (a run directory's, an export's); a
    :class:`Forest` is written by :func:`write_forest`.

    Rows are :meth:`VascularTree.node_table`: when the tree's ``ids`` are 0..n-1 with the root
    as 0 (a tree from the engine, where node = engine index, or one read from tree.csv) they
    are the node numbers and rows are written in that order, so the engine's files are
    exactly as before and reading and writing a file reproduces it byte for byte. Otherwise
    nodes are numbered in the tree's topological order. ``n_terminals`` comes from the
    topology. A full disk or an unwritable folder raises :class:`OSError`.
    """
    if isinstance(tree, Forest):
        return write_forest(path, tree)
    t = tree.node_table()
    return write_tree_csv_arrays(
        path,
        xyz_mm=t.xyz_mm,
        parent=t.parent,
        radius_mm=t.radius_mm,
        flow_ml_per_min=t.flow_ml_per_min,
        n_terminals=t.n_terminals,
    )


def write_forest(path: str | os.PathLike, forest: Forest) -> Path:
    """Write a :class:`Forest` as tree.csv with the ``inlet`` column (even for one inlet).

    Rows are :meth:`Forest.node_table`: the engine's node numbers when the trees carry them
    (inlet k is node k), else inlets first and each tree's nodes in its topological order.
    ``n_terminals`` counts the terminals of the node's own tree. ``read_forest`` of the file
    gives the forest back, and writing that reproduces the file byte for byte.
    """
    t, inlet = forest.node_table()
    return write_tree_csv_arrays(
        path,
        xyz_mm=t.xyz_mm,
        parent=t.parent,
        radius_mm=t.radius_mm,
        flow_ml_per_min=t.flow_ml_per_min,
        n_terminals=t.n_terminals,
        inlet=inlet,
        inlet_names=forest.names,
    )


def _read_text(path: Path) -> str:
    try:
        # utf-8-sig: a byte-order mark (spreadsheet programs write one) is not part of "node"
        return path.read_text(encoding="utf-8-sig")
    except FileNotFoundError as e:
        raise TreeCSVError(f"{path}: no such file") from e
    except IsADirectoryError as e:
        raise TreeCSVError(f"{path}: a directory, not a tree.csv") from e
    except OSError as e:
        raise TreeCSVError(f"{path}: cannot read it ({e.strerror or e})") from e
    except UnicodeDecodeError as e:
        raise TreeCSVError(f"{path}: not a text file ({e.reason} at byte {e.start})") from e


def _parse(path: Path):
    """The rows of a tree.csv, sorted by node: ``(node, parent, floats (n, 5), n_terminals,
    inlet names or None)``, the node numbers checked to be 0..n-1."""
    text = _read_text(path)
    headers = (TREE_CSV_COLUMNS, FOREST_CSV_COLUMNS)
    header = None
    rows, names = [], []
    for lineno, line in enumerate(text.splitlines(), start=1):
        body, hashed, _comment = line.partition("#")
        if header is None and hashed and not body.strip():
            # a header written as a comment ("# node,parent,...") still names the columns
            cols = tuple(h.strip() for h in _comment.split(","))
            if cols in headers:
                header = cols
            continue
        if not body.strip():
            continue  # blank lines and comment lines
        row = next(csv.reader([body]))
        if all(not c.strip() for c in row):
            continue
        if header is None:
            header = tuple(h.strip() for h in row)
            if header not in headers:
                raise TreeCSVError(
                    f"{path}: header must be {','.join(TREE_CSV_COLUMNS)} (and, for several "
                    f"inlets, ,inlet), got {','.join(header)}"
                )
            continue
        if len(row) != len(header):
            raise TreeCSVError(f"{path}:{lineno}: expected {len(header)} fields, got {len(row)}")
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
        if len(header) == len(FOREST_CSV_COLUMNS):
            nm = row[8].strip()
            if not nm:
                raise TreeCSVError(f"{path}:{lineno}: the inlet column is empty")
            names.append(nm)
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
    inlet = [names[i] for i in order] if names else None
    return node[order], par[order], f[order], nt[order], inlet


def _check_parents(path: Path, par: np.ndarray, n_inlets: int) -> None:
    n = par.size
    if np.any(par[:n_inlets] != -1):
        k = int(np.flatnonzero(par[:n_inlets] != -1)[0])
        raise TreeCSVError(f"{path}: node {k} (an inlet) must have parent -1, has {par[k]}")
    badmask = (par >= n) | (par < -1)
    badmask[n_inlets:] |= par[n_inlets:] < 0
    if np.any(badmask):
        bad = int(np.flatnonzero(badmask)[0])
        if par[bad] == -1:
            raise TreeCSVError(
                f"{path}: node {bad} has parent -1 but the inlets are nodes 0..{n_inlets - 1}"
                " (an inlet's row must come first, numbered 0..K-1)"
            )
        raise TreeCSVError(f"{path}: node {bad} has parent {par[bad]}, not a node")


def _check_tree(path: Path, tree: VascularTree, nt: np.ndarray, check: bool, what: str) -> None:
    """Compare the file's n_terminals (indexed by node number) with the tree's topology and
    note an inlet with more than one child."""
    if check:
        want = tree.n_terminals
        have = nt[tree.ids]
        if not np.array_equal(want, have):
            i = int(np.flatnonzero(want != have)[0])
            raise TreeCSVError(
                f"{path}: node {int(tree.ids[i])} says n_terminals {have[i]} but {want[i]} "
                f"terminals lie downstream of it{what}"
            )
    if tree.n_children[0] != 1:
        tree.meta.setdefault("defects", []).append(
            f"the inlet{what} has {int(tree.n_children[0])} children (the contract says one)"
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
        departures from the contract that were tolerated (an inlet with more than one child);
        ``meta["inlet"]`` the inlet's name when the file has the ``inlet`` column.

    Raises
    ------
    TreeCSVError
        For every problem: no file, an unreadable one, a wrong header, a malformed row, node
        numbers that are not 0..n-1, parents that do not make one tree rooted at node 0, an
        ``n_terminals`` column at odds with the topology, and a file of several inlets (a
        forest: :func:`read_forest` reads it).
    """
    path, label = _where(path, name)
    node, par, f, nt, inlet = _parse(path)
    roots = np.flatnonzero(par == -1)
    if inlet is not None and roots.size > 1:
        names = ", ".join(inlet[int(r)] for r in roots)
        raise TreeCSVError(
            f"{path}: a forest of {roots.size} inlets ({names}), not one tree: read it with "
            "savo_gui.io.treecsv.read_forest (savo analyse and savo export do), or pick one "
            "inlet's tree from the forest"
        )
    _check_parents(path, par, 1)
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
    if inlet is not None:
        _check_inlet_column(path, [tree], inlet, [inlet[0]])
        tree.meta["inlet"] = inlet[0]
    _check_tree(path, tree, nt, check_n_terminals, "")
    return tree


def read_forest(
    path: str | os.PathLike,
    name: str | None = None,
    *,
    inlets=None,
    check_n_terminals: bool = True,
) -> Forest:
    """Read any tree.csv as a :class:`Forest` (one tree per inlet).

    Parameters
    ----------
    path : path-like
        The ``tree.csv`` file (or a run directory holding one).
    name : str, optional
        The forest's name (default: the run directory's name); tree k is named
        ``"<name> <inlet>"`` (one inlet: ``name``, as :func:`read_tree_csv`).
    inlets : sequence of Inlet, optional
        The run's inlets (``params.toml``): their names must be the file's, in order; their
        flow modes and flows are kept, the positions are the file's. Without them every inlet
        is ``"free"``.
    check_n_terminals : bool
        Refuse a file whose ``n_terminals`` column disagrees with a tree's topology.

    Returns
    -------
    Forest
        Inlets named by the ``inlet`` column (a file without it: one inlet named ``"root"``)
        at the positions of their rows; trees' ``ids`` are the node numbers, so
        :func:`write_forest` writes the file back byte for byte. ``meta`` as
        :func:`read_tree_csv` (``defects`` of every tree gathered in the forest's).

    Raises
    ------
    TreeCSVError
        As :func:`read_tree_csv`, plus: inlets that are not nodes 0..K-1, two inlets of one
        name, a row whose inlet is not the inlet its parents lead to, ``inlets`` that do not
        match the file's.
    """
    path, label = _where(path, name)
    node, par, f, nt, inlet = _parse(path)
    roots = np.flatnonzero(par == -1)
    k = 1 if inlet is None else max(int(roots.size), 1)
    if inlet is not None and not np.array_equal(roots, np.arange(k)):
        raise TreeCSVError(
            f"{path}: nodes {', '.join(str(int(r)) for r in roots[:8])} have parent -1, but "
            f"the inlets (parent -1) must be nodes 0..{k - 1}, one row per inlet first"
        )
    _check_parents(path, par, k)
    names = [ROOT_NAME] if inlet is None else [inlet[i] for i in range(k)]
    try:
        found = [Inlet(nm, f[i, :3]) for i, nm in enumerate(names)]
        if inlets is not None:
            given = tuple(inlets)
            if [i.name for i in given] != names:
                raise TreeCSVError(
                    f"{path}: the file's inlets are {', '.join(names)}, the run's "
                    f"{', '.join(i.name for i in given)}: they must be the same, in order"
                )
            found = [g.moved(x.xyz_mm) for g, x in zip(given, found)]
        forest = Forest.from_node_table(
            found,
            par,
            f[:, :3],
            f[:, 3],
            f[:, 4],
            node=node,
            name=label,
            meta={"source": str(path), "format": "tree.csv", "defects": []},
        )
    except (TreeError, InletError) as e:
        raise TreeCSVError(f"{path}: {e}") from e
    if inlet is not None:
        _check_inlet_column(path, forest.trees, inlet, names)
    if k == 1:
        forest.trees[0].name = label  # one inlet: the tree is named as read_tree_csv names it
    for t, inl in zip(forest.trees, forest.inlets):
        t.meta.update(source=str(path), format="tree.csv", inlet=inl.name)
        what = "" if k == 1 else f" (inlet {inl.name})"
        _check_tree(path, t, nt, check_n_terminals, what)
        forest.meta["defects"] += t.meta["defects"]
    return forest


def _where(path, name) -> tuple[Path, str]:
    path = Path(path)
    if path.is_dir():
        path = path / "tree.csv"
    return path, name or (path.parent.name if path.name == "tree.csv" else path.stem)


def _check_inlet_column(path: Path, trees, inlet: list[str], names: list[str]) -> None:
    """Every row names the inlet its parents lead to."""
    for t, nm in zip(trees, names):
        for i in t.ids:
            if inlet[int(i)] != nm:
                raise TreeCSVError(
                    f"{path}: node {int(i)} says inlet {inlet[int(i)]!r} but its parents lead "
                    f"to inlet {nm!r} (node {int(t.ids[0])})"
                )
