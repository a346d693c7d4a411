"""Proposals beyond the paper's move set (options of :class:`~savo_gui.core.params.Params`).

The paper's moves (random displacement of a node, swap of two random nodes' parents) stay in
:mod:`savo_gui.core.kernels` and remain the only moves of the "paper" preset. The moves here
are added with their own weights; the paper's moves keep the chain ergodic.

- **Fermat move** (``BIF_OPT``): a bifurcation jumps part or all of the way to the point that
  minimises the pumping + volume cost of its three segments, the weighted geometric median of
  its parent and two children with weights ``w(n) + v(n)`` per metre (Weiszfeld 1937, with
  Kuhn's vertex test). For a fixed topology and ignoring C_o, the cost
  ``sum_i l_i (w(n_i) + v(n_i))`` is convex in the bifurcation positions, so these moves are
  a block coordinate descent on a convex function: random 1 mm moves find the same point by
  a random walk, orders of magnitude more slowly. Every proposal is still accepted or
  rejected by Metropolis on the full cost (C_o included).
- **Local swap** (``SWAP_LOCAL``): the second node of a swap is one of the first node's ``k``
  nearest nodes (a table rebuilt from the node positions at fixed steps). A swap of two random
  nodes of a 4000-terminal tree almost always joins a node to a far parent and is rejected at
  any useful temperature; a neighbour swap is a small change of topology.
- **Swap with relaxation** (``swap_relax``): after a swap, the two old parents and the two
  swapped nodes (those that are bifurcations) move to their new Fermat points before the move
  is judged, so a good topology change is not rejected for the geometry it left behind. The
  compound move is applied tentatively and undone exactly (saved values, not recomputation) if
  Metropolis rejects it.
- **Aimed terminal move** (``TERM_AIM``): a terminal jumps next to a tissue voxel no sphere
  supplies, within a few sphere radii of it, so that its sphere would hold that voxel.

Every kernel here has a slow twin check in the tests (``tests/core/test_quality_moves.py``):
the running cost sums after any sequence of these moves equal ``reference.full_cost``.
"""

from __future__ import annotations

import math

import numpy as np

from ._config import njit_helper, njit_kernel
from .kernels import (
    F_CO,
    F_CV,
    F_CW,
    apply_swap_topology,
    commit_node_move,
    commit_swap,
    eval_node_move,
    eval_swap,
    in_box,
    n_inlets,
    to_index,
    valid_pair,
)
from .rng import randbelow, uniform

__all__ = [
    "fermat3",
    "fermat_point",
    "pick_local_pair",
    "swap_relax_apply",
    "swap_relax_undo",
    "force_fermat_move",
    "force_swap_relax",
    "aim_at_uncovered",
    "N_SAVE",
]

#: floats saved per relaxed node for the exact undo (pos 3, own and two child segments 2 x 3)
_PER_NODE = 9
#: size of the undo buffer: 4 swap values + up to 4 relaxed nodes
N_SAVE = 4 + 4 * _PER_NODE + 4

_FERMAT_ITER = 40
_FERMAT_TOL_M = 1e-9  # 1 nm: far below any voxel (mm) or move size


@njit_helper
def fermat3(ax, ay, az, wa, bx, by, bz, wb, cx, cy, cz, wc, x, y, z):
    """Weighted geometric median of three points a, b, c (weights wa, wb, wc > 0).

    First the vertex test: the median is vertex j exactly when the other two points' pull,
    ``|sum_i w_i (y_i - y_j) / |y_i - y_j||``, is at most w_j (Kuhn 1973). Otherwise it is
    interior, where the cost is smooth and convex: Newton's method with backtracking from
    (x, y, z), falling back to Weiszfeld's step (1937), which never raises the cost, when
    Newton's does not lower it (Weiszfeld alone crawls when the median is near a vertex).
    Returns (x, y, z).
    """
    px = (ax, bx, cx)
    py = (ay, by, cy)
    pz = (az, bz, cz)
    ww = (wa, wb, wc)
    for j in range(3):
        rx = 0.0
        ry = 0.0
        rz = 0.0
        for i in range(3):
            if i == j:
                continue
            dx = px[i] - px[j]
            dy = py[i] - py[j]
            dz = pz[i] - pz[j]
            d = math.sqrt(dx * dx + dy * dy + dz * dz)
            if d > 0.0:
                rx += ww[i] * dx / d
                ry += ww[i] * dy / d
                rz += ww[i] * dz / d
        if rx * rx + ry * ry + rz * rz <= ww[j] * ww[j]:
            return px[j], py[j], pz[j]
    f0 = _f3(px, py, pz, ww, x, y, z)
    for _it in range(_FERMAT_ITER):
        # Newton's step on the smooth, convex f (gradient g, Hessian H = sum w (I - u u^T)/d)
        g0 = 0.0
        g1 = 0.0
        g2 = 0.0
        h00 = 0.0
        h01 = 0.0
        h02 = 0.0
        h11 = 0.0
        h12 = 0.0
        h22 = 0.0
        sx = 0.0
        sy = 0.0
        sz = 0.0
        sw = 0.0
        for k in range(3):
            dx = x - px[k]
            dy = y - py[k]
            dz = z - pz[k]
            d = math.sqrt(dx * dx + dy * dy + dz * dz)
            if d < 1e-15:  # on a vertex that is not the median: step off it
                d = 1e-15
            ux = dx / d
            uy = dy / d
            uz = dz / d
            wk = ww[k]
            g0 += wk * ux
            g1 += wk * uy
            g2 += wk * uz
            c = wk / d
            h00 += c * (1.0 - ux * ux)
            h01 -= c * ux * uy
            h02 -= c * ux * uz
            h11 += c * (1.0 - uy * uy)
            h12 -= c * uy * uz
            h22 += c * (1.0 - uz * uz)
            sx += c * px[k]
            sy += c * py[k]
            sz += c * pz[k]
            sw += c
        reg = 1e-12 * (h00 + h11 + h22)
        h00 += reg
        h11 += reg
        h22 += reg
        det = (
            h00 * (h11 * h22 - h12 * h12)
            - h01 * (h01 * h22 - h12 * h02)
            + h02 * (h01 * h12 - h11 * h02)
        )
        moved = False
        if det > 0.0:
            # s = -H^-1 g (Cramer's rule on the symmetric 3x3)
            a00 = h11 * h22 - h12 * h12
            a01 = h02 * h12 - h01 * h22
            a02 = h01 * h12 - h02 * h11
            a11 = h00 * h22 - h02 * h02
            a12 = h01 * h02 - h00 * h12
            a22 = h00 * h11 - h01 * h01
            s0 = -(a00 * g0 + a01 * g1 + a02 * g2) / det
            s1 = -(a01 * g0 + a11 * g1 + a12 * g2) / det
            s2 = -(a02 * g0 + a12 * g1 + a22 * g2) / det
            t = 1.0
            for _ls in range(30):  # backtrack until f falls
                nx = x + t * s0
                ny = y + t * s1
                nz = z + t * s2
                fn = _f3(px, py, pz, ww, nx, ny, nz)
                if fn < f0:
                    moved = True
                    break
                t *= 0.5
        if not moved:  # Weiszfeld's step never raises f
            nx = sx / sw
            ny = sy / sw
            nz = sz / sw
            fn = _f3(px, py, pz, ww, nx, ny, nz)
            if fn >= f0:
                break
        dd = (nx - x) ** 2 + (ny - y) ** 2 + (nz - z) ** 2
        x = nx
        y = ny
        z = nz
        f0 = fn
        if dd < _FERMAT_TOL_M * _FERMAT_TOL_M:
            break
    return x, y, z


@njit_helper
def _f3(px, py, pz, ww, x, y, z):
    f = 0.0
    for k in range(3):
        dx = x - px[k]
        dy = y - py[k]
        dz = z - pz[k]
        f += ww[k] * math.sqrt(dx * dx + dy * dy + dz * dz)
    return f


@njit_helper
def fermat_point(tree, phys, v):
    """Weighted geometric median of bifurcation v's parent and two children.

    Minimises ``sum_k W_k |x - y_k|`` over x, with ``y_k`` the parent and child positions and
    ``W_k = w(n_k) + v(n_k)`` the per-metre pumping + volume cost of the segment to each (n_k
    the segment's downstream terminal count; the segment to the parent carries ``nterm[v]``).
    See :func:`fermat3`; the iteration starts at v's current position. Returns (x, y, z), m.
    """
    pos = tree.pos
    nt = tree.nterm
    wt = phys.w_of_n
    vt = phys.v_of_n
    p = tree.parent[v]
    c0 = tree.child[v, 0]
    c1 = tree.child[v, 1]
    n0 = nt[v]
    n1 = nt[c0]
    n2 = nt[c1]
    return fermat3(
        pos[p, 0], pos[p, 1], pos[p, 2], wt[n0] + vt[n0],
        pos[c0, 0], pos[c0, 1], pos[c0, 2], wt[n1] + vt[n1],
        pos[c1, 0], pos[c1, 1], pos[c1, 2], wt[n2] + vt[n2],
        pos[v, 0], pos[v, 1], pos[v, 2],
    )  # fmt: skip


@njit_helper
def pick_local_pair(tree, knn, rng, n, n_in):
    """A valid swap pair (a, b) with b one of a's nearest nodes and a different parent.

    Draws a uniformly from the non-inlet nodes (``n_in`` inlets, nodes 0..n_in-1) and b
    uniformly from a's row of ``knn``;
    redraws both until the pair is valid (neither upstream of the other) and the parents
    differ (a sibling swap changes nothing). Returns (-1, -1) after 64 failed draws.
    """
    k = knn.shape[1]
    for _ in range(64):
        a = n_in + randbelow(rng, n - n_in)
        b = knn[a, randbelow(rng, k)]
        if b < n_in or tree.parent[a] == tree.parent[b]:
            continue
        if valid_pair(tree.parent, tree.nterm, a, b):
            return a, b
    return -1, -1


@njit_helper
def _relax_node(tree, grid, cache, phys, u, out, sav, base):
    """Move bifurcation u to its Fermat point (committed); save what the undo needs.

    Returns (moved, dCw, dCv, dCo)."""
    x, y, z = fermat_point(tree, phys, u)
    if not in_box(grid, x, y, z):
        sav[base] = np.nan  # marks "not moved"
        return False, 0.0, 0.0, 0.0
    c0 = tree.child[u, 0]
    c1 = tree.child[u, 1]
    sav[base + 0] = tree.pos[u, 0]
    sav[base + 1] = tree.pos[u, 1]
    sav[base + 2] = tree.pos[u, 2]
    sav[base + 3] = cache.seg_len[u]
    sav[base + 4] = cache.seg_d6[u]
    sav[base + 5] = cache.seg_len[c0]
    sav[base + 6] = cache.seg_d6[c0]
    sav[base + 7] = cache.seg_len[c1]
    sav[base + 8] = cache.seg_d6[c1]
    eval_node_move(tree, grid, cache, phys, u, x, y, z, out)
    commit_node_move(tree, cache, u, x, y, z, out)
    return True, out[0], out[1], out[2]


@njit_helper
def _unrelax_node(tree, cache, u, sav, base):
    if math.isnan(sav[base]):
        return
    c0 = tree.child[u, 0]
    c1 = tree.child[u, 1]
    tree.pos[u, 0] = sav[base + 0]
    tree.pos[u, 1] = sav[base + 1]
    tree.pos[u, 2] = sav[base + 2]
    cache.seg_len[u] = sav[base + 3]
    cache.seg_d6[u] = sav[base + 4]
    cache.seg_len[c0] = sav[base + 5]
    cache.seg_d6[c0] = sav[base + 6]
    cache.seg_len[c1] = sav[base + 7]
    cache.seg_d6[c1] = sav[base + 8]


@njit_helper
def swap_relax_apply(tree, grid, cache, phys, a, b, n_end, out, sav, nodes):
    """Swap the parents of a and b (a valid pair with different parents), then move the old
    parents and the swapped nodes (where they are bifurcations) to their Fermat points.

    Everything is applied; ``sav`` and ``nodes`` (int64[4]) hold what
    :func:`swap_relax_undo` needs to restore the tree and caches bit for bit.
    Returns (dCw, dCv, dCo) of the whole compound move.
    """
    pa = tree.parent[a]
    pb = tree.parent[b]
    sav[0] = cache.seg_len[a]
    sav[1] = cache.seg_d6[a]
    sav[2] = cache.seg_len[b]
    sav[3] = cache.seg_d6[b]
    eval_swap(tree, grid, cache, phys, a, b, out)
    dcw = out[0]
    dcv = out[1]
    dco = out[2]
    commit_swap(tree, cache, a, b, out)
    nodes[0] = pa
    nodes[1] = pb
    nodes[2] = a
    nodes[3] = b
    for k in range(4):
        u = nodes[k]
        base = 4 + k * _PER_NODE
        if u < n_inlets(phys) or u >= n_end:
            sav[base] = np.nan
            continue
        _moved, d0, d1, d2 = _relax_node(tree, grid, cache, phys, u, out, sav, base)
        dcw += d0
        dcv += d1
        dco += d2
    return dcw, dcv, dco


@njit_helper
def swap_relax_undo(tree, cache, a, b, sav, nodes):
    """Exactly undo :func:`swap_relax_apply` (node moves in reverse order, then the swap)."""
    for k in range(3, -1, -1):
        _unrelax_node(tree, cache, nodes[k], sav, 4 + k * _PER_NODE)
    apply_swap_topology(tree, a, b)  # a swap is its own inverse
    cache.seg_len[a] = sav[0]
    cache.seg_d6[a] = sav[1]
    cache.seg_len[b] = sav[2]
    cache.seg_d6[b] = sav[3]


# ---------------------------------------------------------------------------------------------
# single moves for tests and tools (apply unconditionally; update the running sums)
# ---------------------------------------------------------------------------------------------
@njit_kernel
def force_fermat_move(tree, grid, cache, phys, fs, v, lam):
    """Move bifurcation v the fraction ``lam`` of the way to its Fermat point; update the
    running sums ``fs``. Returns False if the point is outside."""
    out = np.empty(9)
    x, y, z = fermat_point(tree, phys, v)
    nx = tree.pos[v, 0] + lam * (x - tree.pos[v, 0])
    ny = tree.pos[v, 1] + lam * (y - tree.pos[v, 1])
    nz = tree.pos[v, 2] + lam * (z - tree.pos[v, 2])
    if not in_box(grid, nx, ny, nz):
        return False
    eval_node_move(tree, grid, cache, phys, v, nx, ny, nz, out)
    commit_node_move(tree, cache, v, nx, ny, nz, out)
    fs[F_CW] += out[0]
    fs[F_CV] += out[1]
    fs[F_CO] += out[2]
    return True


@njit_kernel
def force_swap_relax(tree, grid, cache, phys, fs, a, b, n_end, undo):
    """Apply a swap with relaxation (and, if ``undo``, undo it again); update ``fs`` only when
    kept. Returns (applied, dCw, dCv, dCo)."""
    out = np.empty(9)
    sav = np.empty(N_SAVE)
    nodes = np.empty(4, np.int64)
    if tree.parent[a] == tree.parent[b] or not valid_pair(tree.parent, tree.nterm, a, b):
        return False, 0.0, 0.0, 0.0
    dcw, dcv, dco = swap_relax_apply(tree, grid, cache, phys, a, b, n_end, out, sav, nodes)
    if undo:
        swap_relax_undo(tree, cache, a, b, sav, nodes)
    else:
        fs[F_CW] += dcw
        fs[F_CV] += dcv
        fs[F_CO] += dco
    return True, dcw, dcv, dco


@njit_helper
def aim_at_uncovered(grid, bcount, rng, x, y, z, r, reach):
    """A new centre for a terminal at (x, y, z) with sphere radius r, aimed at a tissue voxel
    that no sphere supplies.

    Picks uniformly one uncovered tissue voxel (``bcount == 0``) whose centre lies within
    ``reach * r`` of the terminal and returns a point on the segment from that voxel's centre
    towards the terminal, at a uniform random distance below r from the voxel, so the moved
    sphere would hold the voxel. Returns (found, x', y', z').
    """
    c0, c1, c2 = to_index(grid, x, y, z)
    rr = reach * r
    h0 = rr * grid.reach[0]
    h1 = rr * grid.reach[1]
    h2 = rr * grid.reach[2]
    s = grid.labels.shape
    i0 = max(int(math.ceil(c0 - h0)), 0)
    i1 = min(int(math.floor(c0 + h0)), s[0] - 1)
    j0 = max(int(math.ceil(c1 - h1)), 0)
    j1 = min(int(math.floor(c1 + h1)), s[1] - 1)
    k0 = max(int(math.ceil(c2 - h2)), 0)
    k1 = min(int(math.floor(c2 + h2)), s[2] - 1)
    m = grid.m
    t = grid.t
    labels = grid.labels
    rr2 = rr * rr
    count = 0
    for pas in range(2):
        if pas == 1:
            if count == 0:
                return False, x, y, z
            pick = randbelow(rng, count)
            count = 0
        for i in range(i0, i1 + 1):
            for j in range(j0, j1 + 1):
                for k in range(k0, k1 + 1):
                    if labels[i, j, k] == 0 or bcount[i, j, k] != 0:
                        continue
                    wx = m[0, 0] * i + m[0, 1] * j + m[0, 2] * k + t[0]
                    wy = m[1, 0] * i + m[1, 1] * j + m[1, 2] * k + t[1]
                    wz = m[2, 0] * i + m[2, 1] * j + m[2, 2] * k + t[2]
                    dx = x - wx
                    dy = y - wy
                    dz = z - wz
                    d2 = dx * dx + dy * dy + dz * dz
                    if d2 > rr2:
                        continue
                    if pas == 1 and count == pick:
                        d = math.sqrt(d2)
                        if d == 0.0:
                            return True, wx, wy, wz
                        f = r * uniform(rng) / d
                        if f > 1.0:
                            f = 1.0
                        return True, wx + f * dx, wy + f * dy, wz + f * dz
                    count += 1
    return False, x, y, z
