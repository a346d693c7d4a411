"""The random initial topology: the exact limit of the paper's swap randomisation, in O(N).

The paper randomises the maximally asymmetric chain "by repeatedly applying the swap node
move 1000 x N times". That is a Markov chain on trees: from tree X it picks an ordered pair of
distinct nodes uniformly among the V(X) valid pairs (neither upstream of the other; the
rejection-and-redraw of the paper makes the choice uniform over valid pairs) and swaps their
parents. The same pair swaps back, so P(X -> Y) = k / V(X) and P(Y -> X) = k / V(Y): detailed
balance holds for pi(X) proportional to V(X), and since the chain is irreducible (the paper's
ergodicity) and aperiodic (sibling swaps are no-ops), pi is its unique limit. The chain reaches
it after about N swaps (measured, docs/engine.md); 1000 N swaps is that limit for any purpose.

:func:`stationary_topology` samples pi exactly: a uniformly random binary tree with labelled
leaves and internal nodes (Remy's algorithm, then random labels; the first bifurcation, which
no swap can move, stays the inlet's child), accepted with probability V(X) / (M (M - 1)) where
M is the number of swappable nodes — exact rejection sampling, accepting ~99 % of draws at
N_end = 65,536 since V(X) = M (M - 1) - 2 A(X) with A(X) the number of ancestor-descendant
pairs. ``Params.init_topology = "swaps"`` runs the paper's swaps literally instead.
"""

from __future__ import annotations

import numpy as np

from ._config import njit_kernel
from .rng import randbelow, uniform
from .state import TreeArrays

__all__ = ["stationary_topology", "ancestor_pairs"]


@njit_kernel
def _remy(n_leaves, rng, parent, child):
    """Remy's algorithm on slots 0 .. 2 n_leaves - 2: a uniform random plane binary tree.

    Returns the slot of the root. Leaves are slots 0 .. n_leaves - 1 (in creation order),
    internal nodes n_leaves .. 2 n_leaves - 2.
    """
    # start with leaf 0 alone
    parent[0] = -1
    root = 0
    n_nodes = 1
    existing = np.empty(2 * n_leaves - 1, np.int64)
    existing[0] = 0
    for k in range(1, n_leaves):
        x = existing[randbelow(rng, n_nodes)]
        y = n_leaves + k - 1  # new internal node
        leaf = k
        px = parent[x]
        parent[y] = px
        if px >= 0:
            if child[px, 0] == x:
                child[px, 0] = y
            else:
                child[px, 1] = y
        else:
            root = y
        if uniform(rng) < 0.5:
            child[y, 0] = x
            child[y, 1] = leaf
        else:
            child[y, 0] = leaf
            child[y, 1] = x
        parent[x] = y
        parent[leaf] = y
        existing[n_nodes] = y
        existing[n_nodes + 1] = leaf
        n_nodes += 2
    return root


@njit_kernel
def ancestor_pairs(parent, child, start):
    """Sum over nodes below ``start`` of their number of ancestors at or below ``start``."""
    n = parent.shape[0]
    depth = np.zeros(n, np.int64)
    stack = np.empty(n, np.int64)
    stack[0] = start
    top = 1
    total = 0
    while top > 0:
        top -= 1
        v = stack[top]
        for c in range(2):
            w = child[v, c]
            if w >= 0:
                depth[w] = depth[v] + 1
                total += depth[w]
                stack[top] = w
                top += 1
    return total


@njit_kernel
def _stationary(n_end, rng, parent, child, nterm, max_tries):
    n_leaves = n_end
    n_slots = 2 * n_leaves - 1
    m = float(2 * n_end - 1)  # swappable nodes: all but the inlet
    for _ in range(max_tries):
        sp = np.full(n_slots, -1, np.int64)
        sc = np.full((n_slots, 2), -1, np.int64)
        root = _remy(n_leaves, rng, sp, sc)
        # labels: the root internal slot is bifurcation 1; the others a random permutation of
        # bifurcations 2 .. n_end-1; leaves a random permutation of the terminals
        label = np.empty(n_slots, np.int64)
        internal = np.arange(2, n_end)
        for i in range(internal.shape[0] - 1, 0, -1):
            j = randbelow(rng, i + 1)
            internal[i], internal[j] = internal[j], internal[i]
        leaves = np.arange(n_end, 2 * n_end)
        for i in range(leaves.shape[0] - 1, 0, -1):
            j = randbelow(rng, i + 1)
            leaves[i], leaves[j] = leaves[j], leaves[i]
        q = 0
        for s in range(n_leaves):
            label[s] = leaves[s]
        for s in range(n_leaves, n_slots):
            if s == root:
                label[s] = 1
            else:
                label[s] = internal[q]
                q += 1
        parent[:] = -1
        child[:] = -1
        parent[1] = 0
        child[0, 0] = 1
        for s in range(n_slots):
            v = label[s]
            if sp[s] >= 0:
                parent[v] = label[sp[s]]
            for c in range(2):
                if sc[s, c] >= 0:
                    child[v, c] = label[sc[s, c]]
        # exact rejection: accept with probability V(X) / (M (M - 1)),
        # V(X) = M (M - 1) - 2 A(X), A counted among the swappable nodes (1 and below)
        a = float(ancestor_pairs(parent, child, 1))  # node 1 counts: it is above all others
        if uniform(rng) < 1.0 - 2.0 * a / (m * (m - 1.0)):
            break
    # terminal counts
    for v in range(n_end, 2 * n_end):
        nterm[v] = 1
    order = np.empty(2 * n_end, np.int64)
    order[0] = 0
    head = 1
    idx = 0
    while idx < head:
        v = order[idx]
        idx += 1
        for c in range(2):
            w = child[v, c]
            if w >= 0:
                order[head] = w
                head += 1
    for ii in range(2 * n_end - 1, -1, -1):
        v = order[ii]
        if child[v, 0] >= 0:
            s = nterm[child[v, 0]]
            if child[v, 1] >= 0:
                s += nterm[child[v, 1]]
            nterm[v] = s


def stationary_topology(
    n_end: int, rng_state: np.ndarray, pos: np.ndarray | None = None, max_tries: int = 10_000
) -> TreeArrays:
    """A random tree drawn from the limit of the paper's swap randomisation (see module)."""
    if n_end < 2:
        raise ValueError("n_end must be at least 2")
    n = 2 * n_end
    parent = np.full(n, -1, np.int32)
    child = np.full((n, 2), -1, np.int32)
    nterm = np.zeros(n, np.int32)
    _stationary(n_end, rng_state, parent, child, nterm, max_tries)
    return TreeArrays(parent, child, np.zeros((n, 3)) if pos is None else pos, nterm)
