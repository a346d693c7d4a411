"""Numba kernels of the SAVO engine: geometry, incremental cost changes and the paper's moves.

Data travel in three NamedTuples of contiguous arrays (see :mod:`savo_gui.core.state`):

- ``tree``:  ``parent`` int32[N], ``child`` int32[N, 2], ``pos`` float64[N, 3] (world metres),
  ``nterm`` int32[N] (terminals downstream of each node; the inlet holds N_end).
- ``grid``:  ``labels`` int8[I, J, K], ``d6`` float64[I, J, K] (D^6, D in metres), ``m``
  float64[3, 3] and ``t`` float64[3] (index -> world metres), ``minv``/``tinv`` (world metres ->
  index), ``reach`` float64[3] (index units per metre along each index axis).
- ``cache``: per-segment ``seg_len`` and ``seg_d6`` float64[N] (segment parent -> node), per
  terminal ``term_r`` float64[N] (supply-sphere radius), and ``bcount`` int32[I, J, K] (how many
  supply spheres hold each tissue voxel's centre).

Physics lives in tables indexed by a segment's downstream terminal count n (``phys``):
``w_of_n[n] = 8 mu f^2 / (pi r^4)`` and ``v_of_n[n] = m_b pi r^2`` per metre of vessel,
``over_of_n[n] = r > R_ex``, with f = n f_term and r = (f / eps)^(1/gamma).

Node 0 is the fixed inlet; nodes 1 .. N_end-1 are bifurcations and N_end .. 2 N_end-1 terminals.
Every kernel here has a plain-numpy twin in :mod:`savo_gui.core.reference` that tests compare
it with. The Metropolis loop is :func:`savo_gui.core.loop.anneal`; the proposals beyond the
paper's are in :mod:`savo_gui.core.moves`.
"""

from __future__ import annotations

import math

import numpy as np

from ._config import njit_helper, njit_kernel
from .registry import MOVES, N_KINDS, PROPOSALS
from .rng import randbelow

# The engine state's scalars, named: each array's slots are the order of its names, the
# constants below are derived from the names, and checkpoints store the names beside the values
# (Annealer.state_dict). Add a scalar by adding its name (and a constant if a kernel uses it).
#: float scalars of the annealer state (array ``fs``)
#: ``C_o_max``: no move is accepted that would take C_o above it (Params.exclusion_ceiling;
#: +inf when off)
FS_NAMES = ("T", "alpha", "C_w", "C_v", "C_o", "best_C_w", "best_C_v", "best_C_o", "C_o_max")
F_T, F_ALPHA, F_CW, F_CV, F_CO, F_BCW, F_BCV, F_BCO, F_COMAX = range(len(FS_NAMES))
#: float scalars a checkpoint written before they existed lacks, and the value they take
FS_DEFAULTS = {"C_o_max": math.inf}
N_FS = len(FS_NAMES)
#: integer scalars of the annealer state (array ``xs``); ``n_dirty`` counts the nodes changed
#: since the best snapshot was last brought up to date
XS_NAMES = ("step", "C_s", "best_C_s", "best_step", "at_best", "steps_total", "n_dirty")
X_STEP, X_CS, X_BCS, X_BSTEP, X_ATBEST, X_STEPS_TOTAL, X_NDIRTY = range(len(XS_NAMES))
N_XS = len(XS_NAMES)
#: rows of the per-kind counters (array ``counts``, int64[2, N_KINDS], columns = MOVES)
COUNT_NAMES = ("proposed", "accepted")
C_PROPOSED, C_ACCEPTED = 0, 1
#: physical scalars (array ``ps``, rebuilt from the parameters; never checkpointed)
PS_NAMES = ("A_wv", "A_o", "A_s", "r_grey", "r_white", "relax", "aim_reach")
P_AWV, P_AO, P_AS, P_RGREY, P_RWHITE, P_RELAX, P_AIM_REACH = range(len(PS_NAMES))
P_CUMW = len(PS_NAMES)  # N_KINDS cumulative move weights follow
P_STEP = P_CUMW + N_KINDS  # N_KINDS maximum displacements (m) of the cube proposal follow
N_PS = P_STEP + N_KINDS

#: per kind (the order of registry.MOVES): its target and its proposal's number
KIND_TARGET = np.array([m.target for m in MOVES], np.int64)
KIND_PROPOSAL = np.array([PROPOSALS.index(m.proposal) for m in MOVES], np.int64)
#: per kind: 1 if the schedule probes evaluate it (it cannot change the supply term)
KIND_PROBED = np.array([0 if m.changes_supply else 1 for m in MOVES], np.int64)


# ---------------------------------------------------------------------------------------------
# geometry
# ---------------------------------------------------------------------------------------------
@njit_helper
def to_index(grid, x, y, z):
    mi = grid.minv
    ti = grid.tinv
    return (
        mi[0, 0] * x + mi[0, 1] * y + mi[0, 2] * z + ti[0],
        mi[1, 0] * x + mi[1, 1] * y + mi[1, 2] * z + ti[1],
        mi[2, 0] * x + mi[2, 1] * y + mi[2, 2] * z + ti[2],
    )


@njit_helper
def in_box(grid, x, y, z):
    """Whether a world point (m) lies in the grid's box [-1/2, dim - 1/2] in index space."""
    a, b, c = to_index(grid, x, y, z)
    s = grid.labels.shape
    return (
        a >= -0.5
        and b >= -0.5
        and c >= -0.5
        and a <= s[0] - 0.5
        and b <= s[1] - 0.5
        and c <= s[2] - 0.5
    )


@njit_helper
def label_at(grid, x, y, z):
    """Label of the voxel whose centre is nearest the world point (0 outside the grid)."""
    a, b, c = to_index(grid, x, y, z)
    i = int(math.floor(a + 0.5))
    j = int(math.floor(b + 0.5))
    k = int(math.floor(c + 0.5))
    s = grid.labels.shape
    if i < 0 or j < 0 or k < 0 or i >= s[0] or j >= s[1] or k >= s[2]:
        return 0
    return int(grid.labels[i, j, k])


@njit_helper
def seg_length(px, py, pz, qx, qy, qz):
    dx = px - qx
    dy = py - qy
    dz = pz - qz
    return math.sqrt(dx * dx + dy * dy + dz * dz)


@njit_helper
def node_len(pos, u, v):
    return seg_length(pos[u, 0], pos[u, 1], pos[u, 2], pos[v, 0], pos[v, 1], pos[v, 2])


@njit_helper
def node_d6(grid, pos, u, v):
    """D^6 sum of the segment from node u to node v."""
    return line_d6(grid, pos[u, 0], pos[u, 1], pos[u, 2], pos[v, 0], pos[v, 1], pos[v, 2])


@njit_helper
def line_d6(grid, px, py, pz, qx, qy, qz):
    """Sum of D^6 over the voxels a straight segment p -> q (world m) passes through.

    Amanatides & Woo (1987) traversal in index space, where voxel i spans [i - 1/2, i + 1/2].
    Voxels outside the grid contribute nothing.
    """
    a0, a1, a2 = to_index(grid, px, py, pz)
    b0, b1, b2 = to_index(grid, qx, qy, qz)
    s0, s1, s2 = grid.labels.shape
    # shift so that voxel i spans [i, i + 1)
    a0 += 0.5
    a1 += 0.5
    a2 += 0.5
    b0 += 0.5
    b1 += 0.5
    b2 += 0.5
    i = int(math.floor(a0))
    j = int(math.floor(a1))
    k = int(math.floor(a2))
    ie = int(math.floor(b0))
    je = int(math.floor(b1))
    ke = int(math.floor(b2))
    d0 = b0 - a0
    d1 = b1 - a1
    d2 = b2 - a2
    inf = np.inf
    si = 1 if d0 > 0 else -1
    sj = 1 if d1 > 0 else -1
    sk = 1 if d2 > 0 else -1
    if d0 != 0.0:
        tdi = abs(1.0 / d0)
        tmi = ((i + 1 - a0) if d0 > 0 else (a0 - i)) * tdi
    else:
        tdi = inf
        tmi = inf
    if d1 != 0.0:
        tdj = abs(1.0 / d1)
        tmj = ((j + 1 - a1) if d1 > 0 else (a1 - j)) * tdj
    else:
        tdj = inf
        tmj = inf
    if d2 != 0.0:
        tdk = abs(1.0 / d2)
        tmk = ((k + 1 - a2) if d2 > 0 else (a2 - k)) * tdk
    else:
        tdk = inf
        tmk = inf
    ni = abs(ie - i)
    nj = abs(je - j)
    nk = abs(ke - k)
    d6 = grid.d6
    total = 0.0
    while True:
        if 0 <= i < s0 and 0 <= j < s1 and 0 <= k < s2:
            total += d6[i, j, k]
        if ni == 0 and nj == 0 and nk == 0:
            break
        # step along the axis whose boundary comes first, among axes with steps left
        ti = tmi if ni > 0 else inf
        tj = tmj if nj > 0 else inf
        tk = tmk if nk > 0 else inf
        if ti <= tj and ti <= tk:
            i += si
            tmi += tdi
            ni -= 1
        elif tj <= tk:
            j += sj
            tmj += tdj
            nj -= 1
        else:
            k += sk
            tmk += tdk
            nk -= 1
    return total


@njit_helper
def supply_cost(b):
    """s(b): 10 for an unsupplied voxel, (b - 1)^2 otherwise (paper, Blood Supply Penalty)."""
    if b == 0:
        return 10
    return (b - 1) * (b - 1)


@njit_helper
def sphere_add(grid, bcount, x, y, z, r, sign):
    """Add (sign=+1) or remove (sign=-1) one supply sphere; return the change of C_s."""
    c0, c1, c2 = to_index(grid, x, y, z)
    h0 = r * grid.reach[0]
    h1 = r * grid.reach[1]
    h2 = r * grid.reach[2]
    s = grid.labels.shape
    i0 = max(int(math.ceil(c0 - h0)), 0)
    i1 = min(int(math.floor(c0 + h0)), s[0] - 1)
    j0 = max(int(math.ceil(c1 - h1)), 0)
    j1 = min(int(math.floor(c1 + h1)), s[1] - 1)
    k0 = max(int(math.ceil(c2 - h2)), 0)
    k1 = min(int(math.floor(c2 + h2)), s[2] - 1)
    m = grid.m
    t = grid.t
    r2 = r * r
    labels = grid.labels
    delta = 0
    for i in range(i0, i1 + 1):
        for j in range(j0, j1 + 1):
            for k in range(k0, k1 + 1):
                if labels[i, j, k] == 0:
                    continue
                wx = m[0, 0] * i + m[0, 1] * j + m[0, 2] * k + t[0] - x
                wy = m[1, 0] * i + m[1, 1] * j + m[1, 2] * k + t[1] - y
                wz = m[2, 0] * i + m[2, 1] * j + m[2, 2] * k + t[2] - z
                if wx * wx + wy * wy + wz * wz <= r2:
                    b = bcount[i, j, k]
                    delta += supply_cost(b + sign) - supply_cost(b)
                    bcount[i, j, k] = b + sign
    return delta


@njit_helper
def _in_sphere(m, t, i, j, k, x, y, z, r2):
    wx = m[0, 0] * i + m[0, 1] * j + m[0, 2] * k + t[0] - x
    wy = m[1, 0] * i + m[1, 1] * j + m[1, 2] * k + t[1] - y
    wz = m[2, 0] * i + m[2, 1] * j + m[2, 2] * k + t[2] - z
    return wx * wx + wy * wy + wz * wz <= r2


@njit_helper
def sphere_move_delta(grid, bcount, ox, oy, oz, orad, nx, ny, nz, nrad):
    """Change of C_s if one sphere moved from (o, orad) to (n, nrad); bcount is not changed."""
    m = grid.m
    t = grid.t
    s = grid.labels.shape
    labels = grid.labels
    or2 = orad * orad
    nr2 = nrad * nrad
    delta = 0
    for pas in range(2):
        if pas == 0:
            cx, cy, cz, r, r2 = ox, oy, oz, orad, or2
        else:
            cx, cy, cz, r, r2 = nx, ny, nz, nrad, nr2
        c0, c1, c2 = to_index(grid, cx, cy, cz)
        h0 = r * grid.reach[0]
        h1 = r * grid.reach[1]
        h2 = r * grid.reach[2]
        i0 = max(int(math.ceil(c0 - h0)), 0)
        i1 = min(int(math.floor(c0 + h0)), s[0] - 1)
        j0 = max(int(math.ceil(c1 - h1)), 0)
        j1 = min(int(math.floor(c1 + h1)), s[1] - 1)
        k0 = max(int(math.ceil(c2 - h2)), 0)
        k1 = min(int(math.floor(c2 + h2)), s[2] - 1)
        for i in range(i0, i1 + 1):
            for j in range(j0, j1 + 1):
                for k in range(k0, k1 + 1):
                    if labels[i, j, k] == 0:
                        continue
                    if not _in_sphere(m, t, i, j, k, cx, cy, cz, r2):
                        continue
                    b = bcount[i, j, k]
                    if pas == 0:
                        if not _in_sphere(m, t, i, j, k, nx, ny, nz, nr2):
                            delta += supply_cost(b - 1) - supply_cost(b)
                    else:
                        if not _in_sphere(m, t, i, j, k, ox, oy, oz, or2):
                            delta += supply_cost(b + 1) - supply_cost(b)
    return delta


@njit_helper
def terminal_radius(ps, label):
    if label == 2:
        return ps[P_RWHITE]
    return ps[P_RGREY]


# ---------------------------------------------------------------------------------------------
# full recomputation (fast twin of reference.full_cost, used at start and at checkpoints)
# ---------------------------------------------------------------------------------------------
@njit_kernel
def recount_nterm(parent, child, nterm):
    """Recompute downstream terminal counts from the topology (children before parents)."""
    n = parent.shape[0]
    order = np.empty(n, np.int64)
    head = 0
    for v in range(n):  # the inlets (one, node 0, in the paper's tree)
        if parent[v] < 0:
            order[head] = v
            head += 1
    idx = 0
    while idx < head:  # breadth-first from the inlets
        v = order[idx]
        idx += 1
        for c in range(2):
            w = child[v, c]
            if w >= 0:
                order[head] = w
                head += 1
    if head != n:
        return False
    for ii in range(n - 1, -1, -1):
        v = order[ii]
        if child[v, 0] < 0 and child[v, 1] < 0:
            nterm[v] = 1
        else:
            s = 0
            for c in range(2):
                if child[v, c] >= 0:
                    s += nterm[child[v, c]]
            nterm[v] = s
    return True


@njit_kernel
def rebuild_cache(tree, grid, cache, phys, ps, n_end):
    """Recompute every cached per-segment value and the sphere counts from scratch.

    Returns (C_w, C_v, C_o, C_s).
    """
    n = tree.parent.shape[0]
    cw = 0.0
    cv = 0.0
    co = 0.0
    for i in range(n):
        p = tree.parent[i]
        if p < 0:  # an inlet: no segment ends at it
            cache.seg_len[i] = 0.0
            cache.seg_d6[i] = 0.0
            continue
        cache.seg_len[i] = node_len(tree.pos, p, i)
        if phys.over_of_n[tree.nterm[i]]:
            cache.seg_d6[i] = node_d6(grid, tree.pos, p, i)
        else:
            cache.seg_d6[i] = np.nan  # computed lazily if the segment ever widens
    # sums in node order (pairwise-free, but identical wherever recomputed this way)
    for i in range(1, n):
        if tree.parent[i] < 0:
            continue
        nt = tree.nterm[i]
        cw += cache.seg_len[i] * phys.w_of_n[nt]
        cv += cache.seg_len[i] * phys.v_of_n[nt]
        if phys.over_of_n[nt]:
            co += cache.seg_d6[i]
    cache.bcount[:] = 0
    ntis = 0
    labels = grid.labels
    for i in range(labels.shape[0]):
        for j in range(labels.shape[1]):
            for k in range(labels.shape[2]):
                if labels[i, j, k] > 0:
                    ntis += 1
    cs = 10 * ntis
    for v in range(n_end, n):
        x, y, z = tree.pos[v, 0], tree.pos[v, 1], tree.pos[v, 2]
        r = terminal_radius(ps, label_at(grid, x, y, z))
        cache.term_r[v] = r
        cs += sphere_add(grid, cache.bcount, x, y, z, r, 1)
    return cw, cv, co, cs


@njit_kernel
def supply_counts(labels, bcount):
    """(tissue voxels, those no supply sphere holds, those two or more hold).

    The last two are the parts of C_s (paper, Blood Supply Penalty): 10 per voxel of the first,
    (b - 1)^2 per voxel of the second. Reads the sphere counts only, branch-free (about 0.1 ms
    for the demo's 3e5 voxels)."""
    lab = labels.ravel()
    cnt = bcount.ravel()
    tissue = 0
    uncovered = 0
    overlap = 0
    for i in range(lab.size):
        t = lab[i] > 0
        b = cnt[i]
        tissue += t
        uncovered += t & (b == 0)
        overlap += t & (b > 1)
    return tissue, uncovered, overlap


# ---------------------------------------------------------------------------------------------
# topology helpers
# ---------------------------------------------------------------------------------------------
#: the terminal count of "above an inlet" (the virtual node -1 joining a forest's trees): more
#: than any node holds, so the climbs below stop there whichever tree they started in
ABOVE_INLETS = 2**31 - 1


@njit_helper
def n_inlets(phys):
    """The number of inlets K (nodes 0..K-1; one in the paper's tree)."""
    return phys.inlet_fixed.shape[0]


@njit_helper
def nterm_of(nterm, x):
    """Terminals downstream of node x; ABOVE_INLETS for x = -1 (above the inlets)."""
    return nterm[x] if x >= 0 else ABOVE_INLETS


@njit_helper
def inlet_of(parent, v):
    """The inlet whose tree holds node v."""
    while parent[v] >= 0:
        v = parent[v]
    return v


@njit_helper
def any_prescribed(phys):
    """Whether some inlet keeps its terminal count (a prescribed flow)."""
    fixed = phys.inlet_fixed
    for k in range(fixed.shape[0]):
        if fixed[k] != 0:
            return True
    return False


@njit_helper
def swap_keeps_prescribed(tree, phys, a, b):
    """Whether swapping the parents of a and b leaves every prescribed inlet's terminal count
    as it is (always, unless the swap moves terminals between two trees). Callers ask only
    when :func:`any_prescribed` (once per run of the loop, not per swap)."""
    fixed = phys.inlet_fixed
    if fixed.shape[0] == 1 or tree.nterm[a] == tree.nterm[b]:
        return True
    ia = inlet_of(tree.parent, a)
    ib = inlet_of(tree.parent, b)
    if ia == ib:
        return True
    return fixed[ia] == 0 and fixed[ib] == 0


@njit_helper
def is_ancestor(parent, nterm, u, v):
    """Whether u is upstream of v (u != v). Ancestors hold strictly more terminals."""
    nu = nterm[u]
    x = v
    while x >= 0 and nterm[x] < nu:
        x = parent[x]
    return x == u


@njit_helper
def valid_pair(parent, nterm, a, b):
    if a == b:
        return False
    if nterm[a] == nterm[b]:
        return True
    if nterm[a] > nterm[b]:
        return not is_ancestor(parent, nterm, a, b)
    return not is_ancestor(parent, nterm, b, a)


@njit_helper
def lca(parent, nterm, x, y):
    """The lowest common ancestor of x and y; -1 when they lie in two inlets' trees."""
    while x != y:
        nx = nterm_of(nterm, x)
        ny = nterm_of(nterm, y)
        if nx < ny:
            x = parent[x]
        elif ny < nx:
            y = parent[y]
        else:
            x = parent[x]
            y = parent[y]
    return x


@njit_helper
def relink(tree, a, b):
    """Swap the parents of a and b (they must be a valid pair) and fix the child slots."""
    parent = tree.parent
    child = tree.child
    pa = parent[a]
    pb = parent[b]
    ca = 0 if child[pa, 0] == a else 1
    cb = 0 if child[pb, 0] == b else 1
    child[pa, ca] = b
    child[pb, cb] = a
    parent[a] = pb
    parent[b] = pa


@njit_helper
def apply_swap_topology(tree, a, b):
    """Swap parents of a and b, updating nterm along the two paths; no cost bookkeeping."""
    parent = tree.parent
    nterm = tree.nterm
    pa = parent[a]
    pb = parent[b]
    if pa == pb:
        return
    dn = nterm[b] - nterm[a]
    # climb to the lowest common ancestor, updating counts on the way (one pass; each
    # node is compared before it is changed)
    x = pa
    y = pb
    while x != y:  # in two trees, both climbs end above their inlets (-1)
        nx = nterm_of(nterm, x)
        ny = nterm_of(nterm, y)
        if nx < ny:
            nterm[x] = nx + dn
            x = parent[x]
        elif ny < nx:
            nterm[y] = ny - dn
            y = parent[y]
        else:
            nterm[x] = nx + dn
            nterm[y] = ny - dn
            x = parent[x]
            y = parent[y]
    relink(tree, a, b)


@njit_kernel
def random_swaps(tree, rng, n_swaps):
    """Randomise the topology with n_swaps valid swap moves (initialisation, step 4) of the
    tree of the inlet node 0."""
    n = tree.parent.shape[0]
    for _ in range(n_swaps):
        while True:
            a = 1 + randbelow(rng, n - 1)
            b = 1 + randbelow(rng, n - 1)
            if valid_pair(tree.parent, tree.nterm, a, b):
                break
        apply_swap_topology(tree, a, b)


# ---------------------------------------------------------------------------------------------
# moves: each returns the per-term deltas and, if told to, applies the move
# ---------------------------------------------------------------------------------------------
@njit_helper
def eval_node_move(tree, grid, cache, phys, v, nx, ny, nz, out):
    """Cost changes if node v moved to (nx, ny, nz): out = [dCw, dCv, dCo, l_own, d6_own,
    l_c0, d6_c0, l_c1, d6_c1] (the new segment values, for the commit). A segment's D^6 sum
    is only computed while the segment is wider than R_ex (NaN otherwise)."""
    pos = tree.pos
    dcw = 0.0
    dcv = 0.0
    dco = 0.0
    p = tree.parent[v]
    nt = tree.nterm[v]
    px, py, pz = pos[p, 0], pos[p, 1], pos[p, 2]
    ln = seg_length(nx, ny, nz, px, py, pz)
    d6 = np.nan
    dl = ln - cache.seg_len[v]
    dcw += dl * phys.w_of_n[nt]
    dcv += dl * phys.v_of_n[nt]
    if phys.over_of_n[nt]:
        d6 = line_d6(grid, px, py, pz, nx, ny, nz)
        dco += d6 - cache.seg_d6[v]
    out[3] = ln
    out[4] = d6
    for c in range(2):
        w = tree.child[v, c]
        if w < 0:
            continue
        nt = tree.nterm[w]
        wx, wy, wz = pos[w, 0], pos[w, 1], pos[w, 2]
        ln = seg_length(wx, wy, wz, nx, ny, nz)
        d6 = np.nan
        dl = ln - cache.seg_len[w]
        dcw += dl * phys.w_of_n[nt]
        dcv += dl * phys.v_of_n[nt]
        if phys.over_of_n[nt]:
            d6 = line_d6(grid, nx, ny, nz, wx, wy, wz)
            dco += d6 - cache.seg_d6[w]
        out[5 + 2 * c] = ln
        out[6 + 2 * c] = d6
    out[0] = dcw
    out[1] = dcv
    out[2] = dco


@njit_helper
def commit_node_move(tree, cache, v, nx, ny, nz, out):
    tree.pos[v, 0] = nx
    tree.pos[v, 1] = ny
    tree.pos[v, 2] = nz
    cache.seg_len[v] = out[3]
    cache.seg_d6[v] = out[4]
    for c in range(2):
        w = tree.child[v, c]
        if w >= 0:
            cache.seg_len[w] = out[5 + 2 * c]
            cache.seg_d6[w] = out[6 + 2 * c]


@njit_helper
def eval_swap(tree, grid, cache, phys, a, b, out):
    """Cost changes if a and b (a valid pair) swapped parents: out = [dCw, dCv, dCo,
    l_a, d6_a, l_b, d6_b]."""
    parent = tree.parent
    nterm = tree.nterm
    pa = parent[a]
    pb = parent[b]
    dcw = 0.0
    dcv = 0.0
    dco = 0.0
    if pa == pb:
        out[:] = 0.0
        out[3] = cache.seg_len[a]
        out[4] = cache.seg_d6[a]
        out[5] = cache.seg_len[b]
        out[6] = cache.seg_d6[b]
        return
    dn = nterm[b] - nterm[a]
    # climb from both parents to their lowest common ancestor in one pass (the node with
    # fewer terminals cannot be the ancestor); the counts on the way change by -+dn
    x = pa
    y = pb
    while x != y:  # in two trees, both climbs end above their inlets (-1)
        nx_ = nterm_of(nterm, x)
        ny_ = nterm_of(nterm, y)
        for side in range(2):
            if side == 0:
                if nx_ > ny_:
                    continue
                z = x
                n0 = nx_
                n1 = nx_ + dn
            else:
                if ny_ > nx_:
                    continue
                z = y
                n0 = ny_
                n1 = ny_ - dn
            ln = cache.seg_len[z]
            dcw += ln * (phys.w_of_n[n1] - phys.w_of_n[n0])
            dcv += ln * (phys.v_of_n[n1] - phys.v_of_n[n0])
            o0 = phys.over_of_n[n0]
            o1 = phys.over_of_n[n1]
            if o1 and not o0:
                if math.isnan(cache.seg_d6[z]):
                    # geometry of z does not change in a swap: cache its value now
                    cache.seg_d6[z] = node_d6(grid, tree.pos, parent[z], z)
                dco += cache.seg_d6[z]
            elif o0 and not o1:
                dco -= cache.seg_d6[z]
        if nx_ <= ny_:
            x = parent[x]
        if ny_ <= nx_:
            y = parent[y]
    # the two moved segments keep their flow but change their geometry
    for side in range(2):
        v = a if side == 0 else b
        newp = pb if side == 0 else pa
        nt = nterm[v]
        ln = node_len(tree.pos, newp, v)
        d6 = np.nan
        dl = ln - cache.seg_len[v]
        dcw += dl * phys.w_of_n[nt]
        dcv += dl * phys.v_of_n[nt]
        if phys.over_of_n[nt]:
            d6 = node_d6(grid, tree.pos, newp, v)
            dco += d6 - cache.seg_d6[v]
        out[3 + 2 * side] = ln
        out[4 + 2 * side] = d6
    out[0] = dcw
    out[1] = dcv
    out[2] = dco


@njit_helper
def commit_swap(tree, cache, a, b, out):
    if tree.parent[a] == tree.parent[b]:
        return
    apply_swap_topology(tree, a, b)
    cache.seg_len[a] = out[3]
    cache.seg_d6[a] = out[4]
    cache.seg_len[b] = out[5]
    cache.seg_d6[b] = out[6]


# ---------------------------------------------------------------------------------------------
# single moves for tests and tools (apply unconditionally; return the per-term deltas)
# ---------------------------------------------------------------------------------------------
@njit_kernel
def force_node_move(tree, grid, cache, phys, ps, fs, xs, v, nx, ny, nz, n_end):
    """Apply a node move regardless of cost; return (dCw, dCv, dCo, dCs) or None-like flag."""
    out = np.empty(9)
    res = np.zeros(5)
    if v >= n_end:
        lab = label_at(grid, nx, ny, nz)
        if lab == 0:
            return res
        nr = terminal_radius(ps, lab)
    else:
        if not in_box(grid, nx, ny, nz):
            return res
        nr = 0.0
    eval_node_move(tree, grid, cache, phys, v, nx, ny, nz, out)
    ds = 0
    if v >= n_end:
        ds = sphere_move_delta(
            grid,
            cache.bcount,
            tree.pos[v, 0],
            tree.pos[v, 1],
            tree.pos[v, 2],
            cache.term_r[v],
            nx,
            ny,
            nz,
            nr,
        )
        d1 = sphere_add(
            grid, cache.bcount, tree.pos[v, 0], tree.pos[v, 1], tree.pos[v, 2], cache.term_r[v], -1
        )
        d2 = sphere_add(grid, cache.bcount, nx, ny, nz, nr, 1)
        res[4] = d1 + d2  # applied change, must equal the evaluated one
        cache.term_r[v] = nr
    commit_node_move(tree, cache, v, nx, ny, nz, out)
    fs[F_CW] += out[0]
    fs[F_CV] += out[1]
    fs[F_CO] += out[2]
    xs[X_CS] += ds
    res[0] = 1.0
    res[1] = out[0]
    res[2] = out[1]
    res[3] = ds
    return res


@njit_kernel
def force_swap(tree, grid, cache, phys, fs, a, b):
    out = np.empty(9)
    if not valid_pair(tree.parent, tree.nterm, a, b):
        return False
    eval_swap(tree, grid, cache, phys, a, b, out)
    commit_swap(tree, cache, a, b, out)
    fs[F_CW] += out[0]
    fs[F_CV] += out[1]
    fs[F_CO] += out[2]
    return True
