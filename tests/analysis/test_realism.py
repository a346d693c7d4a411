"""The realism score: per-order means inside BraVa's 25-75 % band, and the gamma distance.

Reference and scored trees are full binary trees built so that every segment of an order has
the same radius and length: the pooled 25-75 % band of an order is then a single value, and a
tree is in band exactly where it measures like the reference.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from savo_gui.analysis.compare import ReferenceSet, compare
from savo_gui.analysis.morphometry import morphometry
from savo_gui.analysis.realism import gamma_distance, realism_score
from savo_gui.model.tree import VascularTree


def binary_tree(depth=4, r_term=0.4, gamma=3.0, l_term=30.0, l_ratio=0.8, scale=1.0):
    """A full binary tree with 2**depth terminals in the x-y plane; the root segment and
    every level below it: radius r_term * 2**(level/gamma) from the terminals, length l_term *
    l_ratio**level (lengths fall towards the root, as BraVa's do), all times ``scale``."""
    xyz, parent, radius = [[0.0, 0.0, 0.0]], [-1], [0.0]

    def grow(node, level, angle):
        r = r_term * 2 ** (level / gamma)
        length = l_term * l_ratio**level * scale
        p = np.array(xyz[node]) + length * np.array([np.cos(angle), np.sin(angle), 0.0])
        xyz.append(list(p))
        parent.append(node)
        radius.append(r)
        me = len(xyz) - 1
        if level > 0:
            grow(me, level - 1, angle + 0.5)
            grow(me, level - 1, angle - 0.5)

    grow(0, depth, np.pi / 2)
    radius[0] = radius[1]
    return VascularTree(np.array(xyz), np.array(parent), np.array(radius), name="binary")


@pytest.fixture(scope="module")
def reference() -> ReferenceSet:
    return ReferenceSet.from_analyses([morphometry(binary_tree()), morphometry(binary_tree())])


def test_a_tree_that_measures_like_the_reference_is_in_band_everywhere(reference):
    score = realism_score(morphometry(binary_tree()), reference, emulated=False)
    assert score.reference_orders == score.tree_orders == 5
    # radius and length at each of 5 orders; ratios where BraVa has branch points (orders 2-5)
    assert len(score.cells) == 5 + 5 + 4 + 4
    assert score.fraction_in_band == 1.0
    assert score.gamma_ks == 0.0  # the same exponents


def test_short_vessels_put_only_the_length_cells_out_of_band(reference):
    score = realism_score(morphometry(binary_tree(scale=0.3)), reference, emulated=False)
    out = {(c.quantity, c.order) for c in score.cells if not c.inside}
    assert out == {("length", o) for o in range(1, 6)}
    assert score.fraction_in_band == pytest.approx(13 / 18)


def test_asymmetric_radii_put_the_ratio_and_gamma_out_of_band(reference):
    score = realism_score(morphometry(binary_tree(gamma=2.0)), reference, emulated=False)
    by_q = {q: [c.inside for c in score.cells if c.quantity == q] for q in ("ratio_large",)}
    assert not any(by_q["ratio_large"])  # r_p/r_d = 2**(1/2) instead of 2**(1/3)
    assert score.gamma_ks == 1.0  # every exponent 2.0 against every one 3.0
    assert score.cell(1, "length").inside


def test_a_missing_order_counts_as_out_of_band(reference):
    small = morphometry(binary_tree(depth=2))  # 3 orders
    score = realism_score(small, reference, emulated=False, group=5)
    assert score.tree_orders == 3 and not score.orders_match
    assert not score.cell(5, "radius").inside and np.isnan(score.cell(5, "radius").value)
    assert "3 MDDSO orders" in score.notes[0]


def test_gamma_distance_is_the_kolmogorov_smirnov_statistic():
    rng = np.random.default_rng(0)
    a = rng.lognormal(1.0, 0.3, 400)
    assert gamma_distance(a, a)[0] == 0.0
    assert gamma_distance(a, a + 100)[0] == 1.0
    d, p, n, m = gamma_distance(np.r_[a, np.nan], a * 1.1)
    assert n == 400 and m == 400 and 0 < d < 1 and 0 < p < 1


def test_compare_scores_the_mri_emulated_tree(reference):
    cmp = compare(binary_tree(), reference, rng=0, r_c_mm=0.3, alias_fraction=0.0)
    s = cmp.realism
    assert s is not None and s.emulated and s.r_c_mm == 0.3
    # radii 0.4 * 2**(l/3) rounded down to multiples of 0.3: every order loses width
    assert not s.cell(1, "radius").inside
    assert s.gamma_ks_raw == 0.0
    d = s.to_dict()
    assert d["fraction_in_band"] == s.fraction_in_band and len(d["cells"]) == len(s.cells)
    json.dumps(d)  # serialisable as it is


def test_savo_analyse_prints_the_score_and_writes_the_realism_block(tmp_path, capsys):
    import argparse

    from savo_gui.commands import analyse
    from savo_gui.io.swc import write_swc
    from savo_gui.io.treecsv import write_tree_csv

    ref = tmp_path / "ref"
    ref.mkdir()
    write_swc(binary_tree(), ref / "A.swc")
    write_swc(binary_tree(l_term=31.0), ref / "B.swc")
    t = binary_tree()
    t = VascularTree(t.xyz_mm, t.parent, t.radius_mm, np.full(t.n_nodes, 1.0), name="gen")
    write_tree_csv(t, tmp_path / "tree.csv")
    ap = argparse.ArgumentParser()
    analyse.register(ap.add_subparsers(dest="command"))
    args = ap.parse_args(
        ["analyse", str(tmp_path / "tree.csv"), "--out", str(tmp_path / "o"), "--reference",
         str(ref), "--groups", "5", "--no-figures", "--mri-emulation", "off"]
    )  # fmt: skip
    assert args.func(args) == 0
    text = capsys.readouterr().out
    assert "realism: tree as read, 5 MDDSO orders, against the BraVa 5-order trees (2)" in text
    assert "fraction_in_band" in text
    (d,) = [p for p in (tmp_path / "o").iterdir() if (p / "summary.json").is_file()]
    summary = json.loads((d / "summary.json").read_text())
    block = summary["realism"]
    assert 0.5 < block["fraction_in_band"] <= 1.0
    assert block["n_cells"] == 18 and block["gamma_ks"]["statistic"] == 0.0
