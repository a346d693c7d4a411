"""The engine's forests: several inlets, one tree each, in one set of arrays.

Layout (:mod:`savo_gui.core.state`): with K inlets, nodes ``0..K-1`` are the inlets (parent
-1, one child each), ``K..N_end-1`` the bifurcations and ``N_end..2 N_end-1`` the terminals:
K inlets + (N_end - K) bifurcations + N_end terminals = 2 N_end nodes, so one inlet is the
paper's layout. The kernels treat the inlets' parents as one virtual node above them
(``kernels.ABOVE_INLETS``), so a swap between two trees moves whole subtrees and changes both
inlets' terminal counts (their flows) exactly; nothing else in the kernels knows about trees.

Here: the initial split of the terminals between the inlets (:func:`assign_terminals`), the
assembly of per-inlet trees into the forest's arrays (:func:`assemble`) and the removal of an
inlet for the occlusion what-if (:func:`drop_inlet`). No Qt, no files.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from ..model.forest import inlet_of_nodes
from .params import ParamError
from .state import TreeArrays

__all__ = [
    "check_inlet_flows",
    "prescribed_counts",
    "assign_terminals",
    "assemble",
    "split_sizes",
    "drop_inlet",
    "rehang_terminals",
]


def check_inlet_flows(tissue, params, inlets) -> np.ndarray:
    """:func:`prescribed_counts` for a run's tissue and parameters (before anything is
    written): the ParamError it raises names the flows and the fix."""
    from .state import make_physics

    phys = make_physics(tissue, params)
    return prescribed_counts(tuple(inlets), params.n_end, phys.f_term * 6e7)


def prescribed_counts(inlets, n_end: int, f_term_ml_per_min: float) -> np.ndarray:
    """Terminal count of each inlet: its prescribed flow's share (to one terminal), -1 free.

    With every inlet prescribed the counts are made to add up to N_end (the tissue's flow),
    moving the inlets whose flows round worst by one terminal each; flows that cannot be
    matched that way are refused with the figures.
    """
    k = len(inlets)
    want = np.array(
        [i.flow_ml_per_min / f_term_ml_per_min if i.prescribed else np.nan for i in inlets]
    )
    counts = np.where(np.isnan(want), -1, np.rint(np.nan_to_num(want))).astype(np.int64)
    fixed = counts >= 0
    n_free = int(np.count_nonzero(~fixed))
    total_flow = n_end * f_term_ml_per_min
    named = ", ".join(f"{i.name} {i.flow_ml_per_min:g}" for i in inlets if i.prescribed)
    for i, c in zip(inlets, counts):
        if i.prescribed and c < 1:
            raise ParamError(
                f"inlet {i.name}: a prescribed flow of {i.flow_ml_per_min:g} ml/min is less "
                f"than one terminal's ({f_term_ml_per_min:.3g} ml/min at this N_end): give "
                "more flow, more terminals, or make the inlet free"
            )
    if n_free == 0:
        gap = n_end - int(counts.sum())
        if abs(gap) > k:
            raise ParamError(
                f"the prescribed flows ({named} ml/min) add up to "
                f"{sum(i.flow_ml_per_min for i in inlets):.4g} ml/min, but the tissue takes "
                f"{total_flow:.4g} ml/min at these perfusion parameters: leave one inlet free "
                "(it takes the rest) or change the flows"
            )
        err = np.where(fixed, want - counts, 0.0)
        order = np.argsort(-np.sign(gap) * err, kind="stable")
        for j in order[: abs(gap)]:
            counts[j] += int(np.sign(gap))
    elif int(counts[fixed].sum()) > n_end - n_free:
        raise ParamError(
            f"the prescribed flows ({named} ml/min) leave no tissue for the free inlets: the "
            f"tissue takes {total_flow:.4g} ml/min in all; lower the prescribed flows"
        )
    return counts


def assign_terminals(term_m: np.ndarray, inlet_m: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """Which inlet each initial terminal belongs to (deterministic).

    Prescribed inlets (``counts[k] >= 0``) take, in turn, their ``counts[k]`` nearest terminals
    not yet taken; every other terminal goes to its nearest free inlet. A free inlet left
    without a terminal takes its nearest terminal from the largest free tree.
    """
    n = len(term_m)
    k = len(inlet_m)
    owner = np.full(n, -1, np.int64)
    d = np.linalg.norm(term_m[:, None, :] - inlet_m[None, :, :], axis=2)
    for j in range(k):
        if counts[j] < 0:
            continue
        free = np.flatnonzero(owner < 0)
        pick = free[np.argsort(d[free, j], kind="stable")[: counts[j]]]
        owner[pick] = j
    free_inlets = np.flatnonzero(counts < 0)
    rest = np.flatnonzero(owner < 0)
    if free_inlets.size:
        owner[rest] = free_inlets[np.argmin(d[np.ix_(rest, free_inlets)], axis=1)]
        for j in free_inlets:
            if np.any(owner == j):
                continue
            sizes = np.bincount(owner, minlength=k)
            donor = free_inlets[np.argmax(sizes[free_inlets])]
            cand = np.flatnonzero(owner == donor)
            owner[cand[np.argmin(d[cand, j])]] = j
    return owner


def split_sizes(owner: np.ndarray, k: int) -> np.ndarray:
    return np.bincount(owner, minlength=k).astype(np.int64)


def assemble(trees: list[TreeArrays]) -> TreeArrays:
    """One forest's arrays from per-inlet trees, each in the one-tree layout (its inlet node 0,
    bifurcations 1..n-1, terminals n..2n-1 for n terminals; a one-terminal tree is the inlet and
    the terminal, nodes 0 and 1). Tree k's inlet becomes node k, its bifurcations and terminals
    follow those of the trees before it."""
    k = len(trees)
    sizes = [t.parent.size // 2 for t in trees]
    n_end = sum(sizes)
    n = 2 * n_end
    parent = np.full(n, -1, np.int32)
    child = np.full((n, 2), -1, np.int32)
    pos = np.zeros((n, 3))
    nterm = np.zeros(n, np.int32)
    b0 = k
    t0 = n_end
    for j, (t, m) in enumerate(zip(trees, sizes)):
        new = np.empty(2 * m, np.int64)
        new[0] = j
        new[1:m] = b0 + np.arange(m - 1)
        new[m:] = t0 + np.arange(m)
        b0 += m - 1
        t0 += m
        par = t.parent.astype(np.int64)
        parent[new] = np.where(par < 0, -1, new[np.maximum(par, 0)])
        ch = t.child.astype(np.int64)
        child[new] = np.where(ch < 0, -1, new[np.maximum(ch, 0)])
        pos[new] = t.pos
        nterm[new] = t.nterm
    return TreeArrays(parent, child, pos, nterm)


def drop_inlet(tree: TreeArrays, n_inlets: int, drop: int, hosts_of=None) -> TreeArrays:
    """The forest without inlet ``drop``: its tree hangs from the nearest other tree.

    The dropped tree's first node (the inlet's child) is joined to the segment of another tree
    whose middle is nearest it, by a new bifurcation at that middle; the old inlet's node
    number serves as the new bifurcation, so the arrays keep their size and the layout (inlets
    0..K-2 in their old order, then bifurcations, then terminals) holds after renumbering.
    Terminal counts are recounted by the caller (``kernels.recount_nterm``). ``hosts_of``
    (bool per inlet) limits the trees that may take it (default: every other tree).
    """
    k = n_inlets
    if k < 2:
        raise ParamError("a run with one inlet cannot lose it: nothing would feed the tissue")
    parent = tree.parent.astype(np.int64).copy()
    child = tree.child.astype(np.int64).copy()
    pos = tree.pos.copy()
    n = parent.size
    top = int(child[drop, 0])
    owner = inlet_of_nodes(parent)
    allowed = np.ones(k, bool) if hosts_of is None else np.asarray(hosts_of, bool).copy()
    allowed[drop] = False  # the dropped tree is no host
    hosts = np.flatnonzero((parent >= 0) & allowed[owner])  # segments parent -> v
    if hosts.size == 0:
        raise ParamError("no other tree may take the blocked inlet's tissue")
    mid = 0.5 * (pos[hosts] + pos[parent[hosts]])
    v = int(hosts[cKDTree(mid).query(pos[top])[1]])
    u = int(parent[v])
    b = drop  # the freed node number becomes the new bifurcation
    slot = 0 if child[u, 0] == v else 1
    child[u, slot] = b
    parent[b] = u
    child[b] = (v, top)
    parent[v] = b
    parent[top] = b
    pos[b] = 0.5 * (pos[u] + pos[v])
    # renumber: the remaining inlets to 0..K-2, the new bifurcation next (node K-1)
    perm = np.arange(n)  # new number of each old node
    keep = [i for i in range(k) if i != drop]
    for new_i, old_i in enumerate(keep):
        perm[old_i] = new_i
    perm[drop] = k - 1
    inv = np.empty(n, np.int64)
    inv[perm] = np.arange(n)
    parent_new = np.where(parent[inv] < 0, -1, perm[np.maximum(parent[inv], 0)])
    ch = child[inv]
    child_new = np.where(ch < 0, -1, perm[np.maximum(ch, 0)])
    return TreeArrays(
        parent_new.astype(np.int32),
        child_new.astype(np.int32),
        np.ascontiguousarray(pos[inv]),
        np.zeros(n, np.int32),
    )


def rehang_terminals(
    tree: TreeArrays, n_inlets: int, k: int, count: int, hosts_of=None
) -> TreeArrays:
    """Move ``count`` terminals of inlet ``k``'s tree to the other trees (a new start for
    an inlet whose flow is reduced or that is occluded).

    The terminals nearest the other trees go first. Each is detached with its parent
    bifurcation (its sibling takes the bifurcation's place) and the bifurcation re-inserted at
    the middle of the nearest segment of another tree, as of the start (the node numbers and
    the layout are unchanged). The tree keeps at least one terminal. Terminal counts are
    recounted by the caller (``kernels.recount_nterm``). ``hosts_of`` (bool per inlet) limits
    the trees that may take them (default: every other tree).
    """
    parent = tree.parent.astype(np.int64).copy()
    child = tree.child.astype(np.int64).copy()
    pos = tree.pos.copy()
    n = parent.size
    n_end = n // 2
    owner = inlet_of_nodes(parent)
    mine = np.flatnonzero((owner == k) & (np.arange(n) >= n_end))
    if count > mine.size - 1:
        raise ParamError(
            f"inlet {k}'s tree has {mine.size} terminals: it can give at most {mine.size - 1}"
        )
    if count <= 0:
        return TreeArrays(tree.parent.copy(), tree.child.copy(), pos, tree.nterm.copy())
    allowed = np.ones(n_inlets, bool) if hosts_of is None else np.asarray(hosts_of, bool).copy()
    allowed[k] = False
    hosts = np.flatnonzero((parent >= 0) & allowed[owner] & (np.arange(n) >= n_inlets))
    if hosts.size == 0:
        raise ParamError("no other tree may take the terminals over")
    mid = 0.5 * (pos[hosts] + pos[parent[hosts]])
    dist, near = cKDTree(mid).query(pos[mine])
    order = np.argsort(dist, kind="stable")[:count]
    for j in order:
        t = int(mine[j])
        p = int(parent[t])  # a bifurcation: the tree keeps another terminal
        s = int(child[p, 0] if child[p, 1] == t else child[p, 1])
        g = int(parent[p])
        child[g, 0 if child[g, 0] == p else 1] = s
        parent[s] = g
        v = int(hosts[near[j]])
        u = int(parent[v])
        child[u, 0 if child[u, 0] == v else 1] = p
        parent[p] = u
        child[p] = (v, t)
        parent[v] = p
        parent[t] = p
        pos[p] = 0.5 * (pos[u] + pos[v])
    return TreeArrays(parent.astype(np.int32), child.astype(np.int32), pos, np.zeros(n, np.int32))
