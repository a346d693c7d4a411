"""Warm starts: any tree as the engine's initial tree.

:func:`engine_tree` turns a :class:`~savo_gui.model.tree.VascularTree` (a tree.csv, an SWC or
a VTP from another tool: a CCO tree, a previous run) into the engine's
:class:`~savo_gui.core.state.TreeArrays` (positions in metres, engine order), keeping its
terminals (every leaf, its position, their count) and its topology, made binary where it is
not. The annealer starts from the result with ``Annealer(..., initial=arrays)``.

What is changed, and how (every change is counted in the :class:`WarmStartReport`):

* **Unbranched chains are collapsed.** A node with one child (a point along a vessel, as SWC
  and VTP centrelines have) is removed and its child joined to its parent by one straight
  segment; the engine's segments are straight, and a degree-2 node is no bifurcation. The
  root is the inlet whatever its number of children.
* **Multifurcations are split with zero-length segments.** A node with k > 2 children keeps its
  first child (in the source's numbering) and gets a new bifurcation at its own position
  holding the rest, repeated until every node has two: k - 2 new bifurcations, each at the
  position of the node it was split from. A zero-length segment adds nothing to the pumping
  terms (its C_w and C_v are its length times a per-length cost), so the binary tree has the
  multifurcation's pumping cost; the anneal is free to pull the new bifurcations apart.
* **A root with two or more children** gets a bifurcation at its own position below it (the
  engine's inlet has one child): one more zero-length segment.
* Zero-length segments of the source are kept (they cost nothing); no terminal is dropped or
  merged, even one outside the tissue or at the same place as another: the count of
  terminals is the tree's.

Layout: node 0 the inlet at the tree's root, 1..N-1 the bifurcations, N..2N-1 the terminals
(N the number of leaves), each group in the source's numbering (``ids``), new bifurcations
right after the node they were split from; children in the source's order. A tree that is
already an engine tree (a SAVO tree.csv) comes back exactly in its own numbering. The run's
N_end becomes the tree's terminal count: the parameters must say the same (the command line
sets it), and flows and radii are the engine's (from N_end and the tissue), not the source's.

Pure numpy; one inlet (the tree's root).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model.tree import VascularTree
from .state import TreeArrays

__all__ = ["WarmStartReport", "engine_tree", "check_initial", "WarmStartError"]


class WarmStartError(ValueError):
    """A tree cannot be the engine's initial tree; the message says why."""


@dataclass(frozen=True)
class WarmStartReport:
    """What :func:`engine_tree` changed."""

    source_nodes: int
    terminals: int
    #: degree-2 nodes removed (points along an unbranched chain)
    chain_nodes_collapsed: int
    #: nodes with more than two children, and the bifurcations added to split them
    multifurcations_split: int
    bifurcations_added: int
    #: whether the root had two or more children (a bifurcation added below the inlet)
    root_split: bool
    #: segments of length zero in the result (the added ones and the source's own)
    zero_length_segments: int

    def summary(self) -> str:
        def n(k, one, many):
            return f"{k} {one if k == 1 else many}"

        parts = [f"{self.terminals} terminals kept (from {self.source_nodes} nodes)"]
        if self.chain_nodes_collapsed:
            parts.append(
                n(self.chain_nodes_collapsed, "point", "points") + " along unbranched vessels "
                "removed"
            )
        if self.multifurcations_split:
            added = n(self.bifurcations_added, "more bifurcation", "more bifurcations")
            parts.append(
                n(self.multifurcations_split, "branch point", "branch points") + " with more "
                f"than two children split into {added} joined by zero-length segments"
            )
        if self.root_split:
            parts.append("the root's branches joined to the inlet by a zero-length segment")
        return "; ".join(parts)


def engine_tree(tree: VascularTree) -> tuple[TreeArrays, WarmStartReport]:
    """The engine arrays of ``tree`` (see the module) and what was changed.

    Parameters
    ----------
    tree : VascularTree
        Positions in mm; the root is the inlet. Radii and flows are not used.

    Returns
    -------
    arrays : TreeArrays
        2 N nodes (N = the tree's leaves), positions in metres, ``nterm`` counted.
    report : WarmStartReport

    Raises
    ------
    WarmStartError
        A tree with fewer than two terminals.
    """
    n_src = tree.n_nodes
    nkids = tree.n_children
    leaves = np.flatnonzero(tree.is_terminal)
    n_end = int(leaves.size)
    if n_end < 2:
        raise WarmStartError(
            f"{tree.name}: a tree needs at least two terminals to start from, it has {n_end}"
        )
    ids = tree.ids
    kids = [tree.children(i) for i in range(n_src)]
    for i in range(n_src):  # children in the source's numbering
        if kids[i].size > 1:
            kids[i] = kids[i][np.argsort(ids[kids[i]], kind="stable")]

    def branch_below(c: int) -> int:
        """The first node at or below c that is not a point along a chain."""
        while nkids[c] == 1:
            c = int(kids[c][0])
        return c

    # the new tree in placing order (every parent before its children): for each new node the
    # source node whose position it takes, its sort key (source id, split index), its parent
    src_of = [0]  # the inlet: the root's position
    key = [(-1, 0)]
    parent = [-1]
    is_leaf = [False]
    root = 0
    chain = int(np.count_nonzero(nkids[1:] == 1))
    multi = int(np.count_nonzero(nkids > 2))
    added = 0
    root_split = nkids[root] >= 2
    # (source branch node, its children still to place, new parent index)
    stack: list[tuple[int, list[int], int]] = []

    def place(c: int, par: int):
        """Make the new node of source node c (a branch point or a leaf) under par."""
        k = len(src_of)
        src_of.append(c)
        parent.append(par)
        is_leaf.append(nkids[c] == 0)
        key.append((int(ids[c]), 0))
        if nkids[c] >= 2:
            stack.append((c, [branch_below(int(x)) for x in kids[c]], k))

    if root_split:
        place(root, 0)  # the root's branch point, under the inlet, at the root's position
    else:
        place(branch_below(int(kids[root][0])), 0)
    while stack:
        c, below, k = stack.pop()
        split = 0
        while len(below) > 2:  # k keeps the first child; a new bifurcation holds the rest
            place(below[0], k)
            split += 1
            added += 1
            nb = len(src_of)
            src_of.append(c)
            parent.append(k)
            is_leaf.append(False)
            key.append((int(ids[c]), split))
            below = below[1:]
            k = nb
        place(below[0], k)
        place(below[1], k)

    n_new = len(src_of)
    if n_new != 2 * n_end:  # a binary tree with N leaves has N - 1 bifurcations and an inlet
        raise AssertionError(f"warm start built {n_new} nodes for {n_end} terminals")
    is_leaf_a = np.asarray(is_leaf)
    bif = [i for i in range(1, n_new) if not is_leaf_a[i]]
    term = [i for i in range(1, n_new) if is_leaf_a[i]]
    bif.sort(key=lambda i: key[i])
    term.sort(key=lambda i: key[i])
    order = np.asarray([0, *bif, *term], np.int64)  # engine number -> new node
    number = np.empty(n_new, np.int64)
    number[order] = np.arange(n_new)
    par_new = np.asarray(parent, np.int64)
    eng_parent = np.full(n_new, -1, np.int32)
    eng_parent[1:] = number[par_new[order[1:]]]
    child = np.full((n_new, 2), -1, np.int32)
    for v in range(1, n_new):  # in engine order: children keep their placing order
        p = eng_parent[v]
        child[p, 0 if child[p, 0] < 0 else 1] = v
    # the order two children were placed in (source numbering), not their engine numbers
    for p in range(n_new):
        a, b = child[p]
        if b >= 0 and order[a] > order[b]:
            child[p] = (b, a)
    pos = np.ascontiguousarray(tree.xyz_mm[np.asarray(src_of)[order]] * 1e-3)
    cnt = is_leaf_a.astype(np.int64)  # in placing order every parent precedes its children
    for i in range(n_new - 1, 0, -1):
        cnt[par_new[i]] += cnt[i]
    nterm = np.ascontiguousarray(cnt[order], dtype=np.int32)
    seg = np.linalg.norm(pos[1:] - pos[eng_parent[1:]], axis=1)
    report = WarmStartReport(
        source_nodes=n_src,
        terminals=n_end,
        chain_nodes_collapsed=chain,
        multifurcations_split=multi,
        bifurcations_added=added + int(root_split),
        root_split=bool(root_split),
        zero_length_segments=int(np.count_nonzero(seg == 0.0)),
    )
    return TreeArrays(eng_parent, child, pos, nterm), report


def check_initial(tree: TreeArrays, n_end: int, inlets_m) -> None:
    """Refuse an initial tree the run's parameters and inlets do not fit (a ValueError
    saying which): its node count must be 2 N_end and inlet k (node k) at the run's k-th
    inlet (``inlets_m``: one position, or one per inlet, in metres)."""
    n = int(np.asarray(tree.parent).size)
    if n != 2 * n_end:
        raise WarmStartError(
            f"the initial tree has {n // 2} terminals but the parameters say N_end {n_end}: "
            "set N_end to the tree's terminal count"
        )
    want_all = np.asarray(inlets_m, float).reshape(-1, 3)
    roots = np.flatnonzero(np.asarray(tree.parent) < 0)
    if not np.array_equal(roots, np.arange(len(want_all))):
        raise WarmStartError(
            f"the initial tree has {roots.size} root(s) but the run {len(want_all)} inlet(s): "
            "give one inlet per tree of the initial tree"
        )
    for k, want in enumerate(want_all):
        if not np.allclose(tree.pos[k], want, rtol=0, atol=1e-9):
            got = ", ".join(f"{v * 1e3:g}" for v in tree.pos[k])
            where = ", ".join(f"{v * 1e3:g}" for v in want)
            what = "root" if len(want_all) == 1 else f"root {k + 1}"
            raise WarmStartError(
                f"the initial tree's {what} is at ({got}) mm, the run's inlet at ({where}) mm: "
                "start the run at the tree's root"
            )
