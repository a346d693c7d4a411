"""One tree model, one tree.csv reader and writer: the engine's tree is the model tree, the run
directory writes it in the engine's node order and reads it back, and every problem with a
file is a TreeCSVError (the reader forgives what hand edits and spreadsheets do)."""

from __future__ import annotations

import numpy as np
import pytest

from savo_gui.core.annealer import Annealer
from savo_gui.core.params import Params
from savo_gui.io.rundir import RunDirectory, score_tree
from savo_gui.io.treecsv import (
    TREE_CSV_COLUMNS,
    TreeCSVError,
    read_tree_csv,
    write_forest,
    write_tree_csv,
)
from savo_gui.model.tree import VascularTree

ROOT = (-10.0, -6.0, -4.0)
HEADER = ",".join(TREE_CSV_COLUMNS)
Y = ["0,-1,0,0,0,1,3,2", "1,0,0,0,1,1,3,2", "2,1,1,0,2,0.5,1.5,1", "3,1,-1,0,2,0.5,1.5,1"]


@pytest.fixture
def annealed(small_tissue):
    p = Params(n_end=16, steps=3000, init_swaps_per_node=20)
    ann = Annealer(small_tissue, ROOT, p, seed=5)
    ann.run(3000)
    return small_tissue, ann


def test_the_engines_tree_is_the_model_tree_with_engine_numbers_as_ids(annealed):
    _tissue, ann = annealed
    tree, arr = ann.best_tree(), ann.best_arrays()
    assert isinstance(tree, VascularTree) and tree.n_nodes == 32
    assert tree.n_terminals_total == 16 and int(tree.n_terminals[0]) == 16
    t = tree.node_table()
    np.testing.assert_array_equal(t.node, np.arange(32))
    np.testing.assert_array_equal(t.parent, arr.parent)
    np.testing.assert_array_equal(t.xyz_mm, arr.pos * 1e3)
    np.testing.assert_array_equal(t.n_terminals, arr.nterm)
    # the engine numbers its terminals N_end..2 N_end-1
    np.testing.assert_array_equal(np.sort(tree.ids[tree.is_terminal]), np.arange(16, 32))


def test_the_run_directory_writes_rows_in_engine_order_and_reads_the_model_tree(annealed, tmp_path):
    tissue, ann = annealed
    rd = RunDirectory.create(tmp_path / "run", tissue, ROOT, ann.params, 5)
    rd.write_best(ann)
    lines = (rd.path / "tree.csv").read_text().splitlines()
    assert lines[0] == HEADER + ",inlet"  # a run directory's names the inlet of every row
    arr = ann.best_arrays()
    for i, line in enumerate(lines[1:]):
        f = line.split(",")
        assert int(f[0]) == i and int(f[1]) == arr.parent[i]
        assert f[2] == f"{arr.pos[i, 0] * 1e3:.17g}"
        assert f[-1] == "root"
    back = rd.read_tree()
    assert isinstance(back, VascularTree) and back.name == "run"
    # write(read(f)) == f (the forest's writer keeps the inlet column; the tree's writer the
    # other eight), and the score of the file is the score of the engine's tree
    again = write_forest(tmp_path / "again.csv", rd.read_forest())
    assert again.read_bytes() == (rd.path / "tree.csv").read_bytes()
    eight = write_tree_csv(back, tmp_path / "eight.csv").read_text().splitlines()
    assert eight == [ln.rsplit(",", 1)[0] for ln in lines]
    assert score_tree(back, tissue, ann.params) == score_tree(ann.best_tree(), tissue, ann.params)


@pytest.mark.parametrize(
    "text",
    [
        "\n".join([HEADER, *Y]) + "\n",
        "\ufeff" + "\r\n".join([HEADER, *Y]) + "\r\n",  # a spreadsheet's BOM and CRLF
        "\n".join(["# SAVO tree, by hand", "", HEADER, *Y[::-1], "", "# end"]) + "\n",
        "\n".join(["# " + HEADER, *Y]) + "\n",  # the header as a comment
        "\n".join([HEADER.replace(",", " , "), *(r + "  # a note" for r in Y)]) + "\n",
        "\n".join([HEADER, "0,-1,0,0,0,1,3,2.0", "1.0,0,0,0,1,1,3,2", *Y[2:]]) + "\n",
    ],
    ids=["plain", "bom-crlf", "comments-blanks-any-order", "commented-header", "spaces", "x.0"],
)
def test_the_reader_forgives_hand_edits(tmp_path, text):
    p = tmp_path / "tree.csv"
    p.write_bytes(text.encode("utf-8"))
    t = read_tree_csv(p)
    assert t.n_nodes == 4 and t.n_terminals_total == 2
    np.testing.assert_array_equal(t.node_table().parent, [-1, 0, 1, 1])
    np.testing.assert_allclose(t.node_table().radius_mm, [1, 1, 0.5, 0.5])


@pytest.mark.parametrize(
    "content, match",
    [
        (None, "no such file"),
        (b"", "empty file"),
        (b"\n# nothing\n", "empty file"),
        (HEADER.encode() + b"\n", "no nodes"),
        (b"\xff\xfe\x00n\x00o", "not a text file"),
        ("\n".join([HEADER, "0,-1,0,0,0,1,3,2", "1,0,0,0,1,1,3,2.5"]).encode(), "whole number"),
        ("\n".join([HEADER, "0,-1,nan,0,0,1,3,1"]).encode(), "finite"),
        ("\n".join([HEADER, "0,-1,0,0,0,1,3,1", "1,1,0,0,1,1,3,1"]).encode(), "own parent"),
    ],
)
def test_every_problem_with_a_file_is_a_tree_csv_error(tmp_path, content, match):
    p = tmp_path / "tree.csv"
    if content is not None:
        p.write_bytes(content)
    with pytest.raises(TreeCSVError, match=match):
        read_tree_csv(p)


def test_a_directory_without_tree_csv_is_a_tree_csv_error(tmp_path):
    with pytest.raises(TreeCSVError, match="no such file"):
        read_tree_csv(tmp_path)


def test_a_tree_with_foreign_ids_is_numbered_topologically(tmp_path):
    t = VascularTree(
        np.zeros((3, 3)) + np.arange(3)[:, None], [-1, 0, 0], np.ones(3), ids=[10, 20, 30]
    )
    assert not t.ids_are_node_numbers
    np.testing.assert_array_equal(t.node_table().node, [0, 1, 2])
    lines = write_tree_csv(t, tmp_path / "t.csv").read_text().splitlines()
    assert lines[1].startswith("0,-1,0,0,0,1,")
    assert lines[2].startswith("1,0,1,1,1,1,")
