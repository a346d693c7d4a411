"""With every option on: same seed, same tree; chunking and stop-and-resume change nothing; the
paper's path draws the same numbers as before the options existed."""

from __future__ import annotations

import numpy as np
import pytest
from core_helpers import stopped_and_resumed

from savo_gui.core.annealer import Annealer, CheckpointError
from savo_gui.core.params import Params

ROOT = (-10.0, -6.0, -4.0)


def _params(**kw):
    base = dict(
        n_end=24,
        steps=24_000,
        checkpoint_every_steps=7_000,
        init_tree="constructive",
        t_schedule="measured",
        t_init_accept=0.3,
        t_final_ratio=1e-5,
        t_probe_moves=200,
        w_swap_local=0.15,
        w_bif_opt=0.15,
        w_term_aim=0.03,
        swap_relax="fermat",
        knn_k=6,
        knn_rebuild_steps_per_node=125,  # a rebuild every 3000 steps
    )
    base.update(kw)
    return Params(**base)


def _same(a: Annealer, b: Annealer):
    for x, y in zip(a.best_arrays(), b.best_arrays()):
        assert np.array_equal(x, y)
    for x, y in zip(a.tree, b.tree):
        assert np.array_equal(x, y)
    assert np.array_equal(a.knn, b.knn)
    assert a.best_costs() == b.best_costs()
    assert np.array_equal(a.rng, b.rng) and np.array_equal(a.fs, b.fs)
    assert np.array_equal(a.xs, b.xs)


def test_same_seed_and_options_give_a_bit_identical_tree_and_chunking_changes_nothing(
    small_tissue,
):
    a = Annealer(small_tissue, ROOT, _params(), seed=4)
    a.run(10**9)
    b = Annealer(small_tissue, ROOT, _params(), seed=4)
    rng = np.random.default_rng(0)
    while not b.done:
        b.run(int(rng.integers(1, 2500)))
        b.best_tree()  # reading the best tree mid-run must not perturb the run
    _same(a, b)
    c = Annealer(small_tissue, ROOT, _params(), seed=5)
    c.run(10**9)
    assert not np.array_equal(a.best_arrays().pos, c.best_arrays().pos)


@pytest.mark.parametrize("stop_at", [1, 2_999, 3_000, 7_000, 12_345])
def test_stopped_and_resumed_run_with_options_ends_bit_identical(small_tissue, tmp_path, stop_at):
    p = _params()
    ref, resumed = stopped_and_resumed(small_tissue, ROOT, p, 9, stop_at, tmp_path)
    _same(ref, resumed)


def test_a_checkpoint_without_the_neighbour_table_is_refused_for_local_swaps(
    small_tissue, tmp_path
):
    plain = _params(w_swap_local=0.0)
    ann = Annealer(small_tissue, ROOT, plain, seed=1)
    ann.run(100)
    ck = ann.save_checkpoint(tmp_path / "c.npz")
    with pytest.raises(CheckpointError, match="neighbour table"):
        Annealer.from_checkpoint(ck, small_tissue, _params())


@pytest.mark.parametrize(
    "topology, c_s, c_w, c_v, rng",
    [
        (
            "stationary",
            462,
            3.3724202013322985e-05,
            0.0010371606447918105,
            [6101774646491842669, 17691680611827439052, 10913088335744377834, 5687203875821319667],
        ),
        (
            "swaps",
            701,
            2.7313600371427416e-05,
            0.000851929564824078,
            [13269152191001824826, 14824029883287697612, 15176375372788508738, 3548953525199057465],
        ),
    ],
)
def test_the_paper_path_draws_the_numbers_it_drew_before_the_options(
    small_tissue, topology, c_s, c_w, c_v, rng
):
    # the options' zero weights must not move the paper's bins nor its draws: these figures
    # were recorded with the engine before the options existed (commit 1e762d8), seed 4
    p = Params(
        n_end=24,
        steps=30_000,
        t_init=1e4,
        t_final=1e-6,
        init_topology=topology,
        init_swaps_per_node=100,
        checkpoint_every_steps=7_000,
    )
    ann = Annealer(small_tissue, ROOT, p, seed=4)
    ann.run(10**9)
    c = ann.best_costs()
    assert (c.c_s, c.c_w, c.c_v) == (c_s, c_w, c_v)
    assert ann.rng.tolist() == rng
