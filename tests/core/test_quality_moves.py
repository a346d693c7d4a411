"""The moves beyond the paper (savo_gui.core.moves): every incremental cost change after them
equals a full, separate numpy recomputation, term by term; compound moves undo bit for bit;
the Fermat point is the minimum it claims to be."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize

from savo_gui.core import kernels as K
from savo_gui.core import moves as M
from savo_gui.core.annealer import Annealer, check_tree_invariants
from savo_gui.core.params import Params
from savo_gui.core.reference import full_cost

ROOT = (-10.0, -6.0, -4.0)
REL = 1e-9
# R_ex between the radii of 2- and 4-terminal segments: swaps and relaxations cross it, so the
# lazily cached D^6 sums are exercised
BASE = dict(n_end=16, steps=1000, r_ex_m=0.9e-3, d_small_m=2e-3, d_large_m=1e-2)


def _assert_terms_match(ann, tissue, params):
    ref = full_cost(ann.tree.parent, ann.tree.pos, tissue, params)
    c = ann.current_costs()
    assert c.c_s == ref.c_s
    assert abs(c.c_w - ref.c_w) <= REL * ref.c_w
    assert abs(c.c_v - ref.c_v) <= REL * ref.c_v
    assert abs(c.c_o - ref.c_o) <= REL * max(ref.c_o, 1e-12)


def _arrays(ann):
    return [a.copy() for a in ann.tree] + [a.copy() for a in ann.cache]


def test_incremental_cost_equals_full_recomputation_after_fermat_moves_and_relaxed_swaps(
    small_tissue,
):
    params = Params(**BASE)
    ann = Annealer(small_tissue, ROOT, params, seed=3)
    rng = np.random.default_rng(0)
    n = 2 * params.n_end
    kinds = {"fermat": 0, "relaxed swap": 0, "plain swap": 0}
    for _ in range(1500):
        r = rng.random()
        if r < 0.4:
            v = int(rng.integers(1, params.n_end))
            lam = rng.random()
            ok = M.force_fermat_move(ann.tree, ann.grid, ann.cache, ann.phys.tables, ann.fs, v, lam)
            kinds["fermat"] += ok
        elif r < 0.85:
            a, b = (int(x) for x in rng.integers(1, n, 2))
            ok, *_ = M.force_swap_relax(
                ann.tree, ann.grid, ann.cache, ann.phys.tables, ann.fs, a, b, params.n_end, False
            )
            kinds["relaxed swap"] += ok
        else:
            a, b = (int(x) for x in rng.integers(1, n, 2))
            kinds["plain swap"] += K.force_swap(
                ann.tree, ann.grid, ann.cache, ann.phys.tables, ann.fs, a, b
            )
        check_tree_invariants(ann.tree.parent, ann.tree.child, ann.tree.nterm, params.n_end)
        _assert_terms_match(ann, small_tissue, params)
    assert min(kinds.values()) > 100, kinds


def test_a_rejected_relaxed_swap_is_undone_bit_for_bit(small_tissue):
    params = Params(**BASE)
    ann = Annealer(small_tissue, ROOT, params, seed=5)
    rng = np.random.default_rng(1)
    n = 2 * params.n_end
    undone = 0
    fs0 = ann.fs.copy()
    while undone < 300:
        a, b = (int(x) for x in rng.integers(1, n, 2))
        before = _arrays(ann)
        ok, *_ = M.force_swap_relax(
            ann.tree, ann.grid, ann.cache, ann.phys.tables, ann.fs, a, b, params.n_end, True
        )
        if not ok:
            continue
        undone += 1
        after = _arrays(ann)
        for i, (x, y) in enumerate(zip(before, after)):
            if i == 5:  # seg_d6: a NaN (not yet needed) may have been filled by the exact value
                known = ~np.isnan(x)
                assert np.array_equal(x[known], y[known])
                filled = np.isnan(x) & ~np.isnan(y)
                for v in np.flatnonzero(filled):
                    p = ann.tree.parent[v]
                    assert y[v] == K.node_d6(ann.grid, ann.tree.pos, p, v)
            else:
                assert np.array_equal(x, y)
        assert np.array_equal(fs0, ann.fs)


def test_fermat_point_minimises_the_three_segments_pumping_and_volume_cost(small_tissue):
    ann = Annealer(small_tissue, ROOT, Params(**BASE), seed=7)
    tab = ann.phys.tables
    t = ann.tree
    for v in range(1, 16):
        ids = [t.parent[v], t.child[v, 0], t.child[v, 1]]
        ns = [t.nterm[v], t.nterm[ids[1]], t.nterm[ids[2]]]
        w = np.array([tab.w_of_n[k] + tab.v_of_n[k] for k in ns])
        y = t.pos[ids]

        def f(x, w=w, y=y):
            return float(np.sum(w * np.linalg.norm(y - x, axis=1)))

        got = np.array(M.fermat_point(t, tab, v))
        best = min(
            (minimize(f, x0, method="Nelder-Mead", options={"xatol": 1e-10, "fatol": 1e-16})
             for x0 in (t.pos[v], y.mean(axis=0), *y)),
            key=lambda r: r.fun,
        )  # fmt: skip
        assert f(got) <= best.fun * (1 + 1e-6) + 1e-15


def test_local_pairs_are_valid_neighbours_with_different_parents(small_tissue):
    params = Params(**BASE, w_swap_local=1.0, knn_k=5)
    ann = Annealer(small_tissue, ROOT, params, seed=2)
    rng = ann.rng.copy()
    for _ in range(500):
        a, b = M.pick_local_pair(ann.tree, ann.knn, rng, 2 * params.n_end, 1)
        assert b in ann.knn[a]
        assert ann.tree.parent[a] != ann.tree.parent[b]
        assert K.valid_pair(ann.tree.parent, ann.tree.nterm, a, b)
    # the table lists each node's nearest other nodes, nearest first
    pos = ann.tree.pos
    for a in range(1, 2 * params.n_end):
        d = np.linalg.norm(pos[1:] - pos[a], axis=1)
        d[a - 1] = np.inf
        assert np.allclose(np.sort(d)[:5], np.linalg.norm(pos[ann.knn[a]] - pos[a], axis=1))


def test_aimed_terminal_target_holds_an_unsupplied_voxel_within_reach(small_tissue):
    params = Params(**BASE)
    ann = Annealer(small_tissue, ROOT, params, seed=4)
    grid, cache = ann.grid, ann.cache
    rng = ann.rng.copy()
    found = 0
    tis = np.argwhere(small_tissue.labels > 0)
    centres = small_tissue.voxel_to_world_mm(tis) * 1e-3
    unc = cache.bcount[tuple(tis.T)] == 0
    for v in range(params.n_end, 2 * params.n_end):
        x = ann.tree.pos[v]
        r = cache.term_r[v]
        ok, nx, ny, nz = M.aim_at_uncovered(grid, cache.bcount, rng, *x, r, 2.0)
        near = unc & (np.linalg.norm(centres - x, axis=1) <= 2.0 * r)
        assert ok == bool(near.any())
        if ok:
            found += 1
            d = np.linalg.norm(centres[near] - np.array([nx, ny, nz]), axis=1)
            assert d.min() <= r  # the new sphere would hold the chosen voxel
    assert found > 0


@pytest.mark.parametrize("init", ["random", "constructive"])
def test_annealing_with_every_option_keeps_running_sums_equal_to_recomputation(small_tissue, init):
    params = Params(
        n_end=20,
        steps=30_000,
        t_init=1e2,
        t_final=1e-6,
        r_ex_m=0.9e-3,
        checkpoint_every_steps=10**9,
        w_swap_local=0.15,
        w_bif_opt=0.15,
        w_term_aim=0.05,
        swap_relax="fermat",
        knn_k=6,
        knn_rebuild_steps_per_node=200,
        init_tree=init,
    )
    ann = Annealer(small_tissue, ROOT, params, seed=2)
    accepted = dict.fromkeys(("swap_local", "bif_opt", "term_aim"), 0)
    while not ann.done:
        rep = ann.run(1999)
        for k in accepted:
            accepted[k] += rep.accepted[k]
        check_tree_invariants(ann.tree.parent, ann.tree.child, ann.tree.nterm, ann.n_end)
        _assert_terms_match(ann, small_tissue, params)
    assert all(v > 0 for v in accepted.values()), accepted
    best = ann.best_arrays()
    check_tree_invariants(best.parent, best.child, best.nterm, ann.n_end)
    ref = full_cost(best.parent, best.pos, small_tissue, params)
    b = ann.best_costs()
    assert b.c_s == ref.c_s
    assert abs(b.c_w - ref.c_w) <= REL * ref.c_w and abs(b.c_v - ref.c_v) <= REL * ref.c_v
    assert abs(b.c_o - ref.c_o) <= REL * max(ref.c_o, 1e-12)
