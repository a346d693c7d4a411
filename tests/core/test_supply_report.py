"""Every chunk report says how the current tree's supply spheres cover the tissue (the voxels
no sphere holds and those two or more hold) exactly as the plain-numpy reference counts them,
read from the engine's own sphere counts without changing the run; the run directory keeps
them in progress.csv, and cost.json the final tree's, with its blood volume."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest

from savo_gui.core.annealer import Annealer, Supply
from savo_gui.core.params import Params
from savo_gui.core.reference import full_cost
from savo_gui.io.rundir import RunDirectory, RunService, run_chunks
from savo_gui.io.treecsv import read_tree_csv

ROOT = (-10.0, -6.0, -4.0)


def _params(**kw):
    base = dict(n_end=16, steps=24_000, t_init=1e3, checkpoint_every_steps=7_000)
    return Params(**{**base, **kw})


@pytest.mark.parametrize("kw", [{}, {"w_term_aim": 0.05, "w_swap_local": 0.1}])
def test_reported_supply_is_the_reference_count_of_the_current_tree(small_tissue, kw):
    p = _params(**kw)
    ann = Annealer(small_tissue, ROOT, p, seed=7)
    n_tissue = int(np.count_nonzero(small_tissue.labels))
    seen = set()
    while not ann.done:
        rep = ann.run(2_500)
        rc = full_cost(ann.tree.parent, ann.tree.pos, small_tissue, p)
        assert rep.supply == Supply(n_tissue, rc.uncovered_voxels, rc.overlap_voxels)
        assert rep.current.c_s == rc.c_s
        assert rep.current.blood_volume_ml == pytest.approx(rc.blood_volume_m3 * 1e6, rel=1e-9)
        assert rep.n_end == 16
        seen.add((rc.uncovered_voxels, rc.overlap_voxels))
    assert len(seen) > 2  # the counts moved as the tree did


def test_short_chunks_count_the_supply_ever_less_often_up_to_supply_every_steps(
    small_tissue,
):
    ann = Annealer(small_tissue, ROOT, _params(steps=5_000), seed=1)
    every = ann.supply_every_steps
    assert every == int(0.25 * small_tissue.labels.size)  # a quarter of a step per voxel
    counted = []
    while not ann.done:
        rep = ann.run(50)
        if rep.supply is not None:
            counted.append(rep.step)
            rc = full_cost(ann.tree.parent, ann.tree.pos, small_tissue, ann.params)
            assert rep.supply.uncovered_voxels == rc.uncovered_voxels
    assert counted[0] == 50 and counted[-1] == 5_000
    # early after every chunk, while a tenth of the steps done is less than a chunk; then
    # once a tenth of the steps done, at most supply_every_steps, have passed
    for a, b in zip(counted[:-2], counted[1:-1]):
        want = min(every, a // 10)
        assert want <= b - a < want + 50, (a, b)
    assert counted[-2] - counted[-3] >= every


def test_counting_the_supply_after_every_chunk_changes_nothing(small_tissue):
    one = Annealer(small_tissue, ROOT, _params(), seed=3)
    one.run(10**9)
    many = Annealer(small_tissue, ROOT, _params(), seed=3)
    while not many.done:
        many.run(777)
        many.supply()
    for a, b in zip([*one.tree, *one.best_arrays()], [*many.tree, *many.best_arrays()]):
        assert np.array_equal(a, b)
    assert np.array_equal(one.rng, many.rng) and one.best_costs() == many.best_costs()


def test_progress_csv_keeps_the_supply_and_cost_json_the_final_trees(small_tissue, tmp_path):
    p = _params()
    rd = RunDirectory.create(tmp_path / "run", small_tissue, ROOT, p, seed=5)
    service = RunService(run_chunks(rd.new_annealer(), rd, chunk_steps=3_000))
    reports = [got.report for got in service]
    with open(rd.path / "progress.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [int(r["uncovered_voxels"]) for r in rows] == [
        r.supply.uncovered_voxels for r in reports
    ]
    assert [int(r["overlap_voxels"]) for r in rows] == [r.supply.overlap_voxels for r in reports]
    cost = service.result["cost"]
    tree = read_tree_csv(rd.path / "tree.csv")
    kids = np.flatnonzero(tree.parent >= 0)
    r_m, len_m = tree.radius_mm[kids] * 1e-3, tree.compartment_length_mm[kids] * 1e-3
    assert cost["blood_volume_ml"] == pytest.approx(
        float(np.sum(math.pi * r_m**2 * len_m)) * 1e6, rel=1e-9
    )
    assert cost["C_v"] == pytest.approx(p.m_b_w_per_m3 * cost["blood_volume_ml"] * 1e-6)
    # C_s is its two parts: 10 per unsupplied voxel, and the overlap's (b - 1)^2 >= 1 each
    assert cost["C_s"] >= 10 * cost["uncovered_voxels"] + cost["overlap_voxels"]
    assert 0 < cost["overlap_voxels"] < cost["n_tissue_voxels"]
