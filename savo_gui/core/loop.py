"""The annealing loop (paper, Outline of the algorithm, optimisation steps 1-6), in numba.

One kernel, :func:`anneal`, runs Metropolis steps on the arrays of
:mod:`savo_gui.core.state`, drawing each proposal from the move kinds of
:mod:`savo_gui.core.kernels` (the paper's) and :mod:`savo_gui.core.moves` (options, weight 0
in the paper preset, which then draws exactly the random numbers it always did).

The best state is recorded lazily with dirty-node tracking (:func:`_snapshot`).
"""

from __future__ import annotations

import math

import numpy as np

from ._config import njit_helper, njit_kernel
from .kernels import (
    C_ACCEPTED,
    C_PROPOSED,
    F_ALPHA,
    F_BCO,
    F_BCV,
    F_BCW,
    F_CO,
    F_COMAX,
    F_CV,
    F_CW,
    F_T,
    KIND_PROBED,
    KIND_PROPOSAL,
    KIND_TARGET,
    P_AO,
    P_AS,
    P_AWV,
    P_CUMW,
    P_RELAX,
    P_STEP,
    X_ATBEST,
    X_BCS,
    X_BSTEP,
    X_CS,
    X_NDIRTY,
    X_STEP,
    X_STEPS_TOTAL,
    any_prescribed,
    commit_node_move,
    commit_swap,
    eval_node_move,
    eval_swap,
    in_box,
    label_at,
    n_inlets,
    sphere_add,
    sphere_move_delta,
    swap_keeps_prescribed,
    terminal_radius,
    valid_pair,
)
from .moves import N_SAVE, swap_relax_apply, swap_relax_undo
from .proposals import CUBE, RANDOM_PAIR, propose_pair, propose_position
from .registry import N_KINDS, PAIR, TERMINAL
from .rng import randbelow, uniform

__all__ = ["anneal", "snapshot_best", "probe_deltas"]


@njit_helper
def _mark(dirty, xs, v):
    """Note that node v's parent, children or position changed (see _snapshot)."""
    if dirty[v] == 0:
        dirty[v] = 1
        dirty[dirty.shape[0] // 2 + xs[X_NDIRTY]] = v
        xs[X_NDIRTY] += 1


@njit_helper
def _snapshot(tree, best, dirty, xs):
    """Bring ``best`` up to date with the current tree, copying only the changed nodes.

    ``dirty`` is int32[2N]: flags in the first half, the list of flagged nodes in the second.
    ``best.nterm`` is not maintained here (recount it from the topology when reading).
    """
    half = dirty.shape[0] // 2
    for ii in range(xs[X_NDIRTY]):
        v = dirty[half + ii]
        best.parent[v] = tree.parent[v]
        best.child[v, 0] = tree.child[v, 0]
        best.child[v, 1] = tree.child[v, 1]
        best.pos[v, 0] = tree.pos[v, 0]
        best.pos[v, 1] = tree.pos[v, 1]
        best.pos[v, 2] = tree.pos[v, 2]
        dirty[v] = 0
    xs[X_NDIRTY] = 0


@njit_kernel
def snapshot_best(tree, best, dirty, xs):
    """If the current state is the best (lazily recorded), copy it into ``best``."""
    if xs[X_ATBEST]:
        _snapshot(tree, best, dirty, xs)


@njit_helper
def _pick_kind(ps, u):
    for kk in range(N_KINDS):
        if u < ps[P_CUMW + kk]:
            return kk
    return N_KINDS - 1  # not reached: the last bin with a weight ends above 1


@njit_kernel
def anneal(tree, grid, cache, phys, ps, fs, xs, counts, best, dirty, rng, knn, n_steps, n_end):
    """Run up to n_steps Metropolis steps (paper, Outline of the algorithm, steps 1-6).

    The state (tree, caches, running per-term sums ``fs``, scalars ``xs``, per-kind counters
    ``counts``, RNG) is updated in place. Each step draws a move kind by its weight, the node
    (or pair) it moves by the kind's target, and the proposal by the kind's proposal kernel
    (:mod:`savo_gui.core.registry`, :mod:`savo_gui.core.proposals`). The best state is
    recorded lazily: ``xs[X_ATBEST]`` says the current state is the best seen, and it is
    copied into ``best`` only when an uphill move is accepted from it (or by
    :func:`snapshot_best`). ``knn`` (int32[N, k]) lists each node's nearest nodes for the
    near-pair proposal (unused, and may be any int32[1, 1], when no kind uses it). Returns the
    number of steps done.
    """
    n = tree.parent.shape[0]
    n_in = n_inlets(phys)  # nodes 0..n_in-1 are the inlets (one in the paper's tree)
    n_bif = n_end - n_in
    prescribed = any_prescribed(phys)  # does any inlet keep its terminal count?
    out = np.empty(9)
    sav = np.empty(N_SAVE)
    nodes = np.zeros(4, np.int64)
    a_wv = ps[P_AWV]
    a_o = ps[P_AO]
    a_s = ps[P_AS]
    relax = ps[P_RELAX] > 0.0
    co_max = fs[F_COMAX]  # the exclusion ceiling (+inf when off); fixed for the whole run
    done = 0
    while done < n_steps and xs[X_STEP] < xs[X_STEPS_TOTAL]:
        temp = fs[F_T]
        kind = _pick_kind(ps, uniform(rng))
        counts[C_PROPOSED, kind] += 1
        target = KIND_TARGET[kind]
        is_swap = target == PAIR
        is_term = target == TERMINAL
        ds = 0
        accepted = False
        tentative = False
        a = -1
        b = -1
        nx = 0.0
        ny = 0.0
        nz = 0.0
        nr = 0.0
        feasible = True
        dcw = 0.0
        dcv = 0.0
        dco = 0.0
        if is_swap:
            if KIND_PROPOSAL[kind] == RANDOM_PAIR:  # the paper's swap, drawn here
                while True:
                    a = n_in + randbelow(rng, n - n_in)
                    b = n_in + randbelow(rng, n - n_in)
                    if valid_pair(tree.parent, tree.nterm, a, b):
                        break
            else:
                a, b = propose_pair(KIND_PROPOSAL[kind], tree, phys, knn, rng, n)
                feasible = a >= 0
            if feasible and prescribed:
                feasible = swap_keeps_prescribed(tree, phys, a, b)
            if feasible:
                if relax and tree.parent[a] != tree.parent[b]:
                    # compound move, applied now and undone below if rejected; the best state
                    # must be brought up to date first (the lazy snapshot needs the old state)
                    if xs[X_ATBEST]:
                        _snapshot(tree, best, dirty, xs)
                    dcw, dcv, dco = swap_relax_apply(
                        tree, grid, cache, phys, a, b, n_end, out, sav, nodes
                    )
                    tentative = True
                else:
                    eval_swap(tree, grid, cache, phys, a, b, out)
                    dcw = out[0]
                    dcv = out[1]
                    dco = out[2]
        else:
            if is_term:
                v = n_end + randbelow(rng, n_end)
            else:
                v = n_in + randbelow(rng, n_bif)
            a = v
            proposal = KIND_PROPOSAL[kind]
            if proposal == CUBE:  # the paper's move, drawn here: no call on the hot path
                d = ps[P_STEP + kind]
                nx = tree.pos[v, 0] + d * (2.0 * uniform(rng) - 1.0)
                ny = tree.pos[v, 1] + d * (2.0 * uniform(rng) - 1.0)
                nz = tree.pos[v, 2] + d * (2.0 * uniform(rng) - 1.0)
            else:
                feasible, nx, ny, nz = propose_position(
                    proposal, kind, tree, grid, cache, phys, ps, rng, v
                )
            if feasible:
                if is_term:
                    lab = label_at(grid, nx, ny, nz)
                    feasible = lab > 0
                    if feasible:
                        nr = terminal_radius(ps, lab)
                else:
                    feasible = in_box(grid, nx, ny, nz)
            if feasible:
                eval_node_move(tree, grid, cache, phys, v, nx, ny, nz, out)
                dcw = out[0]
                dcv = out[1]
                dco = out[2]
                if is_term:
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
        if feasible:
            dcost = a_wv * (dcw + dcv) + a_o * dco + a_s * ds
            if fs[F_CO] + dco > co_max:
                pass  # above the exclusion ceiling (Params.exclusion_ceiling): rejected
            elif dcost <= 0.0:
                accepted = True
            elif temp > 0.0:
                accepted = uniform(rng) < math.exp(-dcost / temp)
            if accepted:
                if tentative:
                    if dcost > 0.0:
                        xs[X_ATBEST] = 0  # snapshot taken before the move was applied
                    for kk in range(4):
                        _mark(dirty, xs, nodes[kk])
                else:
                    if dcost > 0.0 and xs[X_ATBEST]:
                        _snapshot(tree, best, dirty, xs)
                        xs[X_ATBEST] = 0
                    if is_swap:
                        _mark(dirty, xs, a)
                        _mark(dirty, xs, b)
                        _mark(dirty, xs, tree.parent[a])
                        _mark(dirty, xs, tree.parent[b])
                        commit_swap(tree, cache, a, b, out)
                    else:
                        _mark(dirty, xs, a)
                        if is_term:
                            v = a
                            sphere_add(
                                grid,
                                cache.bcount,
                                tree.pos[v, 0],
                                tree.pos[v, 1],
                                tree.pos[v, 2],
                                cache.term_r[v],
                                -1,
                            )
                            sphere_add(grid, cache.bcount, nx, ny, nz, nr, 1)
                            cache.term_r[v] = nr
                        commit_node_move(tree, cache, a, nx, ny, nz, out)
                fs[F_CW] += dcw
                fs[F_CV] += dcv
                fs[F_CO] += dco
                xs[X_CS] += ds
                counts[C_ACCEPTED, kind] += 1
                # new best? compare term by term, then weight (a single total cannot resolve
                # A_wv C_w beside A_s C_s in float64)
                diff = (
                    a_wv * ((fs[F_CW] - fs[F_BCW]) + (fs[F_CV] - fs[F_BCV]))
                    + a_o * (fs[F_CO] - fs[F_BCO])
                    + a_s * (xs[X_CS] - xs[X_BCS])
                )
                if diff < 0.0:
                    fs[F_BCW] = fs[F_CW]
                    fs[F_BCV] = fs[F_CV]
                    fs[F_BCO] = fs[F_CO]
                    xs[X_BCS] = xs[X_CS]
                    xs[X_BSTEP] = xs[X_STEP] + 1
                    xs[X_ATBEST] = 1
            elif tentative:
                swap_relax_undo(tree, cache, a, b, sav, nodes)
        fs[F_T] = temp * fs[F_ALPHA]
        xs[X_STEP] += 1
        done += 1
    return done


@njit_kernel
def probe_deltas(tree, grid, cache, phys, ps, rng, knn, n_end, n_probe, out_dc):
    """Weighted cost changes of ``n_probe`` proposals of the kinds that cannot change the
    supply term (``registry.MoveKind.changes_supply`` False: every kind but the terminal
    moves, by their weights): ``out_dc[i, 0]`` the pumping term ``A_wv (dC_w + dC_v)``,
    ``out_dc[i, 1]`` the exclusion term ``A_o dC_o``.

    Draws from its own ``rng``. The tree and running sums are unchanged afterwards (compound
    moves are applied and undone exactly). Infeasible proposals give NaN. Used to set the
    initial temperature from the run itself (see ``Params.t_schedule``).
    """
    n = tree.parent.shape[0]
    n_in = n_inlets(phys)
    prescribed = any_prescribed(phys)
    out = np.empty(9)
    sav = np.empty(N_SAVE)
    nodes = np.zeros(4, np.int64)
    relax = ps[P_RELAX] > 0.0
    a_wv = ps[P_AWV]
    a_o = ps[P_AO]
    for it in range(n_probe):
        # draw a kind among the probed ones, keeping their relative weights
        while True:
            kind = _pick_kind(ps, uniform(rng))
            if KIND_PROBED[kind]:
                break
        out_dc[it, 0] = np.nan
        out_dc[it, 1] = np.nan
        if KIND_TARGET[kind] == PAIR:
            a, b = propose_pair(KIND_PROPOSAL[kind], tree, phys, knn, rng, n)
            if a < 0 or (prescribed and not swap_keeps_prescribed(tree, phys, a, b)):
                continue
            if relax and tree.parent[a] != tree.parent[b]:
                dcw, dcv, dco = swap_relax_apply(
                    tree, grid, cache, phys, a, b, n_end, out, sav, nodes
                )
                swap_relax_undo(tree, cache, a, b, sav, nodes)
            else:
                eval_swap(tree, grid, cache, phys, a, b, out)
                dcw, dcv, dco = out[0], out[1], out[2]
        else:  # a probed node move moves a bifurcation
            v = n_in + randbelow(rng, n_end - n_in)
            ok, nx, ny, nz = propose_position(
                KIND_PROPOSAL[kind], kind, tree, grid, cache, phys, ps, rng, v
            )
            if not ok or not in_box(grid, nx, ny, nz):
                continue
            eval_node_move(tree, grid, cache, phys, v, nx, ny, nz, out)
            dcw, dcv, dco = out[0], out[1], out[2]
        out_dc[it, 0] = a_wv * (dcw + dcv)
        out_dc[it, 1] = a_o * dco
