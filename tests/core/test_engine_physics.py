"""The tree and physics are the paper's: topology, flows, radii law, initialisation, moves."""

from __future__ import annotations

import math

import numpy as np
import pytest
from core_helpers import assert_cost_never_rises

from savo_gui.core import kernels as K
from savo_gui.core.annealer import Annealer, check_tree_invariants
from savo_gui.core.params import Params
from savo_gui.core.state import make_physics, maximally_asymmetric_tree
from savo_gui.core.tissue import ellipsoid_hemisphere

ROOT = (-10.0, -6.0, -4.0)


def test_maximally_asymmetric_tree_is_a_valid_chain():
    t = maximally_asymmetric_tree(6)
    check_tree_invariants(t.parent, t.child, t.nterm, 6)
    # a chain: every bifurcation but the last has a terminal and the next bifurcation
    assert [int(t.nterm[k]) for k in range(1, 6)] == [6, 5, 4, 3, 2]
    assert t.child[0, 0] == 1 and t.parent[1] == 0


def test_initial_tree_follows_the_papers_outline(small_tissue):
    p = Params(n_end=32, steps=10, init_swaps_per_node=100)
    ann = Annealer(small_tissue, ROOT, p, seed=0)
    t = ann.tree
    check_tree_invariants(t.parent, t.child, t.nterm, 32)
    assert np.allclose(t.pos[0], np.asarray(ROOT) * 1e-3)
    labels = [small_tissue.label_at_world_mm(x) for x in t.pos[32:] * 1e3]
    assert all(lab > 0 for lab in labels), "every terminal starts inside tissue"
    lo, hi = small_tissue.bounds_mm
    assert np.all(t.pos[1:32] * 1e3 >= lo) and np.all(t.pos[1:32] * 1e3 <= hi)
    # the topology was randomised: no longer the chain
    chain = maximally_asymmetric_tree(32)
    assert not np.array_equal(chain.parent, t.parent)


def test_flows_radii_and_murrays_law_hold_at_every_bifurcation(small_tissue):
    p = Params(n_end=32, steps=5000, t_init=10.0, t_final=1e-3, init_swaps_per_node=100)
    ann = Annealer(small_tissue, ROOT, p, seed=0)
    ann.run(5000)
    tree = ann.best_tree().node_table()  # the engine numbering: 1..N_end-1 bifurcations
    phys = make_physics(small_tissue, p)
    f_root = p.q_grey_per_s * small_tissue.grey_ml + p.q_white_per_s * small_tissue.white_ml
    assert phys.f_root == pytest.approx(f_root * 1e-6, rel=1e-12)
    assert tree.flow_ml_per_min[1] == pytest.approx(f_root * 60, rel=1e-12)
    assert tree.radius_mm[1] == pytest.approx(1.5, rel=1e-12)
    g = p.gamma
    for v in range(1, 32):
        c = [i for i in range(len(tree.parent)) if tree.parent[i] == v]
        assert len(c) == 2
        assert tree.radius_mm[v] ** g == pytest.approx(sum(tree.radius_mm[c] ** g), rel=1e-10)
        assert tree.flow_ml_per_min[v] == pytest.approx(sum(tree.flow_ml_per_min[c]), rel=1e-12)


def test_supply_sphere_volume_times_demand_is_a_terminals_flow(small_tissue):
    p = Params(n_end=100)
    phys = make_physics(small_tissue, p)
    for r, q in ((phys.r_grey, p.q_grey_per_s), (phys.r_white, p.q_white_per_s)):
        assert 4 / 3 * math.pi * r**3 * q == pytest.approx(phys.f_term, rel=1e-12)


def test_cost_never_rises_at_zero_temperature(small_tissue):
    p = Params(n_end=16, steps=3000, t_init=1e-300, t_final=1e-300, init_swaps_per_node=20)
    assert_cost_never_rises(Annealer(small_tissue, ROOT, p, seed=0), 3000)


def test_the_root_never_moves_and_terminals_never_leave_tissue(small_tissue):
    p = Params(n_end=16, steps=20000, t_init=1e12, t_final=1e6, init_swaps_per_node=20)
    ann = Annealer(small_tissue, ROOT, p, seed=0)
    ann.run(20000)
    assert np.array_equal(ann.tree.pos[0], np.asarray(ROOT) * 1e-3)
    assert ann.tree.child[0, 0] == 1  # the first bifurcation stays the inlet's child
    for x in ann.tree.pos[16:] * 1e3:
        assert small_tissue.label_at_world_mm(x) > 0


def test_move_types_are_drawn_with_the_papers_weights(small_tissue):
    p = Params(n_end=16, steps=200_000, t_init=1e12, t_final=1e12, init_swaps_per_node=20)
    ann = Annealer(small_tissue, ROOT, p, seed=0)
    rep = ann.run(200_000)
    frac = np.array([rep.proposed[k] for k in rep.proposed]) / 200_000
    assert np.allclose(frac, [0.675, 0.075, 0.045, 0.005, 0.2], atol=0.004)


def test_temperature_falls_geometrically_from_t_init_to_t_final(small_tissue):
    p = Params(n_end=8, steps=10_000, t_init=1e6, t_final=1e-4, init_swaps_per_node=10)
    ann = Annealer(small_tissue, ROOT, p, seed=0)
    ann.run(5000)
    assert ann.temperature == pytest.approx(1e1, rel=1e-9)
    ann.run(10**9)
    assert ann.done and ann.temperature == pytest.approx(1e-4, rel=1e-9)


def test_ancestor_check_matches_a_walk_to_the_root():
    rng_tree = maximally_asymmetric_tree(40)
    from savo_gui.core.rng import new_state

    K.random_swaps(rng_tree, new_state(3), 2000)
    par = rng_tree.parent

    def walk(u, v):
        x = par[v]
        while x >= 0:
            if x == u:
                return True
            x = par[x]
        return False

    for u in range(1, 80):
        for v in range(1, 80):
            if u != v:
                assert K.is_ancestor(par, rng_tree.nterm, u, v) == walk(u, v)


def test_ellipsoidal_hemisphere_is_about_530_ml_with_a_grey_shell():
    t = ellipsoid_hemisphere(2.0)
    assert 500 < t.grey_ml + t.white_ml < 560
    assert t.grey_ml > 0 and t.white_ml > t.grey_ml
    # the curved outer surface is grey; the flat mid-sagittal cut (x = 0) shows the core
    ijk = np.argwhere(t.surface)
    x = t.voxel_to_world_mm(ijk)[:, 0]
    outer = ijk[x < -4.0]
    assert np.all(t.labels[tuple(outer.T)] == 1), "the outer layer is grey"
