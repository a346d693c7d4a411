"""Several inlets (a forest): every move, cross-tree swaps included, against the reference twin.

The forest lives in one set of arrays (inlets 0..K-1, then bifurcations, then terminals;
savo_gui/core/forest.py). These tests drive the engine's own loop one step at a time with
every move kind weighted, so every proposal (the paper's cube moves and random swaps, local
swaps, Fermat moves, relaxed swaps, aimed terminals) runs against trees in several inlets, and
check after each step: every term against ``core.reference.full_cost`` (plain numpy), the
invariants of each tree, the prescribed inlets' terminal counts.
"""

from __future__ import annotations

import numpy as np
import pytest

from savo_gui.core.annealer import Annealer, check_tree_invariants
from savo_gui.core.forest import assemble, assign_terminals, drop_inlet, prescribed_counts
from savo_gui.core.params import ParamError, Params
from savo_gui.core.reference import full_cost
from savo_gui.core.registry import MOVES
from savo_gui.core.state import TreeArrays, maximally_asymmetric_tree
from savo_gui.model.forest import Inlet, inlet_of_nodes

REL = 1e-9
# off voxel boundaries: a segment starting exactly on a voxel corner is a tie the two twins
# break differently (a measure-zero case, not a forest one)
INLETS_MM = ((-10.0, -6.0, -4.0), (7.0, 9.0, 3.0), (1.0, 1.0, 9.0))


def _every_kind(**kw) -> Params:
    args = dict(
        n_end=24, steps=10**6, r_ex_m=0.9e-3, t_init=1e3, t_final=1e-6, knn_k=6,
        swap_relax="fermat", **{m.weight: 1.0 for m in MOVES},
    )  # fmt: skip
    return Params(**{**args, **kw})


def _f_term_ml(tissue, params) -> float:
    return Annealer(tissue, INLETS_MM[0], params, seed=0).phys.f_term * 6e7


def _check(ann, tissue, params, scale):
    t = ann.tree
    check_tree_invariants(t.parent, t.child, t.nterm, ann.n_end, ann.n_inlets)
    ref = full_cost(t.parent, t.pos, tissue, params)
    c = ann.current_costs()
    assert c.c_s == ref.c_s
    assert abs(c.c_w - ref.c_w) <= REL * max(ref.c_w, scale[0]), (c.c_w, ref.c_w)
    assert abs(c.c_v - ref.c_v) <= REL * max(ref.c_v, scale[1]), (c.c_v, ref.c_v)
    assert abs(c.c_o - ref.c_o) <= REL * max(ref.c_o, scale[2], 1e-30), (c.c_o, ref.c_o)


@pytest.mark.parametrize(("init", "n_moves"), [("random", 10_000), ("constructive", 2_000)])
def test_every_move_in_a_forest_matches_the_reference_term_by_term(small_tissue, init, n_moves):
    params = _every_kind(init_tree=init)
    fml = _f_term_ml(small_tissue, params)
    inlets = [
        Inlet("ICA-L", INLETS_MM[0]),
        Inlet("ICA-R", INLETS_MM[1]),
        Inlet("BA", INLETS_MM[2], "prescribed", 6 * fml),
    ]
    ann = Annealer(small_tissue, None, params, seed=3, inlets=inlets)
    ref0 = full_cost(ann.tree.parent, ann.tree.pos, small_tissue, params)
    scale = (ref0.c_w, ref0.c_v, ref0.c_o)
    _check(ann, small_tissue, params, scale)
    assert ann.tree.nterm[2] == 6
    counts_seen = {tuple(ann.tree.nterm[:3])}
    accepted = np.zeros(len(MOVES), np.int64)
    for _ in range(n_moves):
        before = ann.counts[1].copy()
        ann.run(1)
        accepted += ann.counts[1] - before
        _check(ann, small_tissue, params, scale)
        assert ann.tree.nterm[2] == 6, "the prescribed inlet's terminal count changed"
        counts_seen.add(tuple(ann.tree.nterm[:3]))
    # every kind was accepted, and the two free trees traded terminals (cross-tree swaps)
    assert np.all(accepted > 0), dict(zip([m.name for m in MOVES], accepted))
    assert len({c[0] for c in counts_seen}) > 3
    # and no node ever left the tissue's three trees: each tree is rooted at its inlet
    own = inlet_of_nodes(ann.tree.parent)
    assert set(own) == {0, 1, 2}


def test_the_model_forest_has_one_tree_per_inlet_with_its_flow(small_tissue):
    params = _every_kind(steps=20_000)
    inlets = [Inlet("A", INLETS_MM[0]), Inlet("B", INLETS_MM[1])]
    ann = Annealer(small_tissue, None, params, seed=1, inlets=inlets)
    ann.run(10**9)
    forest = ann.best_forest()
    assert forest.names == ("A", "B")
    assert forest.n_terminals_total == params.n_end
    f_term = ann.phys.f_term * 6e7
    for tree, k in zip(forest.trees, range(2)):
        assert np.allclose(tree.xyz_mm[0], inlets[k].xyz_mm)
        assert tree.root_flow_ml_per_min == pytest.approx(tree.n_terminals_total * f_term)
    table, inlet = forest.node_table()
    assert np.array_equal(table.node, np.arange(2 * params.n_end))
    assert np.array_equal(np.flatnonzero(table.parent < 0), [0, 1])
    assert np.array_equal(inlet[:2], [0, 1])


def test_one_named_inlet_is_exactly_the_one_root_run(small_tissue):
    params = Params(n_end=16, steps=30_000)
    a = Annealer(small_tissue, INLETS_MM[0], params, seed=4)
    b = Annealer(small_tissue, None, params, seed=4, inlets=[Inlet("ICA-L", INLETS_MM[0])])
    a.run(10**9)
    b.run(10**9)
    for x, y in zip(a.best_arrays(), b.best_arrays()):
        assert np.array_equal(x, y)


def test_a_forest_resumes_bit_identically(small_tissue, tmp_path):
    params = _every_kind(steps=30_000, checkpoint_every_steps=10_000)
    fml = _f_term_ml(small_tissue, params)
    inlets = [
        Inlet("A", INLETS_MM[0]),
        Inlet("B", INLETS_MM[1], "prescribed", 5 * fml),
        Inlet("C", INLETS_MM[2]),
    ]
    ref = Annealer(small_tissue, None, params, seed=2, inlets=inlets)
    ref.run(10**9)
    first = Annealer(small_tissue, None, params, seed=2, inlets=inlets)
    first.run(12_345)
    ck = first.save_checkpoint(tmp_path / "checkpoint.npz")
    resumed = Annealer.from_checkpoint(ck, small_tissue, params)
    assert resumed.inlets == tuple(inlets)
    resumed.run(10**9)
    for x, y in zip(ref.best_arrays(), resumed.best_arrays()):
        assert np.array_equal(x, y)
    assert ref.best_costs() == resumed.best_costs()


def test_prescribed_flows_are_matched_to_one_terminal_or_refused():
    inl = [Inlet("A", (0, 0, 0), "prescribed", 10.0), Inlet("B", (1, 0, 0))]
    assert list(prescribed_counts(inl, 100, 0.3)) == [33, -1]
    # every inlet prescribed: the counts add up to N_end, each within one terminal
    inl = [Inlet("A", (0, 0, 0), "prescribed", 10.2), Inlet("B", (1, 0, 0), "prescribed", 19.9)]
    got = prescribed_counts(inl, 100, 0.3)
    assert got.sum() == 100 and abs(got[0] - 34) <= 1 and abs(got[1] - 66.3) <= 1
    with pytest.raises(ParamError, match="add up to"):
        prescribed_counts(
            [Inlet("A", (0, 0, 0), "prescribed", 5.0), Inlet("B", (1, 0, 0), "prescribed", 5.0)],
            100, 0.3,
        )  # fmt: skip
    with pytest.raises(ParamError, match="less than one terminal"):
        prescribed_counts([Inlet("A", (0, 0, 0), "prescribed", 0.1), Inlet("B", (1, 0, 0))],
                          100, 0.3)  # fmt: skip


def test_terminals_are_split_nearest_first_with_prescribed_shares():
    rng = np.random.default_rng(0)
    terms = rng.uniform(-1, 1, (200, 3))
    inlets = np.array([[-1.0, 0, 0], [1.0, 0, 0], [0, 1.0, 0]])
    owner = assign_terminals(terms, inlets, np.array([-1, -1, 30]))
    assert np.count_nonzero(owner == 2) == 30
    free = owner != 2
    d = np.linalg.norm(terms[:, None] - inlets[None, :2], axis=2)
    assert np.array_equal(owner[free], np.argmin(d[free], axis=1))


def test_dropping_an_inlet_keeps_a_valid_forest():
    trees = []
    for m, x in ((5, 0.0), (4, 10.0), (3, 20.0)):
        t = maximally_asymmetric_tree(m)
        t.pos[:] = np.random.default_rng(m).uniform(0, 1, t.pos.shape) + x
        trees.append(t)
    forest = assemble(trees)
    from savo_gui.core import kernels as K

    K.recount_nterm(forest.parent, forest.child, forest.nterm)
    check_tree_invariants(forest.parent, forest.child, forest.nterm, 12, 3)
    out = drop_inlet(forest, 3, 1)
    assert isinstance(out, TreeArrays)
    assert K.recount_nterm(out.parent, out.child, out.nterm)
    check_tree_invariants(out.parent, out.child, out.nterm, 12, 2)
    # the terminals keep their positions; the remaining inlets theirs
    assert np.array_equal(out.pos[12:], forest.pos[12:])
    assert np.array_equal(out.pos[:2], forest.pos[[0, 2]])
    assert sorted(out.nterm[:2]) == sorted([5 + 4, 3]) or sorted(out.nterm[:2]) == [3 + 4, 5]
