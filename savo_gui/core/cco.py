"""A constructive initial tree (``Params.init_tree = "constructive"``), then annealed.

Two stages, both deterministic given the seed:

1. **Terminals at supply-sphere centres** (:func:`supply_centres`). A terminal's sphere holds
   the volume ``f_term / q`` of its tissue (paper, eq. for R_supply), so the spheres of N_end
   terminals fill the tissue exactly when each terminal owns that much of it. The terminals are
   placed at the generators of a centroidal Voronoi tessellation of the tissue voxel centres
   (Lloyd's algorithm), started from as many generators in grey and in white matter as their
   spheres need, and with density ``q^(5/3)``: a CVT in 3-D puts generators at a density
   proportional to ``rho^(3/5)`` (Gersho 1979; Du, Faber & Gunzburger 1999), so each cell's
   volume stays proportional to ``1 / q`` as the spheres' are. A generator whose centroid
   falls outside tissue (a folded cell) moves to its cell's voxel nearest that centroid.
2. **Terminals joined one by one** (:func:`grow_tree`), in a random order, CCO-like (Schreiner
   & Buxbaum 1993, Karch et al. 1999): each new terminal is joined to the existing segment
   where it adds the least of the paper's cost ``A_wv (C_w + C_v) + A_o C_o``, with the new
   bifurcation at the weighted Fermat point of its three neighbours. Flows are those of the
   final tree (``f_term = f_root / N_end`` per terminal), so the partial trees are scored
   under the same physics tables as the annealer's. Only the ``cco_candidates`` segments
   nearest the new terminal are tried, each with its upstream path; they are sought among the
   segments at the nodes in the grid cells around it (a uniform grid of the placed nodes), so
   growing 65,536 terminals takes seconds, not minutes.

The result is a valid SAVO tree (the numbering of :mod:`savo_gui.core.state`: inlet 0 with the
first bifurcation 1 as its child, bifurcations 1 .. N_end - 1, terminals N_end .. 2 N_end - 1).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree

from ._config import njit_helper, njit_kernel
from .kernels import line_d6, seg_length
from .moves import fermat3
from .params import ParamError
from .state import TreeArrays
from .tissue import WHITE, Tissue

__all__ = ["supply_centres", "grow_tree", "constructive_tree", "check_terminals_fit"]


def check_terminals_fit(tissue: Tissue, n_end: int) -> None:
    """Refuse more terminals than the tissue has voxels (a :class:`ParamError`).

    Each terminal's supply sphere holds ``f_term / q`` of tissue, so with more terminals
    than voxels the spheres are smaller than a voxel; the supply term counts spheres at voxel
    centres, so the extra terminals would supply nothing (and the constructive tree cannot
    give each its own centre).
    """
    n_vox = int(np.count_nonzero(tissue.labels))
    if int(n_end) > n_vox:
        raise ParamError(
            f"{int(n_end)} terminals do not fit in {n_vox} tissue voxels ({tissue.name}): "
            "each terminal needs at least one tissue voxel of its own to supply; use fewer "
            f"terminals (n_end <= {n_vox}; --n-end of savo run) or a tissue with more voxels (a "
            "larger tissue, or finer voxels)"
        )


def supply_centres(tissue: Tissue, params, n_end: int, rng: np.random.Generator) -> np.ndarray:
    """Terminal positions (world metres, (n_end, 3)) at the generators of a centroidal
    Voronoi tessellation of the tissue with density ``q^(5/3)`` (see module notes).

    Parameters
    ----------
    tissue : Tissue
    params : Params
        Uses ``q_grey_per_s``, ``q_white_per_s`` and ``init_lloyd_iterations``.
    n_end : int
    rng : numpy.random.Generator
        Draws the initial generators: in grey and in white matter as many as their spheres
        need to fill it (``N_end q V / sum(q V)``), uniformly among its voxel centres.
    """
    idx = np.argwhere(tissue.labels > 0)
    lab = tissue.labels[tuple(idx.T)]
    q = np.where(lab == WHITE, params.q_white_per_s, params.q_grey_per_s)
    rho = q ** (5.0 / 3.0)
    pts = tissue.voxel_to_world_mm(idx.astype(np.float64)) * 1e-3
    check_terminals_fit(tissue, n_end)
    # start at the target density: each tissue class gets the terminals whose spheres fill it
    # (count proportional to q x volume), drawn uniformly among its voxel centres
    grey = np.flatnonzero(lab != WHITE)
    white = np.flatnonzero(lab == WHITE)
    share = q[white].sum() / q.sum()
    n_white = min(int(round(n_end * share)), white.size)
    n_grey = n_end - n_white
    if n_grey > grey.size:
        n_grey, n_white = grey.size, n_end - grey.size
    first = np.concatenate(
        [
            rng.choice(grey, size=n_grey, replace=False),
            rng.choice(white, size=n_white, replace=False),
        ]
    )
    gen = pts[first].copy()
    for _ in range(int(params.init_lloyd_iterations)):
        _, owner = cKDTree(gen).query(pts)
        mass = np.bincount(owner, weights=rho, minlength=n_end)
        cen = np.empty_like(gen)
        for a in range(3):
            cen[:, a] = np.bincount(owner, weights=rho * pts[:, a], minlength=n_end)
        keep = mass > 0
        cen[keep] /= mass[keep, None]
        cen[~keep] = gen[~keep]
        # centroids outside tissue: the cell's voxel nearest the centroid
        ijk = np.floor(tissue.world_mm_to_voxel(cen * 1e3) + 0.5).astype(np.int64)
        shape = np.asarray(tissue.shape)
        inside = np.all((ijk >= 0) & (ijk < shape), axis=1)
        ok = np.zeros(n_end, bool)
        ok[inside] = tissue.labels[tuple(ijk[inside].T)] > 0
        bad = np.flatnonzero(~ok)
        if bad.size:
            order = np.argsort(owner, kind="stable")
            starts = np.searchsorted(owner[order], np.arange(n_end + 1))
            for g in bad:
                mem = order[starts[g] : starts[g + 1]]
                if mem.size == 0:
                    cen[g] = gen[g]
                    continue
                d2 = np.sum((pts[mem] - cen[g]) ** 2, axis=1)
                cen[g] = pts[mem[np.argmin(d2)]]
        gen = cen
    return np.ascontiguousarray(gen)


# ---------------------------------------------------------------------------------------------
# growth kernel
# ---------------------------------------------------------------------------------------------
@njit_helper
def _point_seg_dist2(px, py, pz, ax, ay, az, bx, by, bz):
    ux = bx - ax
    uy = by - ay
    uz = bz - az
    L2 = ux * ux + uy * uy + uz * uz
    t = 0.0
    if L2 > 0.0:
        t = ((px - ax) * ux + (py - ay) * uy + (pz - az) * uz) / L2
        t = min(max(t, 0.0), 1.0)
    dx = ax + t * ux - px
    dy = ay + t * uy - py
    dz = az + t * uz - pz
    return dx * dx + dy * dy + dz * dz


@njit_helper
def _cell(lo, h, dims, x, y, z):
    i = min(max(int((x - lo[0]) / h), 0), dims[0] - 1)
    j = min(max(int((y - lo[1]) / h), 0), dims[1] - 1)
    k = min(max(int((z - lo[2]) / h), 0), dims[2] - 1)
    return i, j, k


@njit_helper
def _grid_add(head, nxt, lo, h, dims, v, pos):
    i, j, k = _cell(lo, h, dims, pos[v, 0], pos[v, 1], pos[v, 2])
    c = (i * dims[1] + j) * dims[2] + k
    nxt[v] = head[c]
    head[c] = v


@njit_helper
def _gather(head, nxt, lo, h, dims, x, y, z, parent, child, stamp, mark, pool, need):
    """Segments at the nodes of the grid cells around (x, y, z), ring by ring (Chebyshev
    distance in cells) until at least ``need`` are found two rings out. Returns how many."""
    ci, cj, ck = _cell(lo, h, dims, x, y, z)
    count = 0
    rmax = max(dims[0], max(dims[1], dims[2]))
    for r in range(rmax + 1):
        for i in range(ci - r, ci + r + 1):
            if i < 0 or i >= dims[0]:
                continue
            for j in range(cj - r, cj + r + 1):
                if j < 0 or j >= dims[1]:
                    continue
                for k in range(ck - r, ck + r + 1):
                    if k < 0 or k >= dims[2]:
                        continue
                    if max(abs(i - ci), max(abs(j - cj), abs(k - ck))) != r:
                        continue
                    u = head[(i * dims[1] + j) * dims[2] + k]
                    while u >= 0:
                        for e in range(3):
                            s = u if e == 0 else child[u, e - 1]
                            if s > 0 and parent[s] >= 0 and stamp[s] != mark:
                                stamp[s] = mark
                                pool[count] = s
                                count += 1
                        u = nxt[u]
        if count >= need and r >= 2:
            break
    return count


@njit_helper
def _seg_d6(grid, pos, seg_d6, parent, v):
    """D^6 sum of segment parent[v] -> v, cached (the growth never moves a placed node)."""
    if math.isnan(seg_d6[v]):
        p = parent[v]
        seg_d6[v] = line_d6(grid, pos[p, 0], pos[p, 1], pos[p, 2], pos[v, 0], pos[v, 1], pos[v, 2])
    return seg_d6[v]


@njit_kernel
def grow_tree(tree, grid, phys, a_wv, a_o, order, n_cand):
    """Join the terminals of ``tree`` (positions set for the inlet and the terminals) one by
    one, in ``order`` (a permutation of the terminal ids), where each adds the least cost.

    Fills ``parent``, ``child``, ``nterm`` and the bifurcation positions of ``tree`` in place.
    Returns the cost ``A_wv (C_w + C_v) + A_o C_o`` of the grown tree.
    """
    parent = tree.parent
    child = tree.child
    pos = tree.pos
    nterm = tree.nterm
    n = parent.shape[0]
    n_end = n // 2
    wt = phys.w_of_n
    vt = phys.v_of_n
    over = phys.over_of_n
    seg_d6 = np.full(n, np.nan)
    seg_len = np.zeros(n)
    parent[:] = -1
    child[:, :] = -1
    nterm[:] = 0
    # segments present (node ids whose segment parent -> node exists)
    segs = np.empty(n, np.int64)
    n_segs = 0
    cand = np.empty(n_cand, np.int64)
    cand_d = np.empty(n_cand)
    # first bifurcation joins the inlet and the first two terminals
    t0 = order[0]
    t1 = order[1]
    w1 = a_wv * (wt[1] + vt[1])
    w2 = a_wv * (wt[2] + vt[2])
    x, y, z = fermat3(
        pos[0, 0], pos[0, 1], pos[0, 2], w2,
        pos[t0, 0], pos[t0, 1], pos[t0, 2], w1,
        pos[t1, 0], pos[t1, 1], pos[t1, 2], w1,
        (pos[0, 0] + pos[t0, 0] + pos[t1, 0]) / 3.0,
        (pos[0, 1] + pos[t0, 1] + pos[t1, 1]) / 3.0,
        (pos[0, 2] + pos[t0, 2] + pos[t1, 2]) / 3.0,
    )  # fmt: skip
    pos[1, 0] = x
    pos[1, 1] = y
    pos[1, 2] = z
    parent[1] = 0
    child[0, 0] = 1
    child[1, 0] = t0
    child[1, 1] = t1
    parent[t0] = 1
    parent[t1] = 1
    nterm[0] = 2
    nterm[1] = 2
    nterm[t0] = 1
    nterm[t1] = 1
    for v in (1, t0, t1):
        p = parent[v]
        seg_len[v] = seg_length(pos[p, 0], pos[p, 1], pos[p, 2], pos[v, 0], pos[v, 1], pos[v, 2])
        segs[n_segs] = v
        n_segs += 1
    # a uniform grid of the placed nodes, ~4 per cell at the end, for the candidate search
    lo = np.empty(3)
    hi = np.empty(3)
    for a in range(3):
        lo[a] = min(pos[0, a], pos[n_end:, a].min())
        hi[a] = max(pos[0, a], pos[n_end:, a].max())
    vol = max((hi[0] - lo[0]) * (hi[1] - lo[1]) * (hi[2] - lo[2]), 1e-30)
    h = max((vol / max(n / 4.0, 1.0)) ** (1.0 / 3.0), 1e-9)
    dims = np.empty(3, np.int64)
    for a in range(3):
        dims[a] = max(int((hi[a] - lo[a]) / h) + 1, 1)
    grid_head = np.full(dims[0] * dims[1] * dims[2], -1, np.int64)
    grid_next = np.full(n, -1, np.int64)
    stamp = np.full(n, -1, np.int64)
    pool = np.empty(n, np.int64)
    for v in (0, 1, t0, t1):
        _grid_add(grid_head, grid_next, lo, h, dims, v, pos)
    next_bif = 2
    for kk in range(2, n_end):
        t = order[kk]
        tx = pos[t, 0]
        ty = pos[t, 1]
        tz = pos[t, 2]
        # the n_cand segments nearest the new terminal (sorted insertion), among all segments
        # of a small tree, else among those at the nodes of the grid cells around it
        if n_segs <= 8 * n_cand:
            n_pool = n_segs
            pool[:n_segs] = segs[:n_segs]
        else:
            n_pool = _gather(grid_head, grid_next, lo, h, dims, tx, ty, tz, parent, child, stamp,
                             kk, pool, n_cand)  # fmt: skip
        m = 0
        for ii in range(n_pool):
            c = pool[ii]
            p = parent[c]
            d2 = _point_seg_dist2(
                tx, ty, tz, pos[p, 0], pos[p, 1], pos[p, 2], pos[c, 0], pos[c, 1], pos[c, 2]
            )
            if m < n_cand:
                j = m
                m += 1
            elif d2 < cand_d[m - 1]:
                j = m - 1
            else:
                continue
            while j > 0 and cand_d[j - 1] > d2:
                cand_d[j] = cand_d[j - 1]
                cand[j] = cand[j - 1]
                j -= 1
            cand_d[j] = d2
            cand[j] = c
        best = np.inf
        best_c = -1
        bx = 0.0
        by = 0.0
        bz = 0.0
        for ci in range(m):
            c = cand[ci]
            p = parent[c]
            nc = nterm[c]
            wp = a_wv * (wt[nc + 1] + vt[nc + 1])
            wc = a_wv * (wt[nc] + vt[nc])
            x, y, z = fermat3(
                pos[p, 0], pos[p, 1], pos[p, 2], wp,
                pos[c, 0], pos[c, 1], pos[c, 2], wc,
                tx, ty, tz, w1,
                (pos[p, 0] + pos[c, 0] + tx) / 3.0,
                (pos[p, 1] + pos[c, 1] + ty) / 3.0,
                (pos[p, 2] + pos[c, 2] + tz) / 3.0,
            )  # fmt: skip
            lp = seg_length(pos[p, 0], pos[p, 1], pos[p, 2], x, y, z)
            lc = seg_length(pos[c, 0], pos[c, 1], pos[c, 2], x, y, z)
            lt = seg_length(tx, ty, tz, x, y, z)
            dc = wp * lp + wc * lc + w1 * lt - wc * seg_len[c]
            if a_o > 0.0:
                if over[nc + 1]:
                    dc += a_o * line_d6(grid, pos[p, 0], pos[p, 1], pos[p, 2], x, y, z)
                if over[nc]:
                    dc += a_o * (
                        line_d6(grid, x, y, z, pos[c, 0], pos[c, 1], pos[c, 2])
                        - _seg_d6(grid, pos, seg_d6, parent, c)
                    )
                if over[1]:
                    dc += a_o * line_d6(grid, x, y, z, tx, ty, tz)
            if dc >= best:
                continue
            # one more terminal through every segment upstream of p
            s = p
            while s > 0 and dc < best:
                ns = nterm[s]
                dc += a_wv * seg_len[s] * (wt[ns + 1] + vt[ns + 1] - wt[ns] - vt[ns])
                if a_o > 0.0 and over[ns + 1] and not over[ns]:
                    dc += a_o * _seg_d6(grid, pos, seg_d6, parent, s)
                s = parent[s]
            if dc < best:
                best = dc
                best_c = c
                bx = x
                by = y
                bz = z
        # join t to segment parent[c] -> c through the new bifurcation b
        c = best_c
        p = parent[c]
        b = next_bif
        next_bif += 1
        pos[b, 0] = bx
        pos[b, 1] = by
        pos[b, 2] = bz
        if child[p, 0] == c:
            child[p, 0] = b
        else:
            child[p, 1] = b
        parent[b] = p
        child[b, 0] = c
        child[b, 1] = t
        parent[c] = b
        parent[t] = b
        nterm[t] = 1
        nterm[b] = nterm[c] + 1
        s = p
        while s >= 0:
            nterm[s] += 1
            s = parent[s]
        seg_len[b] = seg_length(pos[p, 0], pos[p, 1], pos[p, 2], bx, by, bz)
        seg_len[c] = seg_length(bx, by, bz, pos[c, 0], pos[c, 1], pos[c, 2])
        seg_len[t] = seg_length(bx, by, bz, tx, ty, tz)
        seg_d6[b] = np.nan
        seg_d6[c] = np.nan
        seg_d6[t] = np.nan
        segs[n_segs] = b
        segs[n_segs + 1] = t
        n_segs += 2
        _grid_add(grid_head, grid_next, lo, h, dims, b, pos)
        _grid_add(grid_head, grid_next, lo, h, dims, t, pos)
    # the first bifurcation must be the inlet's child (no swap can move it)
    r = child[0, 0]
    if r != 1:
        _relabel(tree, r, 1)
    total = 0.0
    for v in range(1, n):
        ns = nterm[v]
        p = parent[v]
        ln = seg_length(pos[p, 0], pos[p, 1], pos[p, 2], pos[v, 0], pos[v, 1], pos[v, 2])
        total += a_wv * ln * (wt[ns] + vt[ns])
        if a_o > 0.0 and over[ns]:
            total += a_o * line_d6(
                grid, pos[p, 0], pos[p, 1], pos[p, 2], pos[v, 0], pos[v, 1], pos[v, 2]
            )
    return total


@njit_helper
def _relabel(tree, u, v):
    """Exchange the ids of bifurcations u and v (every reference to either)."""
    parent = tree.parent
    child = tree.child
    for w in (parent[u], parent[v], child[u, 0], child[u, 1], child[v, 0], child[v, 1]):
        if w < 0:
            continue
        if parent[w] == u:
            parent[w] = -3
        elif parent[w] == v:
            parent[w] = -4
        for k in range(2):
            if child[w, k] == u:
                child[w, k] = -3
            elif child[w, k] == v:
                child[w, k] = -4
    for k in range(3):
        tmp = tree.pos[u, k]
        tree.pos[u, k] = tree.pos[v, k]
        tree.pos[v, k] = tmp
    pu = parent[u]
    parent[u] = parent[v]
    parent[v] = pu
    for k in range(2):
        tmp = child[u, k]
        child[u, k] = child[v, k]
        child[v, k] = tmp
    tmp = tree.nterm[u]
    tree.nterm[u] = tree.nterm[v]
    tree.nterm[v] = tmp
    n = parent.shape[0]
    for w in range(n):
        if parent[w] == -3:
            parent[w] = v
        elif parent[w] == -4:
            parent[w] = u
        for k in range(2):
            if child[w, k] == -3:
                child[w, k] = v
            elif child[w, k] == -4:
                child[w, k] = u


def constructive_tree(tissue: Tissue, root_m, params, grid, phys, gen) -> tuple[TreeArrays, float]:
    """The constructive initial tree: :func:`supply_centres`, then :func:`grow_tree`.

    ``gen`` (numpy Generator) draws the initial generators and the joining order.
    Returns the tree and its cost ``A_wv (C_w + C_v) + A_o C_o``.
    """
    n_end = params.n_end
    n = 2 * n_end
    tree = TreeArrays(
        np.full(n, -1, np.int32),
        np.full((n, 2), -1, np.int32),
        np.zeros((n, 3)),
        np.zeros(n, np.int32),
    )
    tree.pos[0] = np.asarray(root_m, float)
    tree.pos[n_end:] = supply_centres(tissue, params, n_end, gen)
    order = (n_end + gen.permutation(n_end)).astype(np.int64)
    total = grow_tree(tree, grid, phys.tables, params.a_wv, params.a_o, order,
                      int(params.cco_candidates))  # fmt: skip
    return tree, float(total)
