"""SWC reading and writing, including the defects of the real BraVa files."""

from __future__ import annotations

import numpy as np
import pytest

from savo_gui.io.swc import SWCError, read_swc, write_swc

DEFECTIVE = (
    b"# a comment line\r\n"
    b"1 1 0 0 0 2.0 -1\r\n"
    b"2 3 0 0 3 2.0 1\r\n"
    b"3 3 0 0 7 0 2\r\n"  # zero radius
    b"4 3 1 0 8 1 3\r\n"  # node 3 has three children: a trifurcation
    b"5 3 -1 0 8 1 3\r\n"
    b"6 3 0 1 8 1 3\r\n"
    b"7 3 0 1 9 1.0\r\n"  # last line without the parent column
    b"\r"  # trailing blank CR line
)


def test_crlf_missing_parent_blank_line_zero_radius_and_trifurcation_are_survived(tmp_path):
    p = tmp_path / "bad.swc"
    p.write_bytes(DEFECTIVE)
    t = read_swc(p)
    assert t.n_nodes == 7 and t.name == "bad"
    by_id = {int(i): k for k, i in enumerate(t.ids)}
    assert t.ids[t.parent[by_id[7]]] == 6  # continues the previous row
    assert t.n_children[by_id[3]] == 3
    assert t.n_zero_radius == 1
    d = " | ".join(t.meta["defects"])
    assert "CRLF" in d and "no parent column" in d and "blank line" in d
    assert "zero radius" in d and "three or more children" in d
    # the zero radius is left out of the chain radius: segment 1 -> 3 is (2.0) only
    s = t.segments()
    assert s.radius_mm[0] == pytest.approx(2.0) and s.length_mm[0] == pytest.approx(7.0)


@pytest.mark.parametrize(
    "text, match",
    [
        (b"1 1 0 0 0 1 -1\n2 3 0 0 1 1 9\n", "parent 9, which is not in the file"),
        (b"1 1 0 0 0 1 -1\n1 3 0 0 1 1 1\n", "duplicate id"),
        (b"1 1 0 0 0 1 -1\n2 3 0 0 1\n", r":2: expected 7 columns"),
        (b"1 1 0 0 0 1 -1\n2 1 0 0 1 1 -1\n", "exactly one root"),
        (b"1 1 0 0 0 x -1\n", "not a number"),
        (b"", "no points"),
    ],
)
def test_unreadable_swc_is_refused_with_file_and_reason(tmp_path, text, match):
    p = tmp_path / "x.swc"
    p.write_bytes(text)
    with pytest.raises(SWCError, match=match) as e:
        read_swc(p)
    assert str(p) in str(e.value)


def test_write_then_read_reproduces_positions_radii_and_topology(tmp_path, make_random_tree):
    t = make_random_tree(np.random.default_rng(3), n_bif=25)
    p = write_swc(t, tmp_path / "t.swc")
    back = read_swc(p)
    np.testing.assert_array_equal(back.xyz_mm, t.xyz_mm)
    np.testing.assert_array_equal(back.radius_mm, t.radius_mm)
    np.testing.assert_array_equal(back.parent, t.parent)
    # nothing needed repairing (random trees do have trifurcations, which are noted)
    assert all("multifurcation" in d for d in back.meta["defects"])


def test_all_123_brava_files_are_read_with_their_known_defects(brava_root):
    files = sorted(brava_root.glob("*/*.swc"))
    assert len(files) == 123
    trees = {f.name: read_swc(f) for f in files}
    assert all(t.n_nodes > 1000 for t in trees.values())
    assert sum(t.n_zero_radius for t in trees.values()) == 16  # 8 in each folder
    assert all(int(t.n_children.max()) == 2 for t in trees.values())  # no trifurcation here
    b27 = trees["BH0027.CNG.swc"]
    assert any("line 3407: no parent column" in d for d in b27.meta["defects"])
    k = int(np.flatnonzero(b27.ids == 3407)[0])
    assert b27.ids[b27.parent[k]] == 3406
    b8 = trees["BH0008_ColorCoded.CNG.swc"]
    assert any("blank line" in d for d in b8.meta["defects"])
