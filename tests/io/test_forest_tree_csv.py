"""tree.csv of a forest: the inlet column, exact round trips with the engine's node numbers,
old files without the column read as one inlet named "root", and read_tree_csv refuses a
forest with a message naming read_forest."""

from __future__ import annotations

import numpy as np
import pytest
from forest_helpers import forest_from_terminals, three_inlet_forest

from savo_gui.io.treecsv import (
    FOREST_CSV_COLUMNS,
    TREE_CSV_COLUMNS,
    TreeCSVError,
    read_forest,
    read_tree_csv,
    write_forest,
    write_tree_csv,
    write_tree_csv_arrays,
)
from savo_gui.model.forest import ROOT_NAME, Forest, Inlet

OLD = [",".join(TREE_CSV_COLUMNS), "0,-1,0,0,0,1,3,2", "1,0,0,0,1,1,3,2"]
OLD += ["2,1,1,0,2,0.5,1.5,1", "3,1,-1,0,2,0.5,1.5,1"]


def test_a_forest_is_written_with_the_inlet_name_on_every_row_in_node_order(tmp_path):
    forest = three_inlet_forest()
    lines = write_forest(tmp_path / "tree.csv", forest).read_text().splitlines()
    assert lines[0] == ",".join(FOREST_CSV_COLUMNS)
    rows = [ln.split(",") for ln in lines[1:]]
    assert [int(r[0]) for r in rows] == list(range(24))
    # the inlets are nodes 0..2 with parent -1, each named on its own row
    assert [(r[1], r[8]) for r in rows[:3]] == [("-1", "ICA-L"), ("-1", "ICA-R"), ("-1", "BA")]
    assert all(int(r[1]) >= 0 for r in rows[3:])
    table, inlet = forest.node_table()
    assert [r[8] for r in rows] == [forest.names[i] for i in inlet]
    # n_terminals per tree: each inlet row holds its own tree's N_end
    assert [int(r[7]) for r in rows[:3]] == [4, 4, 4]


def test_a_forest_survives_write_and_read_with_node_numbers_and_inlets(tmp_path):
    forest = three_inlet_forest()
    (tmp_path / "run").mkdir()
    p = write_forest(tmp_path / "run" / "tree.csv", forest)
    back = read_forest(tmp_path / "run")
    assert isinstance(back, Forest) and back.name == "run"
    assert back.names == ("ICA-L", "ICA-R", "BA")
    for a, b, inl in zip(forest.trees, back.trees, back.inlets):
        np.testing.assert_array_equal(np.sort(a.ids), np.sort(b.ids))
        np.testing.assert_array_equal(a.node_table().xyz_mm, b.node_table().xyz_mm)
        np.testing.assert_array_equal(a.n_terminals, b.n_terminals)
        assert inl.xyz_mm == tuple(b.xyz_mm[0])  # the inlet's position is its row's
        assert b.meta["inlet"] == inl.name
    np.testing.assert_array_equal(back.flow_per_inlet_ml_per_min(), [2.0, 2.0, 2.0])
    # write(read(f)) == f byte for byte
    again = write_forest(tmp_path / "again.csv", back)
    assert again.read_bytes() == p.read_bytes()
    # and write_tree_csv hands a forest to write_forest
    assert write_tree_csv(back, tmp_path / "b.csv").read_bytes() == p.read_bytes()


def test_the_runs_inlets_give_flow_modes_and_must_match_the_files_names(tmp_path):
    p = write_forest(tmp_path / "tree.csv", three_inlet_forest())
    given = (
        Inlet("ICA-L", (0, 0, 0)),
        Inlet("ICA-R", (0, 0, 0)),
        Inlet("BA", (0, 0, 0), "prescribed", 150.0),
    )
    f = read_forest(p, inlets=given)
    assert f.inlets[2].prescribed and f.inlets[2].flow_ml_per_min == 150.0
    assert f.inlets[0].xyz_mm == (-8.0, 6.0, -10.0)  # positions are the file's
    with pytest.raises(TreeCSVError, match="ICA-L, ICA-R, BA.*same, in order"):
        read_forest(p, inlets=given[::-1])


def test_an_old_file_without_the_column_is_one_inlet_named_root(tmp_path):
    p = tmp_path / "tree.csv"
    p.write_text("\n".join(OLD) + "\n")
    f = read_forest(p)
    assert f.names == (ROOT_NAME,) and f.inlets[0].xyz_mm == (0.0, 0.0, 0.0)
    assert f.trees[0].n_terminals_total == 2
    # the old reader reads it as before, and writes it back unchanged
    assert write_tree_csv(read_tree_csv(p), tmp_path / "b.csv").read_text() == p.read_text()


def test_read_tree_csv_reads_a_one_inlet_forest_file_and_refuses_several(tmp_path):
    one = Forest.single(read_tree_csv_from(tmp_path), Inlet("ICA-L", (0, 0, 0)))
    p1 = write_forest(tmp_path / "one.csv", one)
    t = read_tree_csv(p1)
    assert t.n_nodes == 4 and t.meta["inlet"] == "ICA-L"
    p3 = write_forest(tmp_path / "three.csv", three_inlet_forest())
    with pytest.raises(TreeCSVError, match=r"3 inlets \(ICA-L, ICA-R, BA\).*read_forest"):
        read_tree_csv(p3)


def read_tree_csv_from(tmp_path):
    p = tmp_path / "old.csv"
    p.write_text("\n".join(OLD) + "\n")
    return read_tree_csv(p)


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda r: r[:8] + ["BA"] if r[0] == "5" else r, "node 5 says inlet 'BA'"),
        (lambda r: r[:8] + ["ICA-L"] if r[0] == "2" else r, "share the name 'ICA-L'"),
        (lambda r: r[:8] + [" "] if r[0] == "4" else r, "inlet column is empty"),
        (lambda r: r[:1] + ["-1"] + r[2:] if r[0] == "7" else r, "nodes 0, 1, 2, 7 have parent -1"),
    ],
)
def test_a_forest_file_at_odds_with_itself_is_refused(tmp_path, edit, message):
    p = write_forest(tmp_path / "tree.csv", three_inlet_forest())
    lines = p.read_text().splitlines()
    rows = [lines[0]] + [",".join(edit(ln.split(","))) for ln in lines[1:]]
    p.write_text("\n".join(rows) + "\n")
    with pytest.raises(TreeCSVError, match=message):
        read_forest(p)


def test_a_forest_not_in_engine_numbering_is_numbered_inlets_first(tmp_path):
    a = Inlet("A", (0, 0, 0))
    b = Inlet("B", (10, 0, 0))
    f = forest_from_terminals([a, b], [[(0, 5, 0), (0, -5, 0)], [(10, 5, 0)]])
    # renumber the trees' ids away from the engine's numbering (as an SWC forest would be)
    for t in f.trees:
        t.ids = t.ids + 100
    back = read_forest(write_forest(tmp_path / "t.csv", f))
    assert back.names == ("A", "B")
    assert [int(t.ids[0]) for t in back.trees] == [0, 1]
    assert back.n_terminals_per_inlet().tolist() == [2, 1]


def test_the_engines_arrays_with_inlet_indices_write_the_same_file_as_the_forest(tmp_path):
    forest = three_inlet_forest()
    table, inlet = forest.node_table()
    p = write_tree_csv_arrays(
        tmp_path / "arrays.csv",
        xyz_mm=table.xyz_mm,
        parent=table.parent,
        radius_mm=table.radius_mm,
        flow_ml_per_min=table.flow_ml_per_min,
        n_terminals=table.n_terminals,
        inlet=inlet,
        inlet_names=forest.names,
    )
    assert p.read_bytes() == write_forest(tmp_path / "f.csv", forest).read_bytes()
    bad = inlet.copy()
    bad[[0, 1]] = bad[[1, 0]]  # the inlets out of order
    with pytest.raises(TreeCSVError, match="must be the 3 inlets, in order"):
        write_tree_csv_arrays(
            tmp_path / "bad.csv",
            xyz_mm=table.xyz_mm,
            parent=table.parent,
            radius_mm=table.radius_mm,
            flow_ml_per_min=table.flow_ml_per_min,
            n_terminals=table.n_terminals,
            inlet=bad,
            inlet_names=forest.names,
        )
