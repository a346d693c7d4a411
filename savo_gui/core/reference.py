"""The slow, obviously correct twin of the cost function: plain numpy, straight from the paper.

Nothing here shares code with the kernels. It recomputes everything from a tree (parent
array + positions in metres), a tissue and the parameters: topology -> terminal counts ->
flows -> radii -> the four cost terms. Tests compare every incremental update with it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .params import Params
from .tissue import GREY, WHITE, Tissue

__all__ = ["ReferenceCost", "full_cost", "terminal_counts", "segment_voxels"]


@dataclass
class ReferenceCost:
    c_w: float
    c_v: float
    c_o: float
    c_s: int
    uncovered_voxels: int
    terminals_outside_tissue: int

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


def full_cost(parent, pos_m, tissue: Tissue, params: Params) -> ReferenceCost:
    """Every cost term of a tree, recomputed from scratch (paper, Cost Function).

    Parameters
    ----------
    parent : (N,) int array, -1 for the inlet (node 0).
    pos_m : (N, 3) float array, world positions in metres.
    """
    p = params
    parent = np.asarray(parent, dtype=np.int64)
    pos = np.asarray(pos_m, dtype=np.float64)
    counts = terminal_counts(parent)
    n_end = int(counts[0])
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
    c_v = float(p.m_b_w_per_m3 * np.sum(math.pi * r**2 * length))
    # exclusion penalty: D^6 over the voxels each wide segment passes through
    inv = np.linalg.inv(tissue.affine)
    idx = (pos * 1e3) @ inv[:3, :3].T + inv[:3, 3]
    dist = tissue.distance_m
    c_o = 0.0
    for s_i, node in enumerate(seg):
        if r[s_i] > p.r_ex_m:
            vox = segment_voxels(idx[parent[node]], idx[node], tissue.shape)
            c_o += float(np.sum(dist[vox[:, 0], vox[:, 1], vox[:, 2]] ** 6))
    # supply penalty: count spheres holding each tissue voxel centre
    tis = np.argwhere(tissue.labels > 0)
    centres = (tis @ tissue.affine[:3, :3].T + tissue.affine[:3, 3]) * 1e-3
    b = np.zeros(len(tis), np.int64)
    outside = 0
    for t in np.flatnonzero(is_term):
        ijk = np.floor(idx[t] + 0.5).astype(int)
        inside = np.all(ijk >= 0) and np.all(ijk < np.asarray(tissue.shape))
        lab = int(tissue.labels[tuple(ijk)]) if inside else 0
        if lab == 0:
            outside += 1
        q = p.q_white_per_s if lab == WHITE else p.q_grey_per_s
        rad = (3.0 * f_term / (4.0 * math.pi * q)) ** (1.0 / 3.0)
        d2 = np.sum((centres - pos[t]) ** 2, axis=1)
        b += d2 <= rad * rad
    s = np.where(b == 0, 10, (b - 1) ** 2)
    return ReferenceCost(
        c_w=c_w,
        c_v=c_v,
        c_o=c_o,
        c_s=int(s.sum()),
        uncovered_voxels=int(np.count_nonzero(b == 0)),
        terminals_outside_tissue=outside,
    )
