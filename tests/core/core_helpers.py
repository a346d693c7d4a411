"""Checks shared by the engine tests (the paper's path) and the quality tests (every option)."""

from __future__ import annotations

from savo_gui.core.annealer import Annealer


def assert_cost_never_rises(ann: Annealer, steps: int) -> None:
    """Run ``steps`` single steps; the weighted cost may never rise (zero temperature)."""
    p = ann.params
    prev = ann.current_costs()
    for _ in range(steps):
        ann.run(1)
        cur = ann.current_costs()
        diff = (
            p.a_wv * ((cur.c_w - prev.c_w) + (cur.c_v - prev.c_v))
            + p.a_o * (cur.c_o - prev.c_o)
            + p.a_s * (cur.c_s - prev.c_s)
        )
        assert diff <= 1e-9 * p.a_wv * (prev.c_w + prev.c_v)
        prev = cur


def stopped_and_resumed(tissue, root, params, seed, stop_at, tmp_path):
    """(uninterrupted run, run stopped at ``stop_at``, checkpointed and resumed), both done."""
    ref = Annealer(tissue, root, params, seed=seed)
    ref.run(10**9)
    first = Annealer(tissue, root, params, seed=seed)
    first.run(stop_at)
    ck = first.save_checkpoint(tmp_path / "checkpoint.npz")
    del first
    resumed = Annealer.from_checkpoint(ck, tissue, params)
    assert resumed.step == stop_at
    resumed.run(10**9)
    return ref, resumed
