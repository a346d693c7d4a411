"""The slow, obviously correct twin of the cost function: plain numpy, straight from the paper.

Nothing here shares code with the kernels. It recomputes everything from a tree (parent
array + positions in metres), a tissue and the parameters: topology -> terminal counts ->
flows -> radii -> the four cost terms. Tests compare every incremental update with it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..model.forest import inlet_of_nodes
from .params import Params
from .tissue import GREY, WHITE, Tissue

__all__ = ["ReferenceCost", "InletCost", "full_cost", "terminal_counts", "segment_voxels"]


@dataclass(frozen=True)
class InletCost:
    """One inlet's tree: its terminals and its segments' shares of C_w, C_v and C_o."""

    n_terminals: int
    c_w: float
    c_v: float
    c_o: float


@dataclass
class ReferenceCost:
    c_w: float
    c_v: float
    c_o: float
    c_s: int
    uncovered_voxels: int
    terminals_outside_tissue: int
    #: tissue voxels held by two or more supply spheres
    overlap_voxels: int = 0
    #: the segments' blood volume, sum of pi r^2 L (m^3; C_v is m_b times it)
    blood_volume_m3: float = 0.0
    #: per inlet (in node order of the inlets; one for the paper's tree)
    per_inlet: tuple = ()
    #: b of every voxel (int64, the tissue's shape): how many supply spheres hold its centre
    supply_count: np.ndarray | None = None

    def supply_penalty(self, labels: np.ndarray) -> np.ndarray:
        """Each voxel's part of C_s (10 uncovered, (b - 1)^2 covered; 0 outside tissue)."""
        b = self.supply_count
        return np.where(labels > 0, np.where(b == 0, 10, (b - 1) ** 2), 0)

    def total(self, p: Params) -> float:
        return p.a_wv * (self.c_w + self.c_v) + p.a_o * self.c_o + p.a_s * self.c_s


def terminal_counts(parent: np.ndarray) -> np.ndarray:
    """Terminals downstream of every node, by walking from each terminal to the root."""
    parent = np.asarray(parent)
    n = parent.size
    has_child = np.zeros(n, bool)
    has_child[parent[parent >= 0]] = True
    counts = np.zeros(n, np.int64)
    for t in np.flatnonzero(~has_child):
        x = t
        while x >= 0:  # paper, outline step 5: add f_term to every node visited
            counts[x] += 1
            x = parent[x]
    return counts


def segment_voxels(p_idx: np.ndarray, q_idx: np.ndarray, shape) -> np.ndarray:
    """Every voxel whose cube [i - 1/2, i + 1/2]^3 the segment p -> q (index coords) meets.

    Slab test (Liang-Barsky clipping of the segment against each candidate voxel's box),
    vectorised over the segment's bounding box of voxels.
    """
    lo = np.maximum(np.floor(np.minimum(p_idx, q_idx) + 0.5).astype(int), 0)
    hi = np.minimum(np.floor(np.maximum(p_idx, q_idx) + 0.5).astype(int), np.asarray(shape) - 1)
    if np.any(hi < lo):
        return np.zeros((0, 3), int)
    g = np.stack(
        np.meshgrid(*[np.arange(lo[a], hi[a] + 1) for a in range(3)], indexing="ij"), -1
    ).reshape(-1, 3)
    d = q_idx - p_idx
    t0 = np.zeros(len(g))
    t1 = np.ones(len(g))
    ok = np.ones(len(g), bool)
    for a in range(3):
        bmin = g[:, a] - 0.5
        bmax = g[:, a] + 0.5
        if d[a] == 0.0:
            ok &= (p_idx[a] >= bmin) & (p_idx[a] <= bmax)
        else:
            ta = (bmin - p_idx[a]) / d[a]
            tb = (bmax - p_idx[a]) / d[a]
            t0 = np.maximum(t0, np.minimum(ta, tb))
            t1 = np.minimum(t1, np.maximum(ta, tb))
    ok &= t0 <= t1
    return g[ok]


def segments_voxels(p_idx: np.ndarray, q_idx: np.ndarray, shape, max_candidates=250_000):
    """:func:`segment_voxels` for many segments at once: (segment index, voxel ijk) pairs.

    Candidates are each segment's bounding box of voxels; each is kept when the slab test
    finds the segment meeting its cube. Segments are processed in groups of bounded size
    (the same pairs in the same order for any size): 250,000 candidates keep each numpy call,
    which holds the GIL, to a few milliseconds (groups of 2 million held it 150 ms at a time,
    stalling the desktop application's window while a stopped run wrote its cost.json) and
    were faster too (6.0 s against 9.0 s for a random 4096-terminal tree).
    """
    p_idx = np.atleast_2d(np.asarray(p_idx, float))
    q_idx = np.atleast_2d(np.asarray(q_idx, float))
    shape = np.asarray(shape)
    lo = np.maximum(np.floor(np.minimum(p_idx, q_idx) + 0.5).astype(np.int64), 0)
    hi = np.minimum(np.floor(np.maximum(p_idx, q_idx) + 0.5).astype(np.int64), shape - 1)
    ext = np.maximum(hi - lo + 1, 0)
    sizes = ext.prod(axis=1)
    out_s, out_v = [np.zeros(0, np.int64)], [np.zeros((0, 3), np.int64)]
    start = 0
    while start < len(sizes):
        stop = start + 1
        total = sizes[start]
        while stop < len(sizes) and total + sizes[stop] <= max_candidates:
            total += sizes[stop]
            stop += 1
        ids = np.repeat(np.arange(start, stop), sizes[start:stop])
        first = np.repeat(np.cumsum(sizes[start:stop]) - sizes[start:stop], sizes[start:stop])
        off = np.arange(len(ids)) - first
        e = ext[ids]
        g = np.stack([off // (e[:, 1] * e[:, 2]), (off // e[:, 2]) % e[:, 1], off % e[:, 2]], 1)
        g = g + lo[ids]
        p0 = p_idx[ids]
        d = q_idx[ids] - p0
        t0 = np.zeros(len(ids))
        t1 = np.ones(len(ids))
        ok = np.ones(len(ids), bool)
        for a in range(3):
            bmin = g[:, a] - 0.5
            bmax = g[:, a] + 0.5
            flat = d[:, a] == 0.0
            ok &= ~flat | ((p0[:, a] >= bmin) & (p0[:, a] <= bmax))
            with np.errstate(divide="ignore", invalid="ignore"):
                ta = (bmin - p0[:, a]) / d[:, a]
                tb = (bmax - p0[:, a]) / d[:, a]
            t0 = np.where(flat, t0, np.maximum(t0, np.minimum(ta, tb)))
            t1 = np.where(flat, t1, np.minimum(t1, np.maximum(ta, tb)))
        ok &= t0 <= t1
        out_s.append(ids[ok])
        out_v.append(g[ok])
        start = stop
    return np.concatenate(out_s), np.concatenate(out_v)


def full_cost(parent, pos_m, tissue: Tissue, params: Params) -> ReferenceCost:
    """Every cost term of a tree, recomputed from scratch (paper, Cost Function).

    Parameters
    ----------
    parent : (N,) int array, -1 for the inlet (node 0), or for each inlet of a forest.
    pos_m : (N, 3) float array, world positions in metres.
    """
    p = params
    parent = np.asarray(parent, dtype=np.int64)
    pos = np.asarray(pos_m, dtype=np.float64)
    counts = terminal_counts(parent)
    n_end = int(counts[parent < 0].sum())  # every inlet's terminals (one inlet: node 0's)
    is_term = np.ones(len(parent), bool)
    is_term[parent[parent >= 0]] = False
    # flows and radii (f = eps r^gamma, eps = f_root / r_root^gamma)
    v_grey = np.count_nonzero(tissue.labels == GREY) * tissue.voxel_volume_m3
    v_white = np.count_nonzero(tissue.labels == WHITE) * tissue.voxel_volume_m3
    f_root = p.q_grey_per_s * v_grey + p.q_white_per_s * v_white
    f_term = f_root / n_end
    eps = f_root / p.r_root_m**p.gamma
    seg = np.flatnonzero(parent >= 0)
    f = counts[seg] * f_term
    r = (f / eps) ** (1.0 / p.gamma)
    length = np.linalg.norm(pos[seg] - pos[parent[seg]], axis=1)
    c_w = float(np.sum(8.0 * p.mu_pa_s * length * f**2 / (math.pi * r**4)))
    volume = float(np.sum(math.pi * r**2 * length))
    c_v = float(p.m_b_w_per_m3 * volume)
    # exclusion penalty: D^6 over the voxels each wide segment passes through
    inv = np.linalg.inv(tissue.affine)
    idx = (pos * 1e3) @ inv[:3, :3].T + inv[:3, 3]
    dist = tissue.distance_m
    wide = seg[r > p.r_ex_m]
    seg_id, vox = segments_voxels(idx[parent[wide]], idx[wide], tissue.shape)
    d6 = dist[vox[:, 0], vox[:, 1], vox[:, 2]] ** 6
    c_o = float(np.sum(d6))
    # supply penalty: count spheres holding each tissue voxel centre. Each terminal is tested
    # against the tissue voxels of its sphere's bounding box in index space (half-width R
    # times the norm of each row of the inverse affine, plus one voxel of margin)
    terms = np.flatnonzero(is_term)
    ijk = np.floor(idx[terms] + 0.5).astype(int)
    inside = np.all((ijk >= 0) & (ijk < np.asarray(tissue.shape)), axis=1)
    lab = np.zeros(len(terms), int)
    lab[inside] = tissue.labels[tuple(ijk[inside].T)]
    outside = int(np.count_nonzero(lab == 0))
    q = np.where(lab == WHITE, p.q_white_per_s, p.q_grey_per_s)
    rad = (3.0 * f_term / (4.0 * math.pi * q)) ** (1.0 / 3.0)
    reach = np.sqrt((inv[:3, :3] ** 2).sum(axis=1)) * 1e3  # index units per metre
    shape = np.asarray(tissue.shape)
    count = np.zeros(tissue.shape, np.int64)
    for t, rt in zip(terms, rad):
        lo = np.maximum(np.floor(idx[t] - rt * reach).astype(int) - 1, 0)
        hi = np.minimum(np.ceil(idx[t] + rt * reach).astype(int) + 1, shape - 1)
        if np.any(hi < lo):
            continue
        box = tuple(slice(lo[a], hi[a] + 1) for a in range(3))
        vox = np.argwhere(tissue.labels[box] > 0) + lo
        centres = (vox @ tissue.affine[:3, :3].T + tissue.affine[:3, 3]) * 1e-3
        hit = vox[np.sum((centres - pos[t]) ** 2, axis=1) <= rt * rt]
        count[hit[:, 0], hit[:, 1], hit[:, 2]] += 1
    b = count[tissue.labels > 0]
    s = np.where(b == 0, 10, (b - 1) ** 2)
    # each inlet's share of the pumping and exclusion terms: the segments below it
    roots = np.flatnonzero(parent < 0)
    k = np.searchsorted(roots, inlet_of_nodes(parent)[seg])
    k_wide = k[r > p.r_ex_m]
    w_seg = 8.0 * p.mu_pa_s * length * f**2 / (math.pi * r**4)
    per_inlet = tuple(
        InletCost(
            n_terminals=int(counts[root]),
            c_w=float(np.sum(w_seg[k == j])),
            c_v=float(p.m_b_w_per_m3 * np.sum((math.pi * r**2 * length)[k == j])),
            c_o=float(np.sum(d6[k_wide[seg_id] == j])),
        )
        for j, root in enumerate(roots)
    )
    return ReferenceCost(
        c_w=c_w,
        c_v=c_v,
        c_o=c_o,
        c_s=int(s.sum()),
        uncovered_voxels=int(np.count_nonzero(b == 0)),
        terminals_outside_tissue=outside,
        overlap_voxels=int(np.count_nonzero(b > 1)),
        blood_volume_m3=volume,
        per_inlet=per_inlet,
        supply_count=count,
    )
