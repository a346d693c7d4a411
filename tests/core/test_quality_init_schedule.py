"""The constructive initial tree, the measured temperature schedule, and the options' place in
the parameter model (validated, the paper's defaults untouched, the savo-fast preset)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from core_helpers import assert_cost_never_rises

from savo_gui.core.annealer import Annealer, check_tree_invariants
from savo_gui.core.cco import supply_centres
from savo_gui.core.params import PRESETS, ParamError, Params, preset
from savo_gui.core.reference import full_cost
from savo_gui.core.tissue import GREY, WHITE, Tissue

ROOT = (-10.0, -6.0, -4.0)


@pytest.mark.parametrize("candidates", [3, 40])  # 3: found through the grid of placed nodes
def test_constructive_tree_is_a_valid_tree_with_terminals_in_tissue_and_its_cost_is_exact(
    small_tissue, candidates
):
    p = Params(
        n_end=40, steps=0, init_tree="constructive", r_ex_m=0.9e-3, cco_candidates=candidates
    )
    ann = Annealer(small_tissue, ROOT, p, seed=1)
    t = ann.tree
    check_tree_invariants(t.parent, t.child, t.nterm, p.n_end)
    assert t.child[0, 0] == 1  # the first bifurcation is the inlet's child, as in every tree
    assert np.array_equal(t.pos[0], np.asarray(ROOT) * 1e-3)
    for x in t.pos[p.n_end :] * 1e3:
        assert small_tissue.label_at_world_mm(x) > 0
    ref = full_cost(t.parent, t.pos, small_tissue, p)
    c = ann.current_costs()
    assert c.c_s == ref.c_s and math.isclose(c.c_w, ref.c_w, rel_tol=1e-9)
    assert math.isclose(c.c_v, ref.c_v, rel_tol=1e-9)


def test_constructive_tree_costs_less_than_the_papers_random_tree(small_tissue):
    def wv(init):
        ann = Annealer(small_tissue, ROOT, Params(n_end=40, steps=0, init_tree=init), seed=2)
        return ann.current_costs().weighted()["A_wv(C_w+C_v)"]

    assert wv("constructive") < 0.5 * wv("random")


def test_supply_centres_give_grey_and_white_the_terminals_their_spheres_need():
    # two slabs of equal volume: the spheres fill each when terminals per volume go as q
    labels = np.full((40, 20, 20), GREY, np.int8)
    labels[20:] = WHITE
    tissue = Tissue(labels, np.diag([2.0, 2.0, 2.0, 1.0]), name="two slabs")
    p = Params(init_lloyd_iterations=12)
    x = supply_centres(tissue, p, 300, np.random.default_rng(0))
    lab = np.array([tissue.label_at_world_mm(v * 1e3) for v in x])
    assert np.all(lab > 0)
    want_grey = 300 * p.q_grey_per_s / (p.q_grey_per_s + p.q_white_per_s)
    assert abs(np.count_nonzero(lab == GREY) - want_grey) <= 0.03 * 300
    # Lloyd spreads them out: every terminal's nearest neighbour is more than a voxel away
    d = np.linalg.norm(x[:, None] - x[None], axis=2) + np.eye(300)
    assert d.min(axis=1).min() > 2e-3


def test_measured_schedule_sets_t_init_from_the_median_uphill_pumping_change(small_tissue):
    p = Params(
        n_end=30,
        steps=10_000,
        t_schedule="measured",
        t_init_accept=0.25,
        t_final_ratio=1e-3,
        t_probe_moves=500,
    )
    ann = Annealer(small_tissue, ROOT, p, seed=3)
    pr = ann.probe
    assert pr["t_init"] == pytest.approx(-pr["uphill_median"] / math.log(0.25), rel=1e-12)
    assert ann.temperature == pr["t_init"]
    # probing changed nothing: the running sums are those of the tree
    ref = full_cost(ann.tree.parent, ann.tree.pos, small_tissue, p)
    assert ann.current_costs().c_w == pytest.approx(ref.c_w, rel=1e-9)
    ann.run(5_000)
    assert ann.temperature == pytest.approx(pr["t_init"] * 1e-3**0.5, rel=1e-9)
    ann.run(10**9)
    assert ann.temperature == pytest.approx(pr["t_init"] * 1e-3, rel=1e-9)


def test_cost_never_rises_at_zero_temperature_with_every_option(small_tissue):
    p = Params(
        n_end=16,
        steps=3000,
        t_init=1e-300,
        t_final=1e-300,
        init_tree="constructive",
        w_swap_local=0.2,
        w_bif_opt=0.2,
        w_term_aim=0.05,
        swap_relax="fermat",
        knn_k=5,
    )
    assert_cost_never_rises(Annealer(small_tissue, ROOT, p, seed=6), 3000)


def test_the_papers_defaults_leave_every_option_off():
    p = Params()
    assert p.kind_weights[5:] == (0.0, 0.0, 0.0)
    assert (p.swap_relax, p.t_schedule, p.init_tree) == ("off", "paper", "random")
    assert preset("paper") == p


def test_savo_fast_preset_is_valid_and_keeps_the_papers_moves():
    p = preset("savo-fast")
    assert p.init_tree == "constructive" and p.t_schedule == "measured"
    assert all(w > 0 for w in p.move_weights)  # the paper's five keep the chain ergodic
    assert set(PRESETS["savo-fast"]) <= set(Params.names())


@pytest.mark.parametrize(
    "bad, name",
    [
        ({"swap_relax": "sometimes"}, "swap_relax"),
        ({"t_schedule": "fast"}, "t_schedule"),
        ({"init_tree": 1}, "init_tree"),
        ({"t_init_accept": 1.0}, "t_init_accept"),
        ({"t_final_ratio": 0.0}, "t_final_ratio"),
        ({"knn_k": 0}, "knn_k"),
        ({"w_swap_local": -0.1}, "w_swap_local"),
        ({"cco_candidates": 2.5}, "cco_candidates"),
    ],
)
def test_nonsense_option_values_are_refused_naming_the_option(bad, name):
    with pytest.raises(ParamError, match=name):
        Params.from_dict(bad)


def test_every_option_has_a_documented_field_for_the_form():
    for name in (
        "w_swap_local",
        "w_bif_opt",
        "w_term_aim",
        "swap_relax",
        "knn_k",
        "knn_rebuild_steps_per_node",
        "aim_reach",
        "t_schedule",
        "t_init_accept",
        "t_final_ratio",
        "t_probe_moves",
        "init_tree",
        "cco_candidates",
        "init_lloyd_iterations",
    ):
        md = Params.describe(name)
        assert md["doc"]
        assert md.get("choices") or md.get("lo") is not None
