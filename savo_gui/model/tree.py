"""A general vascular tree (points joined by compartments) and its segments.

Two levels of description are used throughout the analysis:

* **Nodes and compartments.** A :class:`VascularTree` holds points (SWC samples or engine
  nodes) with positions in mm, one parent each (the root has none), and the radius and flow of
  the *compartment* that runs from the parent to the point (as in a run directory's
  ``tree.csv`` and in the SWC convention, where a sample's radius describes the piece of vessel
  that ends at it). The root's own radius is kept but belongs to no compartment.
* **Segments.** A vessel between two branch points, as the paper and BraVa mean it: maximal
  unbranched chains of compartments are merged (:class:`Segments`). A segment starts at the root
  or at a branch point (a node with two or more children) and ends at the next branch point or
  at a terminal. Its length is the length along the chain and its radius the mean (or median)
  of the chain's compartment radii, leaving out zero radii (see ``docs/analysis.md``).

Nodes are stored in topological order (every parent before its children, the root at index 0);
``ids`` keeps the numbering of the source (the engine's node numbers for a tree from
``Annealer.best_tree()``: 0 the inlet, 1..N_end-1 bifurcations, N_end..2N_end-1 terminals; the
``node`` column of a ``tree.csv``; SWC sample ids). :meth:`VascularTree.node_table` gives the
nodes back in that numbering, as ``tree.csv`` rows and the engine's cost code want them.

This is the bottom layer: it imports nothing of savo_gui, only numpy and the standard library.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import NamedTuple

import numpy as np

__all__ = [
    "VascularTree",
    "Segments",
    "NodeTable",
    "TreeError",
    "RADIUS_METHODS",
    "mirror_tree",
    "COINCIDENT_MM",
]

RADIUS_METHODS = ("mean", "median")

#: a segment no longer than this (mm) that ends at a branch point is no vessel: its two ends are
#: one branch point (a trifurcation written as two bifurcations, docs/analysis.md)
COINCIDENT_MM = 1e-6


class TreeError(ValueError):
    """The arrays do not describe one rooted tree; the message says what is wrong."""


def _as_float_array(a, n, name, *, fill=None, ndim=1):
    if a is None:
        return np.full(n, np.nan if fill is None else fill, dtype=np.float64)
    arr = np.asarray(a, dtype=np.float64)
    if arr.shape != (n,) and ndim == 1:
        raise TreeError(f"{name} must have shape ({n},), got {arr.shape}")
    return arr


class NodeTable(NamedTuple):
    """A tree's nodes as rows numbered 0..n-1 (the inlet 0), in that order.

    ``parent`` holds row numbers (-1 for the root), so the arrays are a tree in the
    numbering of the source (see :meth:`VascularTree.node_table`).
    """

    node: np.ndarray
    parent: np.ndarray
    xyz_mm: np.ndarray
    radius_mm: np.ndarray
    flow_ml_per_min: np.ndarray
    n_terminals: np.ndarray


@dataclass(eq=False)
class VascularTree:
    """A rooted tree of points joined by straight compartments.

    Parameters
    ----------
    xyz_mm : (n, 3) array
        Point positions in mm (world coordinates of the source).
    parent : (n,) int array
        Index (0..n-1, into these arrays) of each point's parent; -1 for the one root.
    radius_mm : (n,) array
        Radius of the compartment parent -> point in mm (the root's own radius for the root).
    flow_ml_per_min : (n,) array, optional
        Flow of the compartment parent -> point (NaN when unknown, as for SWC files).
    ids : (n,) int array, optional
        The source's numbering (SWC id, ``tree.csv`` node). Defaults to 0..n-1.
    swc_type : (n,) int array, optional
        SWC structure type (1 root, 3 others when unknown).
    name : str
        Where the tree came from.
    meta : dict
        Free-form provenance; readers put the defects they repaired under ``"defects"``.

    Notes
    -----
    The arrays are reordered on construction so that every parent precedes its children and
    the root is node 0; ``parent`` then holds indices into the reordered arrays. A forest (more
    than one root), a cycle, or a parent index out of range raises :class:`TreeError`.
    """

    xyz_mm: np.ndarray
    parent: np.ndarray
    radius_mm: np.ndarray
    flow_ml_per_min: np.ndarray | None = None
    ids: np.ndarray | None = None
    swc_type: np.ndarray | None = None
    name: str = "tree"
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        xyz = np.asarray(self.xyz_mm, dtype=np.float64)
        if xyz.ndim != 2 or xyz.shape[1] != 3:
            raise TreeError(f"{self.name}: xyz_mm must have shape (n, 3), got {xyz.shape}")
        n = xyz.shape[0]
        if n == 0:
            raise TreeError(f"{self.name}: a tree needs at least one point")
        if not np.all(np.isfinite(xyz)):
            raise TreeError(f"{self.name}: point coordinates must be finite")
        par = np.asarray(self.parent)
        if par.shape != (n,):
            raise TreeError(f"{self.name}: parent must have shape ({n},), got {par.shape}")
        par = par.astype(np.int64)
        rad = _as_float_array(self.radius_mm, n, "radius_mm")
        if not np.all(np.isfinite(rad)) or np.any(rad < 0):
            raise TreeError(f"{self.name}: radii must be finite and >= 0")
        flow = _as_float_array(self.flow_ml_per_min, n, "flow_ml_per_min")
        ids = np.arange(n, dtype=np.int64) if self.ids is None else np.asarray(self.ids)
        if ids.shape != (n,):
            raise TreeError(f"{self.name}: ids must have shape ({n},)")
        ids = ids.astype(np.int64)
        if self.swc_type is None:
            typ = np.full(n, 3, dtype=np.int64)
            typ[par == -1] = 1
        else:
            typ = np.asarray(self.swc_type).astype(np.int64)
            if typ.shape != (n,):
                raise TreeError(f"{self.name}: swc_type must have shape ({n},)")

        order = _topological_order(par, self.name)
        inv = np.empty(n, dtype=np.int64)
        inv[order] = np.arange(n)
        new_par = np.where(par[order] < 0, -1, inv[np.maximum(par[order], 0)])
        self.xyz_mm = np.ascontiguousarray(xyz[order])
        self.parent = new_par
        self.radius_mm = rad[order]
        self.flow_ml_per_min = flow[order]
        self.ids = ids[order]
        self.swc_type = typ[order]
        self.meta = dict(self.meta)
        self.meta.setdefault("defects", [])

    # --- structure ---
    @property
    def n_nodes(self) -> int:
        return int(self.parent.shape[0])

    @cached_property
    def n_children(self) -> np.ndarray:
        """Number of children of each node."""
        return np.bincount(self.parent[1:], minlength=self.n_nodes).astype(np.int64)

    @cached_property
    def _child_csr(self) -> tuple[np.ndarray, np.ndarray]:
        kids = np.argsort(self.parent[1:], kind="stable") + 1
        ptr = np.zeros(self.n_nodes + 1, dtype=np.int64)
        np.cumsum(self.n_children, out=ptr[1:])
        return ptr, kids

    def children(self, i: int) -> np.ndarray:
        """Indices of the children of node ``i`` (ascending)."""
        ptr, kids = self._child_csr
        return kids[ptr[i] : ptr[i + 1]]

    @property
    def is_terminal(self) -> np.ndarray:
        """Nodes without children (the root counts only in a one-point tree)."""
        t = self.n_children == 0
        if self.n_nodes > 1:
            t[0] = False
        return t

    @property
    def terminals(self) -> np.ndarray:
        return np.flatnonzero(self.is_terminal)

    @property
    def n_terminals_total(self) -> int:
        return int(np.count_nonzero(self.is_terminal))

    @cached_property
    def n_terminals(self) -> np.ndarray:
        """Terminals downstream of (and including) each node; N_end at the root."""
        cnt = self.is_terminal.astype(np.int64)
        for i in range(self.n_nodes - 1, 0, -1):
            cnt[self.parent[i]] += cnt[i]
        return cnt

    @cached_property
    def compartment_length_mm(self) -> np.ndarray:
        """|x_i - x_parent(i)| in mm; 0 for the root."""
        out = np.zeros(self.n_nodes)
        if self.n_nodes > 1:
            d = self.xyz_mm[1:] - self.xyz_mm[self.parent[1:]]
            out[1:] = np.sqrt((d * d).sum(axis=1))
        return out

    @property
    def has_flow(self) -> bool:
        return bool(self.n_nodes > 1 and np.all(np.isfinite(self.flow_ml_per_min[1:])))

    @property
    def n_zero_radius(self) -> int:
        """Points whose radius is exactly 0 (a defect of traced data)."""
        return int(np.count_nonzero(self.radius_mm == 0))

    @property
    def root_flow_ml_per_min(self) -> float:
        """Flow into the tree (the root compartment's), NaN when unknown."""
        if self.n_nodes < 2:
            return float("nan")
        first = self.children(0)
        return float(np.sum(self.flow_ml_per_min[first]))

    @property
    def ids_are_node_numbers(self) -> bool:
        """True when ``ids`` are 0..n-1, each once, with the root as 0 (an engine tree, a
        tree.csv)."""
        n = self.n_nodes
        return bool(self.ids[0] == 0 and np.array_equal(np.sort(self.ids), np.arange(n)))

    def node_table(self) -> NodeTable:
        """The nodes in the source's numbering: rows ordered by ``ids`` when those are node
        numbers (:attr:`ids_are_node_numbers`), else numbered in the tree's topological order.

        For a tree from the engine these are the engine's arrays (node 0 the inlet, then the
        bifurcations, then the terminals), which ``tree.csv`` and the cost code use.
        """
        n = self.n_nodes
        num = self.ids if self.ids_are_node_numbers else np.arange(n, dtype=np.int64)
        order = np.argsort(num, kind="stable")
        par_num = np.where(self.parent < 0, -1, num[np.maximum(self.parent, 0)])
        return NodeTable(
            node=num[order],
            parent=par_num[order],
            xyz_mm=self.xyz_mm[order],
            radius_mm=self.radius_mm[order],
            flow_ml_per_min=self.flow_ml_per_min[order],
            n_terminals=self.n_terminals[order],
        )

    def segments(self, radius: str = "mean") -> Segments:
        """The tree's segments (vessels between branch points), cached per radius method."""
        cache = self.__dict__.setdefault("_segments_cache", {})
        if radius not in cache:
            cache[radius] = Segments.from_tree(self, radius=radius)
        return cache[radius]

    # --- derived trees ---
    def subtree_mask(self, keep: np.ndarray) -> np.ndarray:
        """``keep`` closed upwards: a node survives only if it and all its ancestors are kept."""
        keep = np.asarray(keep, dtype=bool).copy()
        if keep.shape != (self.n_nodes,):
            raise TreeError(f"keep mask must have shape ({self.n_nodes},)")
        for i in range(1, self.n_nodes):
            if not keep[self.parent[i]]:
                keep[i] = False
        return keep

    def subset(self, keep: np.ndarray, name: str | None = None) -> VascularTree:
        """The tree of the kept nodes (a node whose parent is dropped is dropped too)."""
        keep = self.subtree_mask(keep)
        if not keep[0]:
            raise TreeError(f"{self.name}: the root cannot be dropped")
        idx = np.flatnonzero(keep)
        new = np.full(self.n_nodes, -1, dtype=np.int64)
        new[idx] = np.arange(idx.size)
        par = np.where(self.parent[idx] < 0, -1, new[np.maximum(self.parent[idx], 0)])
        return VascularTree(
            self.xyz_mm[idx],
            par,
            self.radius_mm[idx],
            self.flow_ml_per_min[idx],
            ids=self.ids[idx],
            swc_type=self.swc_type[idx],
            name=name or self.name,
            meta=dict(self.meta),
        )

    def with_radii(self, radius_mm: np.ndarray, name: str | None = None) -> VascularTree:
        return VascularTree(
            self.xyz_mm,
            self.parent,
            radius_mm,
            self.flow_ml_per_min,
            ids=self.ids,
            swc_type=self.swc_type,
            name=name or self.name,
            meta=dict(self.meta),
        )

    def summary(self) -> str:
        segs = self.segments()
        return (
            f"{self.name}: {self.n_nodes} points, {segs.n} segments, "
            f"{self.n_terminals_total} terminals, {int(np.count_nonzero(self.n_children >= 2))} "
            f"branch points ({int(np.count_nonzero(self.n_children >= 3))} with 3+ children), "
            f"{self.n_zero_radius} zero radii"
        )


def mirror_tree(tree: VascularTree, plane_x_mm: float = 0.0, axis: int = 0) -> VascularTree:
    """The tree reflected about the plane ``x[axis] = plane_x_mm`` (the mid-sagittal plane).

    The paper grows one hemisphere and shows both by reflecting the tree about the centre of
    the brain; in RAS world coordinates (MNI space) that plane is x = 0.
    """
    xyz = tree.xyz_mm.copy()
    xyz[:, axis] = 2.0 * plane_x_mm - xyz[:, axis]
    meta = dict(tree.meta, mirrored_about=(axis, float(plane_x_mm)))
    return VascularTree(
        xyz,
        tree.parent,
        tree.radius_mm,
        tree.flow_ml_per_min,
        ids=tree.ids,
        swc_type=tree.swc_type,
        name=f"{tree.name} (mirrored)",
        meta=meta,
    )


def _topological_order(parent: np.ndarray, name: str) -> np.ndarray:
    """Breadth-first order from the single root; raises TreeError if not one tree."""
    n = parent.shape[0]
    roots = np.flatnonzero(parent == -1)
    if roots.size != 1:
        raise TreeError(
            f"{name}: a tree has exactly one root (parent -1), found {roots.size}"
            + (f" at indices {roots[:5].tolist()}" if roots.size else "")
        )
    bad = (parent < -1) | (parent >= n)
    if np.any(bad):
        i = int(np.flatnonzero(bad)[0])
        raise TreeError(f"{name}: point {i} has parent {int(parent[i])}, not a point index")
    if np.any(parent == np.arange(n)):
        i = int(np.flatnonzero(parent == np.arange(n))[0])
        raise TreeError(f"{name}: point {i} is its own parent")
    if np.all(parent[1:] < np.arange(1, n)) and roots[0] == 0:
        # already topological (parent before child): keep the source's order
        return np.arange(n)
    nonroot = np.flatnonzero(parent >= 0)
    kids = nonroot[np.argsort(parent[nonroot], kind="stable")]
    ptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(parent[nonroot], minlength=n), out=ptr[1:])
    order = np.empty(n, dtype=np.int64)
    order[0] = roots[0]
    head, tail = 0, 1
    while head < tail:
        i = order[head]
        head += 1
        c = kids[ptr[i] : ptr[i + 1]]
        order[tail : tail + c.size] = c
        tail += c.size
    if tail != n:
        raise TreeError(
            f"{name}: {n - tail} point(s) are not connected to the root (a cycle in the "
            "parent links)"
        )
    return order


@dataclass(eq=False)
class Segments:
    """Segments of a tree: vessels between branch points (chains of compartments merged).

    Attributes
    ----------
    start_node, end_node : (m,) int
        Upstream node (root or branch point) and downstream node (branch point or terminal).
    parent : (m,) int
        Index of the parent segment; -1 for segments that start at the root.
    length_mm : (m,) float
        Length along the chain (sum of its compartment lengths).
    radius_mm : (m,) float
        Mean (or median) of the chain's non-zero compartment radii; 0 if all are zero.
    flow_ml_per_min : (m,) float
        Flow of the chain's last compartment (NaN if unknown).
    n_compartments : (m,) int
        Number of compartments merged into the segment.
    node_segment : (n,) int
        Segment holding each node's compartment (-1 for the root, and for the nodes of a
        contracted segment at the root).
    radius_method : str
        "mean" or "median".
    n_contracted : int
        Zero-length segments contracted (see below).

    Segments are in topological order: a parent segment precedes its children.

    **Coincident branch points.** A segment of length at most :data:`COINCIDENT_MM` that ends
    at a branch point joins two branch points at one place (an engine tree writes a
    trifurcation as two bifurcations with a zero-length vessel between them). It is contracted:
    it is no segment, its daughters become daughters of its parent vessel (or start at the
    root), and its nodes belong to that parent (``node_segment``). A zero-length terminal
    segment is kept (it carries a terminal).
    """

    tree: VascularTree
    start_node: np.ndarray
    end_node: np.ndarray
    parent: np.ndarray
    length_mm: np.ndarray
    radius_mm: np.ndarray
    flow_ml_per_min: np.ndarray
    n_compartments: np.ndarray
    node_segment: np.ndarray
    radius_method: str = "mean"
    n_contracted: int = 0

    @classmethod
    def from_tree(
        cls, tree: VascularTree, radius: str = "mean", coincident_mm: float = COINCIDENT_MM
    ) -> Segments:
        if radius not in RADIUS_METHODS:
            raise ValueError(f"radius must be one of {RADIUS_METHODS}, got {radius!r}")
        n = tree.n_nodes
        if n < 2:
            raise TreeError(f"{tree.name}: a tree with one point has no segments")
        par = tree.parent
        boundary = tree.n_children != 1
        boundary[0] = True
        # a compartment opens a new segment when its parent node is a boundary node
        opens = np.zeros(n, dtype=bool)
        opens[1:] = boundary[par[1:]]
        # head[i]: the first compartment of i's chain, by pointer jumping (log n rounds)
        head = np.arange(n)
        head[1:] = np.where(opens[1:], np.arange(1, n), par[1:])
        head[0] = 0
        while True:
            nxt = head[head]
            if np.array_equal(nxt, head):
                break
            head = nxt
        first = np.flatnonzero(opens)  # first compartment of each segment, topological
        seg_of_first = np.full(n, -1, dtype=np.int64)
        seg_of_first[first] = np.arange(first.size)
        node_segment = np.full(n, -1, dtype=np.int64)
        node_segment[1:] = seg_of_first[head[1:]]
        m = first.size
        start = par[first]
        # the end node is the segment's only boundary node among its compartments
        ends = np.flatnonzero(boundary[1:]) + 1
        end = np.empty(m, dtype=np.int64)
        end[node_segment[ends]] = ends
        seg_parent = np.where(start == 0, -1, node_segment[start])
        lens = np.bincount(node_segment[1:], weights=tree.compartment_length_mm[1:], minlength=m)
        ncomp = np.bincount(node_segment[1:], minlength=m).astype(np.int64)
        rad = _chain_radius(node_segment[1:], tree.radius_mm[1:], m, radius)
        flow = tree.flow_ml_per_min[end]
        is_end = np.zeros(m, dtype=bool)
        is_end[seg_parent[seg_parent >= 0]] = True
        gone = (lens <= coincident_mm) & is_end
        if np.any(gone):
            start, seg_parent, node_segment, keep = _contract(start, seg_parent, node_segment, gone)
            end, lens, rad, flow, ncomp = end[keep], lens[keep], rad[keep], flow[keep], ncomp[keep]
        return cls(
            tree=tree,
            start_node=start,
            end_node=end,
            parent=seg_parent,
            length_mm=lens,
            radius_mm=rad,
            flow_ml_per_min=flow,
            n_compartments=ncomp,
            node_segment=node_segment,
            radius_method=radius,
            n_contracted=int(np.count_nonzero(gone)),
        )

    # --- structure ---
    @property
    def n(self) -> int:
        return int(self.start_node.shape[0])

    @cached_property
    def n_children(self) -> np.ndarray:
        kids = self.parent[self.parent >= 0]
        return np.bincount(kids, minlength=self.n).astype(np.int64)

    @cached_property
    def _child_csr(self) -> tuple[np.ndarray, np.ndarray]:
        has = np.flatnonzero(self.parent >= 0)
        kids = has[np.argsort(self.parent[has], kind="stable")]
        ptr = np.zeros(self.n + 1, dtype=np.int64)
        np.cumsum(self.n_children, out=ptr[1:])
        return ptr, kids

    def children(self, s: int) -> np.ndarray:
        ptr, kids = self._child_csr
        return kids[ptr[s] : ptr[s + 1]]

    @property
    def is_terminal(self) -> np.ndarray:
        return self.n_children == 0

    @property
    def branching(self) -> np.ndarray:
        """Segments that end at a branch point (two or more daughter segments)."""
        return self.n_children >= 2

    @cached_property
    def height(self) -> np.ndarray:
        """Longest number of segments from each segment down to a terminal (terminals 0)."""
        h = np.zeros(self.n, dtype=np.int64)
        for s in range(self.n - 1, -1, -1):
            p = self.parent[s]
            if p >= 0 and h[p] < h[s] + 1:
                h[p] = h[s] + 1
        return h

    @property
    def start_mm(self) -> np.ndarray:
        return self.tree.xyz_mm[self.start_node]

    @property
    def end_mm(self) -> np.ndarray:
        return self.tree.xyz_mm[self.end_node]

    @property
    def n_terminals(self) -> np.ndarray:
        return self.tree.n_terminals[self.end_node]

    def chain_nodes(self, s: int) -> np.ndarray:
        """The nodes of segment ``s`` from its start node to its end node (inclusive)."""
        path = [int(self.end_node[s])]
        stop = int(self.start_node[s])
        while path[-1] != stop:
            path.append(int(self.tree.parent[path[-1]]))
        return np.asarray(path[::-1], dtype=np.int64)

    @property
    def has_zero_radius(self) -> bool:
        return bool(np.any(self.radius_mm == 0))


def _contract(start, parent, node_segment, gone):
    """Remove the segments ``gone`` (topological order): each child of a removed segment takes
    the nearest kept ancestor as parent (-1: none) and starts where the topmost removed one of
    the run above it starts. Returns start, parent, node_segment (renumbered) and the kept
    mask."""
    m = start.size
    up = np.arange(m)  # nearest kept segment at or above s (-1 if none)
    top_start = start.copy()  # start node of the run of removed segments ending at s
    for s in range(m):
        p = parent[s]
        if gone[s]:
            up[s] = -1 if p < 0 else up[p]
            if p >= 0 and gone[p]:
                top_start[s] = top_start[p]
    keep = ~gone
    new_id = np.full(m, -1, dtype=np.int64)
    new_id[keep] = np.arange(int(keep.sum()))
    new_parent = np.full(m, -1, dtype=np.int64)
    new_start = start.copy()
    for s in np.flatnonzero(keep):
        p = parent[s]
        if p >= 0:
            new_parent[s] = -1 if up[p] < 0 else new_id[up[p]]
            if gone[p]:
                new_start[s] = top_start[p]
    owner = np.where(up >= 0, new_id[np.maximum(up, 0)], -1)
    ns = np.where(node_segment >= 0, owner[np.maximum(node_segment, 0)], -1)
    return new_start[keep], new_parent[keep], ns, keep


def _chain_radius(seg: np.ndarray, r: np.ndarray, m: int, method: str) -> np.ndarray:
    """Mean or median of each segment's non-zero compartment radii (0 if all are zero)."""
    nz = r > 0
    out = np.zeros(m)
    if method == "mean":
        tot = np.bincount(seg[nz], weights=r[nz], minlength=m)
        cnt = np.bincount(seg[nz], minlength=m)
        np.divide(tot, cnt, out=out, where=cnt > 0)
        return out
    order = np.lexsort((r, seg))
    s_sorted, r_sorted, nz_sorted = seg[order], r[order], nz[order]
    s_nz, r_nz = s_sorted[nz_sorted], r_sorted[nz_sorted]
    if s_nz.size:
        bounds = np.flatnonzero(np.diff(s_nz)) + 1
        groups = np.split(r_nz, bounds)
        keys = s_nz[np.concatenate(([0], bounds))]
        out[keys] = [float(np.median(g)) for g in groups]
    return out
