"""Run directory tree.csv: exact round trips, contract checks, same tree object as SWC."""

from __future__ import annotations

import numpy as np
import pytest

from savo_gui.io.swc import read_swc, write_swc
from savo_gui.io.treecsv import (
    TREE_CSV_COLUMNS,
    TreeCSVError,
    read_tree_csv,
    write_tree_csv,
    write_tree_csv_arrays,
)
from savo_gui.model.tree import VascularTree


def engine_like_arrays(rng, n_end=20):
    """Arrays as the engine holds them: nodes not in topological order, float64 metres."""
    parent = [-1, 0]
    leaves = [1]
    while len(leaves) < n_end:
        leaf = leaves.pop(int(rng.integers(len(leaves))))
        parent += [leaf, leaf]
        leaves += [len(parent) - 2, len(parent) - 1]
    n = len(parent)
    perm = np.concatenate(([0], 1 + rng.permutation(n - 1)))
    inv = np.argsort(perm)
    p = np.array(parent)[perm]
    par = np.where(p < 0, -1, inv[np.maximum(p, 0)])
    t = VascularTree(np.zeros((n, 3)), par, np.ones(n))
    nterm = np.empty(n, np.int64)
    nterm[t.ids] = t.n_terminals
    pos_m = rng.normal(size=(n, 3)) * 0.05
    flow = nterm * 0.1 / n_end
    return par, pos_m, nterm, flow


def test_engine_arrays_survive_write_and_read_to_the_last_bit(tmp_path):
    par, pos_m, nterm, flow = engine_like_arrays(np.random.default_rng(0))
    radius = 1.5 * (nterm / nterm[0]) ** (1 / 3.2)
    p = write_tree_csv_arrays(
        tmp_path / "tree.csv",
        xyz_mm=pos_m * 1e3,
        parent=par,
        radius_mm=radius,
        flow_ml_per_min=flow,
        n_terminals=nterm,
    )
    assert p.read_text().splitlines()[0] == ",".join(TREE_CSV_COLUMNS)
    t = read_tree_csv(p)
    back = np.empty_like(pos_m)
    back[t.ids] = t.xyz_mm * 1e-3
    # %.17g mm -> m recovers the metres to within one rounding
    np.testing.assert_allclose(back, pos_m, rtol=2.3e-16, atol=0)
    r = np.empty(len(par))
    r[t.ids] = t.radius_mm
    np.testing.assert_array_equal(r, radius)


def test_reading_and_writing_a_tree_csv_reproduces_the_file_byte_for_byte(tmp_path):
    par, pos_m, nterm, flow = engine_like_arrays(np.random.default_rng(1))
    a = write_tree_csv_arrays(
        tmp_path / "a.csv",
        xyz_mm=pos_m * 1e3,
        parent=par,
        radius_mm=np.ones(len(par)),
        flow_ml_per_min=flow,
        n_terminals=nterm,
    )
    b = write_tree_csv(read_tree_csv(a), tmp_path / "b.csv")
    assert a.read_bytes() == b.read_bytes()


def test_the_peer_run_tree_reads_as_a_vascular_tree_with_consistent_counts(peer_run):
    t = read_tree_csv(peer_run)  # a run directory, found through its tree.csv
    assert isinstance(t, VascularTree)
    assert t.n_nodes == 8000 and t.n_terminals_total == 4000
    assert t.n_children[0] == 1 and t.meta["defects"] == []
    assert t.root_flow_ml_per_min == pytest.approx(435.059544)
    assert t.segments().n == 7999  # every tree.csv node is a branch point or a terminal


def test_tree_csv_and_swc_of_one_tree_give_the_same_segments(tmp_path, flow_tree):
    a = read_tree_csv(write_tree_csv(flow_tree, tmp_path / "tree.csv"))
    b = read_swc(write_swc(flow_tree, tmp_path / "tree.swc"))
    sa, sb = a.segments(), b.segments()
    np.testing.assert_array_equal(sa.parent, sb.parent)
    np.testing.assert_allclose(sa.length_mm, sb.length_mm)
    np.testing.assert_allclose(sa.radius_mm, sb.radius_mm)
    np.testing.assert_allclose(sa.flow_ml_per_min, flow_tree.segments().flow_ml_per_min)
    assert np.all(np.isnan(sb.flow_ml_per_min))  # SWC carries no flow


@pytest.mark.parametrize(
    "rows, match",
    [
        (["node,parent,x,y,z,r,f,n"], "header must be"),
        ([",".join(TREE_CSV_COLUMNS), "0,-1,0,0,0,1,1,1", "1,0,0,0,1,1,1,2"], "n_terminals 2"),
        ([",".join(TREE_CSV_COLUMNS), "0,1,0,0,0,1,1,1", "1,-1,0,0,1,1,1,1"], "node 0"),
        ([",".join(TREE_CSV_COLUMNS), "0,-1,0,0,0,1,1,1", "2,0,0,0,1,1,1,1"], "0..1"),
        ([",".join(TREE_CSV_COLUMNS), "0,-1,0,0,0,1,1"], "expected 8 fields"),
    ],
)
def test_a_tree_csv_breaking_the_contract_is_refused(tmp_path, rows, match):
    p = tmp_path / "tree.csv"
    p.write_text("\n".join(rows) + "\n")
    with pytest.raises(TreeCSVError, match=match):
        read_tree_csv(p)


def test_the_engines_tree_csv_writer_and_this_one_write_identical_files(tmp_path):
    # the engine hands its tree out as the model tree, ids = engine node numbers
    # (Annealer.best_tree), and the run directory writes it with write_tree_csv
    par, pos_m, nterm, flow = engine_like_arrays(np.random.default_rng(4))
    radius = 1.5 * (nterm / nterm[0]) ** (1 / 3.2)
    snap = VascularTree(pos_m * 1e3, par, radius, flow, ids=np.arange(len(par)))
    write_tree_csv(snap, tmp_path / "engine.csv")
    mine = write_tree_csv_arrays(
        tmp_path / "mine.csv",
        xyz_mm=pos_m * 1e3,
        parent=par,
        radius_mm=radius,
        flow_ml_per_min=flow,
        n_terminals=nterm,
    )
    assert (tmp_path / "engine.csv").read_bytes() == mine.read_bytes()
    # and the engine's files read here as a VascularTree
    t = read_tree_csv(tmp_path / "engine.csv")
    assert t.n_terminals_total == int(nterm[0])
