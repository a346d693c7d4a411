"""The exclusion ceiling (Params.exclusion_ceiling = "initial"): no accepted move takes C_o
above the initial tree's, so with fixed terminals and A_o = 0 the best tree is no worse than its
start on any term; without the ceiling the same run does go above (the test can fail)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from savo_gui.core import kernels as K
from savo_gui.core.annealer import Annealer
from savo_gui.core.params import Params
from savo_gui.core.reference import full_cost

ROOT = np.array([-10.0, -6.0, -4.0]) + np.array([0.137, 0.291, 0.173])
N_END = 24
STEPS = 6000


def _start(tissue):
    """A tree annealed under the paper's cost (A_o on: C_o low), so that a run with A_o = 0
    would trade exclusion for pumping."""
    ann = Annealer(tissue, ROOT, Params(n_end=N_END, steps=STEPS, t_init=1e-3, t_final=1e-9), 2)
    ann.run(STEPS)
    return ann.best_arrays()


def _params(ceiling: str) -> Params:
    return Params(
        n_end=N_END,
        steps=STEPS,
        t_init=1e-3,
        t_final=1e-9,
        a_o=0.0,
        terminal_positions="fixed",
        exclusion_ceiling=ceiling,
    )


def _reference(ann, arrays, params):
    return full_cost(arrays.parent, arrays.pos, ann.tissue, params)


@pytest.mark.parametrize("ceiling", ["initial", "off"])
def test_no_move_takes_c_o_above_the_start(small_tissue, ceiling):
    params = _params(ceiling)
    ann = Annealer(small_tissue, ROOT, params, seed=2, initial=_start(small_tissue))
    start = _reference(ann, ann.best_arrays(), params)
    assert start.c_o > 0  # otherwise the ceiling would be trivial
    assert ann.fs[K.F_COMAX] == (ann.fs[K.F_CO] if ceiling == "initial" else math.inf)
    highest = 0.0
    for _ in range(STEPS // 50):
        ann.run(50)
        highest = max(highest, ann.fs[K.F_CO])
        if ceiling == "initial":
            assert ann.fs[K.F_CO] <= ann.fs[K.F_COMAX]
    cur = _reference(ann, ann.tree, params)
    assert cur.c_o == pytest.approx(ann.fs[K.F_CO], rel=1e-9, abs=1e-30)
    best = _reference(ann, ann.best_arrays(), params)
    assert best.c_w + best.c_v < start.c_w + start.c_v  # the pumping term fell
    assert best.c_s == start.c_s  # fixed terminals: the same supply
    if ceiling == "initial":
        assert highest <= start.c_o * (1 + 1e-9)
        assert best.c_o <= start.c_o * (1 + 1e-9)
    else:
        assert highest > start.c_o * 1.01  # the control: without it C_o goes above its start


def test_the_ceiling_survives_a_checkpoint_and_old_checkpoints_have_none(small_tissue, tmp_path):
    params = _params("initial")
    ann = Annealer(small_tissue, ROOT, params, seed=2, initial=_start(small_tissue))
    ann.run(1000)
    ann.save_checkpoint(tmp_path / "c.npz")
    back = Annealer.from_checkpoint(tmp_path / "c.npz", small_tissue, params)
    assert back.fs[K.F_COMAX] == ann.fs[K.F_COMAX] < math.inf
    ann.run(2000)
    back.run(2000)
    assert np.array_equal(back.tree.pos, ann.tree.pos)
    # a checkpoint from before the ceiling existed: its slot is missing, and there is none
    d = ann.state_dict()
    keep = [i for i, n in enumerate(K.FS_NAMES) if n != "C_o_max"]
    d["fs"] = d["fs"][keep]
    d["fs_names"] = np.array([K.FS_NAMES[i] for i in keep])
    old = Annealer(small_tissue, None, params, 2, inlets=ann.inlets, _state=d)
    assert old.fs[K.F_COMAX] == math.inf
