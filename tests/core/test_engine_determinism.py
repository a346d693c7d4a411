"""Same seed, same tree; stopped-and-resumed runs end bit-identical; checkpoints are safe."""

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
        steps=30_000,
        t_init=1e4,
        t_final=1e-6,
        init_swaps_per_node=100,
        checkpoint_every_steps=7_000,
    )
    base.update(kw)
    return Params(**base)


def _same_tree(a: Annealer, b: Annealer):
    ta, tb = a.best_arrays(), b.best_arrays()
    for x, y in zip(ta, tb):
        assert np.array_equal(x, y)
    for x, y in zip(a.tree, b.tree):
        assert np.array_equal(x, y)
    assert a.best_costs() == b.best_costs()
    assert np.array_equal(a.rng, b.rng)


def test_same_seed_and_parameters_give_a_bit_identical_tree(small_tissue):
    a = Annealer(small_tissue, ROOT, _params(), seed=4)
    b = Annealer(small_tissue, ROOT, _params(), seed=4)
    a.run(10**9)
    b.run(10**9)
    _same_tree(a, b)
    c = Annealer(small_tissue, ROOT, _params(), seed=5)
    c.run(10**9)
    assert not np.array_equal(a.best_arrays().pos, c.best_arrays().pos)


def test_chunking_does_not_change_the_result(small_tissue):
    a = Annealer(small_tissue, ROOT, _params(), seed=4)
    a.run(10**9)
    b = Annealer(small_tissue, ROOT, _params(), seed=4)
    rng = np.random.default_rng(0)
    while not b.done:
        b.run(int(rng.integers(1, 3000)))
        b.best_tree()  # reading the best tree mid-run must not perturb the run
    _same_tree(a, b)


@pytest.mark.parametrize("stop_at", [1, 6_999, 7_000, 12_345])
def test_stopped_and_resumed_run_ends_bit_identical(small_tissue, tmp_path, stop_at):
    p = _params()
    ref, resumed = stopped_and_resumed(small_tissue, ROOT, p, 9, stop_at, tmp_path)
    _same_tree(ref, resumed)


def test_a_corrupt_checkpoint_is_refused_and_the_previous_one_kept(small_tissue, tmp_path):
    p = _params()
    ann = Annealer(small_tissue, ROOT, p, seed=1)
    ann.run(1000)
    ck = tmp_path / "checkpoint.npz"
    ann.save_checkpoint(ck)
    ann.run(1000)
    ann.save_checkpoint(ck)
    prev = tmp_path / "checkpoint.prev.npz"
    assert prev.exists()
    blob = bytearray(ck.read_bytes())
    blob[len(blob) // 2] ^= 0xFF
    ck.write_bytes(bytes(blob))
    with pytest.raises(CheckpointError, match="corrupt"):
        Annealer.from_checkpoint(ck, small_tissue, p)
    old = Annealer.from_checkpoint(prev, small_tissue, p)
    assert old.step == 1000
    ck.write_bytes(ck.read_bytes()[:100])  # truncated
    with pytest.raises(CheckpointError):
        Annealer.from_checkpoint(ck, small_tissue, p)
    ck.write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match="not a SAVO checkpoint"):
        Annealer.from_checkpoint(ck, small_tissue, p)


def test_a_checkpoint_of_another_tissue_is_refused(small_tissue, tmp_path):
    p = _params()
    ann = Annealer(small_tissue, ROOT, p, seed=1)
    ck = ann.save_checkpoint(tmp_path / "c.npz")
    labels = small_tissue.labels.copy()
    labels[labels == 2] = 1
    from savo_gui.core.tissue import Tissue

    other = Tissue(labels, small_tissue.affine)
    with pytest.raises(CheckpointError, match="different tissue"):
        Annealer.from_checkpoint(ck, other, p)
