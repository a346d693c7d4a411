"""Every incremental cost update equals a full, separate numpy recomputation, term by term."""

from __future__ import annotations

import numpy as np
import pytest

from savo_gui.core import kernels as K
from savo_gui.core.annealer import Annealer, check_tree_invariants
from savo_gui.core.params import Params
from savo_gui.core.reference import full_cost, segment_voxels
from savo_gui.core.state import make_grid

REL = 1e-9


def _close(a, b, scale):
    return abs(a - b) <= REL * max(abs(b), scale)


def _assert_terms_match(ann: Annealer, tissue, params, scale):
    ref = full_cost(ann.tree.parent, ann.tree.pos, tissue, params)
    c = ann.current_costs()
    assert c.c_s == ref.c_s, "C_s (exact integer) differs from recomputation"
    assert _close(c.c_w, ref.c_w, scale["w"]), (c.c_w, ref.c_w)
    assert _close(c.c_v, ref.c_v, scale["v"]), (c.c_v, ref.c_v)
    assert _close(c.c_o, ref.c_o, scale["o"]), (c.c_o, ref.c_o)


def _scales(ann, tissue, params):
    ref = full_cost(ann.tree.parent, ann.tree.pos, tissue, params)
    # relative to the size of the terms at the start (they stay of that order under random
    # moves); guards the comparison when a term passes close to zero
    return {"w": ref.c_w, "v": ref.c_v, "o": max(ref.c_o, 1e-30)}


def _random_moves(ann, tissue, params, kind, n_moves, seed):
    rng = np.random.default_rng(seed)
    n_end = ann.n_end
    scale = _scales(ann, tissue, params)
    applied = 0
    tries = 0
    while applied < n_moves:
        tries += 1
        assert tries < 20 * n_moves, "could not find enough feasible moves"
        if kind == "swap":
            a, b = rng.integers(1, 2 * n_end, size=2)
            if not K.force_swap(ann.tree, ann.grid, ann.cache, ann.phys.tables, ann.fs, a, b):
                continue
        else:
            if kind == "bifurcation":
                v = int(rng.integers(1, n_end))
            else:
                v = int(rng.integers(n_end, 2 * n_end))
            d = params.d_small_m if rng.random() < 0.5 else params.d_large_m
            newp = ann.tree.pos[v] + rng.uniform(-d, d, 3)
            res = K.force_node_move(
                ann.tree,
                ann.grid,
                ann.cache,
                ann.phys.tables,
                ann.phys.ps,
                ann.fs,
                ann.xs,
                v,
                *newp,
                n_end,
            )
            if res[0] == 0.0:
                continue  # infeasible (outside the grid / outside tissue): not applied
            if v >= n_end:
                assert res[4] == res[3], "applied sphere change differs from the evaluated one"
        applied += 1
        check_tree_invariants(ann.tree.parent, ann.tree.child, ann.tree.nterm, n_end)
        _assert_terms_match(ann, tissue, params, scale)


@pytest.mark.parametrize("kind", ["bifurcation", "terminal", "swap"])
def test_incremental_cost_equals_full_recomputation_after_every_move(small_tissue, kind):
    # R_ex between the radii of 2- and 4-terminal segments, so swaps cross the threshold and
    # the lazily cached D^6 sums are exercised
    params = Params(
        n_end=16, steps=1000, r_ex_m=0.9e-3, init_swaps_per_node=50, d_small_m=2e-3, d_large_m=1e-2
    )
    ann = Annealer(small_tissue, (-10.0, -6.0, -4.0), params, seed=3)
    _random_moves(ann, small_tissue, params, kind, 10_000, seed=11)


def test_incremental_cost_on_an_oblique_grid(oblique_tissue):
    params = Params(n_end=12, steps=1000, r_ex_m=0.8e-3, init_swaps_per_node=50)
    root = oblique_tissue.voxel_to_world_mm(np.array([5.0, 6.0, 5.0]))
    ann = Annealer(oblique_tissue, root, params, seed=5)
    for kind in ("bifurcation", "terminal", "swap"):
        _random_moves(ann, oblique_tissue, params, kind, 1500, seed=7)


def test_annealing_keeps_running_sums_equal_to_recomputation(small_tissue):
    params = Params(
        n_end=16,
        steps=40_000,
        t_init=1e3,
        t_final=1e-6,
        r_ex_m=0.9e-3,
        init_swaps_per_node=50,
        checkpoint_every_steps=10**9,
    )
    ann = Annealer(small_tissue, (-10.0, -6.0, -4.0), params, seed=2)
    scale = _scales(ann, small_tissue, params)
    while not ann.done:
        ann.run(997)
        check_tree_invariants(ann.tree.parent, ann.tree.child, ann.tree.nterm, ann.n_end)
        _assert_terms_match(ann, small_tissue, params, scale)
    # the recorded best tree's terms are what the running sums said at that time
    best = ann.best_arrays()
    check_tree_invariants(best.parent, best.child, best.nterm, ann.n_end)
    ref = full_cost(best.parent, best.pos, small_tissue, params)
    b = ann.best_costs()
    assert b.c_s == ref.c_s
    assert _close(b.c_w, ref.c_w, scale["w"]) and _close(b.c_v, ref.c_v, scale["v"])
    assert _close(b.c_o, ref.c_o, scale["o"])


def test_voxel_traversal_visits_exactly_the_voxels_the_segment_meets(small_tissue):
    grid = make_grid(small_tissue)
    rng = np.random.default_rng(0)
    d6 = grid.d6
    inv = np.linalg.inv(small_tissue.affine)
    shape = np.asarray(small_tissue.shape)
    for _ in range(500):
        pi = rng.uniform(-0.5, shape - 0.5)
        qi = pi + rng.normal(0, 3, 3)
        qi = np.clip(qi, -0.5, shape - 0.5)
        p = small_tissue.voxel_to_world_mm(pi) * 1e-3
        q = small_tissue.voxel_to_world_mm(qi) * 1e-3
        fast = K.line_d6(grid, *p, *q)
        pi2 = (p * 1e3) @ inv[:3, :3].T + inv[:3, 3]
        qi2 = (q * 1e3) @ inv[:3, :3].T + inv[:3, 3]
        vox = segment_voxels(pi2, qi2, small_tissue.shape)
        slow = float(np.sum(d6[vox[:, 0], vox[:, 1], vox[:, 2]]))
        assert fast == pytest.approx(slow, rel=1e-12, abs=0.0)


def test_supply_sphere_counts_voxel_centres_within_its_radius(small_tissue):
    grid = make_grid(small_tissue)
    b = np.zeros(small_tissue.shape, np.int32)
    rng = np.random.default_rng(1)
    tis = np.argwhere(small_tissue.labels > 0)
    centres = small_tissue.voxel_to_world_mm(tis) * 1e-3
    for _ in range(50):
        x = small_tissue.voxel_to_world_mm(rng.uniform(0, 9, 3)) * 1e-3
        r = rng.uniform(1e-3, 12e-3)
        b[:] = 0
        delta = K.sphere_add(grid, b, *x, r, 1)
        inside = np.sum((centres - x) ** 2, axis=1) <= r * r
        assert np.array_equal(b[tuple(tis.T)], inside.astype(np.int32))
        # every newly covered voxel goes from s(0) = 10 to s(1) = 0
        assert delta == -10 * int(inside.sum())
