"""Warm starts (core.warmstart): any tree becomes a valid binary engine tree with its terminals
kept, and the engine's cost of it equals the reference scorer's; fixed terminals never move."""

from __future__ import annotations

import numpy as np
import pytest

from savo_gui.core import kernels as K
from savo_gui.core.annealer import Annealer, check_tree_invariants
from savo_gui.core.params import ParamError, Params
from savo_gui.core.reference import full_cost
from savo_gui.core.registry import MOVES, TERMINAL
from savo_gui.core.warmstart import WarmStartError, engine_tree
from savo_gui.model.tree import VascularTree

#: off the voxel grid (4 mm voxels from (-30, -26, -20) mm), so that no segment runs along a
#: voxel boundary, where the engine's and the reference's voxel walks may count a touching
#: voxel differently
ROOT = np.array([-10.0, -6.0, -4.0]) + np.array([0.137, 0.291, 0.173])


def cco_like_tree() -> VascularTree:
    """A small CCO-like tree inside the small tissue: degree-2 chain points (collinear, on the
    root's vessel and on a branch) and two four-way branch points, 7 leaves."""
    r = ROOT
    xyz = [
        r,  # 0 root
        r + (4, 0, 0),  # 1 a point along the root vessel (chain)
        r + (8, 0, 0),  # 2 trifurcation
        r + (12, 6, 2),  # 3 leaf
        r + (12, -6, 2),  # 4 leaf
        r + (10, 0, 8),  # 5 chain point on the third branch
        r + (12, 0, 16),  # 6 four-way branch point (collinear with 2 and 5)
        r + (16, 4, 16),  # 7 leaf
        r + (16, -4, 16),  # 8 leaf
        r + (14, 4, 22),  # 9 leaf
        r + (8, 2, 20),  # 10 leaf
        r + (6, -8, 12),  # 11 leaf
    ]
    parent = [-1, 0, 1, 2, 2, 2, 5, 6, 6, 6, 6, 2]
    # node 11 makes node 2 a four-way (3, 4, 5, 11) and 6 a four-way (7, 8, 9, 10)
    return VascularTree(np.array(xyz, float), np.array(parent), np.ones(len(xyz)), name="cco")


def test_engine_tree_is_binary_valid_and_keeps_every_terminal():
    tree = cco_like_tree()
    arrays, rep = engine_tree(tree)
    n_end = tree.n_terminals_total
    assert arrays.parent.size == 2 * n_end
    check_tree_invariants(arrays.parent, arrays.child, arrays.nterm, n_end)
    nterm = arrays.nterm.copy()
    assert K.recount_nterm(arrays.parent, arrays.child, nterm)
    assert np.array_equal(nterm, arrays.nterm)
    # the terminals: the leaves of the source, in its numbering, at their positions
    leaves = tree.xyz_mm[tree.is_terminal]
    assert np.allclose(arrays.pos[n_end:] * 1e3, leaves, rtol=0, atol=1e-12)
    assert np.allclose(arrays.pos[0] * 1e3, ROOT, rtol=0, atol=1e-12)
    assert rep.terminals == n_end == 7
    assert rep.chain_nodes_collapsed == 2
    assert rep.multifurcations_split == 2 and rep.bifurcations_added == 4
    assert not rep.root_split


def test_engine_cost_of_a_warm_start_equals_the_reference_and_the_source_pumping(small_tissue):
    tree = cco_like_tree()
    arrays, _ = engine_tree(tree)
    params = Params(n_end=tree.n_terminals_total, steps=10)
    ann = Annealer(small_tissue, ROOT, params, seed=1, initial=arrays)
    c = ann.current_costs()
    ref = full_cost(arrays.parent, arrays.pos, small_tissue, params)
    assert c.c_s == ref.c_s
    assert c.c_w == pytest.approx(ref.c_w, rel=1e-12)
    assert c.c_v == pytest.approx(ref.c_v, rel=1e-12)
    assert c.c_o == pytest.approx(ref.c_o, rel=1e-9, abs=1e-30)
    # the chains are straight and the splits zero-length: the source's pumping terms exactly
    src = full_cost(tree.parent, tree.xyz_mm * 1e-3, small_tissue, params)
    assert c.c_w == pytest.approx(src.c_w, rel=1e-12)
    assert c.c_v == pytest.approx(src.c_v, rel=1e-12)
    assert c.c_s == src.c_s


def test_a_root_with_several_branches_gets_a_zero_length_inlet_segment():
    r = ROOT
    xyz = np.array([r, r + (5, 0, 0), r + (0, 5, 0), r + (0, 0, 5)], float)
    arrays, rep = engine_tree(VascularTree(xyz, np.array([-1, 0, 0, 0]), np.ones(4)))
    check_tree_invariants(arrays.parent, arrays.child, arrays.nterm, 3)
    assert rep.root_split
    assert arrays.child[0, 0] >= 1 and np.array_equal(arrays.pos[arrays.child[0, 0]], arrays.pos[0])


def test_an_engine_tree_comes_back_in_its_own_numbering(small_tissue):
    ann = Annealer(small_tissue, ROOT, Params(n_end=12, steps=3000), seed=3)
    ann.run(3000)
    best = ann.best_arrays()
    arrays, rep = engine_tree(ann.best_tree())
    assert np.array_equal(arrays.parent, best.parent)
    assert np.array_equal(arrays.nterm, best.nterm)
    assert np.array_equal(np.sort(arrays.child, axis=1), np.sort(best.child, axis=1))
    assert np.allclose(arrays.pos, best.pos, rtol=1e-15, atol=0)
    assert rep.chain_nodes_collapsed == rep.bifurcations_added == 0


def test_a_tree_with_one_terminal_is_refused():
    xyz = np.array([ROOT, ROOT + 1.0])
    with pytest.raises(WarmStartError, match="two terminals"):
        engine_tree(VascularTree(xyz, np.array([-1, 0]), np.ones(2)))


def test_warm_start_refuses_other_n_end_or_root(small_tissue):
    arrays, _ = engine_tree(cco_like_tree())
    with pytest.raises(WarmStartError, match="N_end"):
        Annealer(small_tissue, ROOT, Params(n_end=8, steps=10), initial=arrays)
    with pytest.raises(WarmStartError, match="root"):
        Annealer(small_tissue, ROOT + 2.0, Params(n_end=7, steps=10), initial=arrays)


@pytest.mark.parametrize("fixed", [True, False])
def test_fixed_terminals_never_move_and_free_ones_do(small_tissue, fixed):
    arrays, _ = engine_tree(cco_like_tree())
    over = {"w_term_aim": 0.05, "w_swap_local": 0.1, "swap_relax": "fermat", "w_bif_opt": 0.05}
    params = Params(n_end=7, steps=20_000, t_init=1e-2, t_final=1e-9, **over)
    if fixed:
        params = params.replace(terminal_positions="fixed")
    ann = Annealer(small_tissue, ROOT, params, seed=5, initial=arrays)
    ann.run(20_000)
    term = np.s_[7:]
    moved_bif = not np.array_equal(ann.tree.pos[1:7], arrays.pos[1:7])
    assert moved_bif  # the anneal did something
    for t in (ann.tree, ann.best_arrays()):
        assert np.array_equal(t.pos[term], arrays.pos[term]) == fixed
    rep = ann.run(0)
    proposed = sum(ann.counts[0, i] for i, m in enumerate(MOVES) if m.target == TERMINAL)
    assert (proposed == 0) == fixed
    assert rep.step == 20_000


def test_fixed_terminals_need_some_other_move():
    with pytest.raises(ParamError, match="fixed terminals"):
        Params(terminal_positions="fixed", w_bif_small=0, w_bif_large=0, w_swap=0)
