"""The arrays the kernels work on, and how they are built from a Tissue and Params.

Everything is SI inside: positions in metres (world RAS), flows in m^3/s, radii in m.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from . import kernels as K
from .params import Params
from .registry import MOVES
from .tissue import WHITE, Tissue

__all__ = [
    "TreeArrays",
    "GridArrays",
    "CacheArrays",
    "PhysTables",
    "Physics",
    "make_grid",
    "make_physics",
    "new_cache",
    "maximally_asymmetric_tree",
]


class TreeArrays(NamedTuple):
    parent: np.ndarray  # int32[N]; -1 for the inlet
    child: np.ndarray  # int32[N, 2]; -1 where absent
    pos: np.ndarray  # float64[N, 3], world metres
    nterm: np.ndarray  # int32[N]

    def copy(self) -> TreeArrays:
        return TreeArrays(*(a.copy() for a in self))


class GridArrays(NamedTuple):
    labels: np.ndarray  # int8[I, J, K]
    d6: np.ndarray  # float64[I, J, K]
    m: np.ndarray  # float64[3, 3] index -> world metres
    t: np.ndarray  # float64[3]
    minv: np.ndarray  # float64[3, 3] world metres -> index
    tinv: np.ndarray  # float64[3]
    reach: np.ndarray  # float64[3] index units per metre along each index axis


class CacheArrays(NamedTuple):
    seg_len: np.ndarray  # float64[N]
    seg_d6: np.ndarray  # float64[N]
    term_r: np.ndarray  # float64[N]
    bcount: np.ndarray  # int32[I, J, K]


class PhysTables(NamedTuple):
    w_of_n: np.ndarray  # float64[N_end + 1], W per metre of a segment carrying n terminals
    v_of_n: np.ndarray  # float64[N_end + 1], m_b pi r^2 per metre
    over_of_n: np.ndarray  # bool[N_end + 1], r > R_ex
    inlet_fixed: np.ndarray  # int8[K], 1 where inlet k's flow (its terminal count) is prescribed


class Physics(NamedTuple):
    """Derived physical constants of a run (SI)."""

    f_root: float  # m^3/s
    f_term: float  # m^3/s
    eps: float  # f = eps r^gamma
    r_grey: float  # supply-sphere radius of a terminal in grey matter, m
    r_white: float  # ... in white matter, m
    tables: PhysTables
    ps: np.ndarray  # float64 scalars for the kernels (see kernels.P_*)

    def radius_of_n(self, n, gamma: float):
        return (np.asarray(n, dtype=np.float64) * self.f_term / self.eps) ** (1.0 / gamma)


def make_grid(tissue: Tissue) -> GridArrays:
    m = np.ascontiguousarray(tissue.affine[:3, :3] * 1e-3)
    t = np.ascontiguousarray(tissue.affine[:3, 3] * 1e-3)
    minv = np.ascontiguousarray(np.linalg.inv(m))
    tinv = np.ascontiguousarray(-minv @ t)
    reach = np.sqrt((minv**2).sum(axis=1))
    d = tissue.distance_m
    return GridArrays(
        labels=tissue.labels,
        d6=np.ascontiguousarray(d**6),
        m=m,
        t=t,
        minv=minv,
        tinv=tinv,
        reach=np.ascontiguousarray(reach),
    )


def make_physics(tissue: Tissue, params: Params, n_inlets: int = 1, prescribed=None) -> Physics:
    """Flows, radii law and per-length cost tables (paper, Cost Function).

    With several inlets (``n_inlets``; ``prescribed[k]`` true where inlet k's flow is given) the
    law f = eps r^gamma and f_term are the one tree's: eps is set by the tissue's whole flow
    through a vessel of radius ``r_root`` (docs/choices.md, "Several inlets"), so a tree's
    inlet radius follows from its share of the terminals."""
    p = params
    f_root = tissue.root_flow_m3_per_s(p.q_grey_per_s, p.q_white_per_s)
    f_term = f_root / p.n_end
    eps = f_root / p.r_root_m**p.gamma
    n = np.arange(p.n_end + 1, dtype=np.float64)
    f = n * f_term
    r = (f / eps) ** (1.0 / p.gamma)
    with np.errstate(divide="ignore", invalid="ignore"):
        w = np.where(n > 0, 8.0 * p.mu_pa_s * f**2 / (math.pi * r**4), 0.0)
    v = p.m_b_w_per_m3 * math.pi * r**2
    over = r > p.r_ex_m
    r_grey = (3.0 * f_term / (4.0 * math.pi * p.q_grey_per_s)) ** (1.0 / 3.0)
    r_white = (3.0 * f_term / (4.0 * math.pi * p.q_white_per_s)) ** (1.0 / 3.0)
    wts = np.asarray(p.moving_kind_weights, dtype=np.float64)  # fixed terminals: theirs 0
    cum = np.cumsum(wts)
    cum /= cum[-1]  # the paper's five alone: bit for bit the paper's table
    # a uniform draw in [0, 1) always lands in the bin of some kind with a weight above 0
    cum[np.flatnonzero(wts > 0)[-1] :] = 1.0 + 1e-12
    ps = np.zeros(K.N_PS)
    ps[K.P_AWV] = p.a_wv
    ps[K.P_AO] = p.a_o
    ps[K.P_AS] = p.a_s
    ps[K.P_RGREY] = r_grey
    ps[K.P_RWHITE] = r_white
    ps[K.P_CUMW : K.P_CUMW + K.N_KINDS] = cum
    for i, m in enumerate(MOVES):  # the cube proposal's maximum displacement per kind
        ps[K.P_STEP + i] = getattr(p, m.step) if m.step else 0.0
    ps[K.P_RELAX] = 1.0 if p.swap_relax == "fermat" else 0.0
    ps[K.P_AIM_REACH] = p.aim_reach
    fixed = np.zeros(max(1, n_inlets), np.int8)
    if prescribed is not None:
        fixed[: len(prescribed)] = np.asarray(prescribed, bool)
    tables = PhysTables(np.ascontiguousarray(w), np.ascontiguousarray(v), over.copy(), fixed)
    return Physics(f_root, f_term, eps, r_grey, r_white, tables, ps)


def new_cache(n_nodes: int, shape) -> CacheArrays:
    return CacheArrays(
        seg_len=np.zeros(n_nodes),
        seg_d6=np.zeros(n_nodes),
        term_r=np.zeros(n_nodes),
        bcount=np.zeros(shape, np.int32),
    )


def maximally_asymmetric_tree(n_end: int) -> TreeArrays:
    """The paper's initial topology: a chain of bifurcations, each with one terminal.

    Node 0 is the inlet, nodes 1 .. n_end-1 bifurcations (bifurcation k's children are
    terminal n_end + k - 1 and bifurcation k + 1; the last holds two terminals), nodes
    n_end .. 2 n_end - 1 terminals. Positions are zero; see ``Annealer`` for placement.
    """
    if n_end < 2:
        raise ValueError("n_end must be at least 2")
    n = 2 * n_end
    parent = np.full(n, -1, np.int32)
    child = np.full((n, 2), -1, np.int32)
    child[0, 0] = 1
    parent[1] = 0
    for k in range(1, n_end):
        t = n_end + k - 1
        nxt = k + 1 if k < n_end - 1 else 2 * n_end - 1
        child[k, 0] = t
        child[k, 1] = nxt
        parent[t] = k
        parent[nxt] = k
    nterm = np.zeros(n, np.int32)
    nterm[n_end:] = 1
    # bifurcation k has n_end - k + 1 terminals downstream
    ks = np.arange(1, n_end)
    nterm[1:n_end] = n_end - ks + 1
    nterm[0] = n_end
    return TreeArrays(parent, child, np.zeros((n, 3)), nterm)


def terminal_radius_m(physics: Physics, label: int) -> float:
    return physics.r_white if label == WHITE else physics.r_grey
