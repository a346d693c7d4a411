"""Proposal kernels: how each move kind draws its new position or its pair of nodes.

The loop (:func:`savo_gui.core.loop.anneal`) draws a kind, draws the node it moves (by the
kind's target, :data:`savo_gui.core.registry.MOVES`), then calls :func:`propose_position` or
:func:`propose_pair`, which dispatch on the kind's *proposal*; everything after (feasibility,
incremental cost, Metropolis, commit, counters) is the same for every kind of a target. The
paper's two proposals (``cube``, ``random_pair``) are drawn by the loop itself, the same
draws in the same order as :func:`_cube` and :func:`_random_pair`: through the dispatcher
the paper preset ran 10-17% slower (``savo bench``, docs/engine.md). A new
proposal is a kernel here, a branch in its dispatcher and a name in
``registry.PROPOSALS`` (docs/architecture.md, "Adding a move").

Each proposal draws its random numbers in a fixed order; the paper's (``cube``, ``random_pair``)
draw exactly what the loop drew before proposals had a module of their own.
"""

from __future__ import annotations

import numpy as np

from ._config import njit_helper
from .kernels import P_AIM_REACH, P_STEP, n_inlets, valid_pair
from .moves import aim_at_uncovered, fermat_point, pick_local_pair
from .registry import PROPOSALS
from .rng import randbelow, uniform

__all__ = ["propose_position", "propose_pair"]

CUBE, FERMAT, AIM, RANDOM_PAIR, NEAR_PAIR = (
    PROPOSALS.index(n) for n in ("cube", "fermat", "aim", "random_pair", "near_pair")
)


@njit_helper
def _cube(tree, ps, rng, kind, v):
    """The paper's move: each coordinate displaced uniformly by up to d (the kind's step)."""
    d = ps[P_STEP + kind]
    nx = tree.pos[v, 0] + d * (2.0 * uniform(rng) - 1.0)
    ny = tree.pos[v, 1] + d * (2.0 * uniform(rng) - 1.0)
    nz = tree.pos[v, 2] + d * (2.0 * uniform(rng) - 1.0)
    return True, nx, ny, nz


@njit_helper
def _fermat(tree, phys, rng, v):
    """A random fraction of the way to the bifurcation's weighted Fermat point."""
    fx, fy, fz = fermat_point(tree, phys, v)
    lam = 1.0 - uniform(rng)
    nx = tree.pos[v, 0] + lam * (fx - tree.pos[v, 0])
    ny = tree.pos[v, 1] + lam * (fy - tree.pos[v, 1])
    nz = tree.pos[v, 2] + lam * (fz - tree.pos[v, 2])
    return True, nx, ny, nz


@njit_helper
def _aim(tree, grid, cache, ps, rng, v):
    """Next to an unsupplied tissue voxel near the terminal (False when there is none)."""
    return aim_at_uncovered(
        grid,
        cache.bcount,
        rng,
        tree.pos[v, 0],
        tree.pos[v, 1],
        tree.pos[v, 2],
        cache.term_r[v],
        ps[P_AIM_REACH],
    )


@njit_helper
def propose_position(proposal, kind, tree, grid, cache, phys, ps, rng, v):
    """``(feasible, x, y, z)``: where move ``kind`` (of proposal ``proposal``) puts node v."""
    if proposal == FERMAT:
        return _fermat(tree, phys, rng, v)
    if proposal == AIM:
        return _aim(tree, grid, cache, ps, rng, v)
    return _cube(tree, ps, rng, kind, v)


@njit_helper
def _random_pair(tree, phys, rng, n):
    """The paper's swap: two non-inlet nodes uniformly at random, redrawn until the swap is
    valid."""
    n_in = n_inlets(phys)
    while True:
        a = n_in + randbelow(rng, n - n_in)
        b = n_in + randbelow(rng, n - n_in)
        if valid_pair(tree.parent, tree.nterm, a, b):
            return a, b


@njit_helper
def propose_pair(proposal, tree, phys, knn, rng, n):
    """``(a, b)``: the nodes whose parents a pair move swaps (``a < 0``: none found)."""
    if proposal == NEAR_PAIR:
        a, b = pick_local_pair(tree, knn, rng, n, n_inlets(phys))
        return np.int64(a), np.int64(b)
    a, b = _random_pair(tree, phys, rng, n)
    return np.int64(a), np.int64(b)
