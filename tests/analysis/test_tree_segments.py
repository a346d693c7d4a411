"""VascularTree and Segments: chains merged into vessels, lengths and radii by hand."""

from __future__ import annotations

import numpy as np
import pytest

from savo_gui.model.tree import TreeError, VascularTree, mirror_tree


def naive_segments(tree: VascularTree):
    """Slow twin: walk down from every boundary node along single-child chains."""
    kids = {i: [] for i in range(tree.n_nodes)}
    for i in range(1, tree.n_nodes):
        kids[int(tree.parent[i])].append(i)
    out = []  # (start, end, length, mean radius of non-zero compartments)

    def walk(start):
        for c in kids[start]:
            length, radii, node = 0.0, [], c
            while True:
                length += float(np.linalg.norm(tree.xyz_mm[node] - tree.xyz_mm[tree.parent[node]]))
                radii.append(float(tree.radius_mm[node]))
                if len(kids[node]) != 1:
                    break
                node = kids[node][0]
            nz = [r for r in radii if r > 0]
            out.append((start, node, length, sum(nz) / len(nz) if nz else 0.0))
            walk(node)

    walk(0)
    return sorted(out)


def test_chains_are_merged_into_segments_with_hand_lengths_and_radii(y_tree):
    s = y_tree.segments()
    assert s.n == 5
    np.testing.assert_array_equal(s.start_node, [0, 3, 3, 4, 4])
    np.testing.assert_array_equal(s.end_node, [3, 4, 6, 7, 8])
    np.testing.assert_array_equal(s.parent, [-1, 0, 0, 1, 1])
    np.testing.assert_allclose(s.length_mm, [12.0, 5.0, 13.0, 4.0, 5.0])
    np.testing.assert_allclose(s.radius_mm, [2.0, 1.5, 1.0, 1.0, 1.0])
    np.testing.assert_array_equal(s.n_compartments, [3, 1, 2, 1, 1])
    np.testing.assert_array_equal(s.chain_nodes(0), [0, 1, 2, 3])
    np.testing.assert_array_equal(s.chain_nodes(2), [3, 5, 6])
    np.testing.assert_array_equal(s.n_terminals, [3, 2, 1, 1, 1])


def test_median_chain_radius_differs_from_mean_as_computed_by_hand(y_tree):
    s = y_tree.segments("median")
    assert s.radius_mm[0] == pytest.approx(1.8)  # median of 2.4, 1.8, 1.8
    assert y_tree.segments("mean").radius_mm[0] == pytest.approx(2.0)


def test_zero_radius_points_are_left_out_of_the_chain_radius():
    xyz = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0]], float)
    t = VascularTree(xyz, [-1, 0, 1, 2], [1.0, 1.0, 0.0, 2.0])
    s = t.segments()
    assert s.n == 1
    assert s.radius_mm[0] == pytest.approx(1.5)
    assert t.n_zero_radius == 1
    allzero = VascularTree(xyz[:2], [-1, 0], [1.0, 0.0]).segments()
    assert allzero.radius_mm[0] == 0.0 and allzero.has_zero_radius


def test_segments_agree_with_the_naive_chain_walk_on_random_trees(make_random_tree):
    rng = np.random.default_rng(7)
    for _ in range(20):
        t = make_random_tree(rng, n_bif=int(rng.integers(3, 40)))
        s = t.segments()
        fast = sorted(
            zip(
                s.start_node.tolist(),
                s.end_node.tolist(),
                s.length_mm.tolist(),
                s.radius_mm.tolist(),
            )
        )
        slow = naive_segments(t)
        assert [a[:2] for a in fast] == [b[:2] for b in slow]
        np.testing.assert_allclose([a[2:] for a in fast], [b[2:] for b in slow], rtol=1e-12)
        # parents precede children and each parent segment ends where its child starts
        has = s.parent >= 0
        assert np.all(s.parent[has] < np.flatnonzero(has))
        np.testing.assert_array_equal(s.end_node[s.parent[has]], s.start_node[has])


def test_scrambled_input_order_gives_the_same_tree(y_tree):
    perm = np.array([0, 8, 3, 1, 6, 2, 4, 7, 5])
    inv = np.argsort(perm)
    p = y_tree.parent[perm]
    t = VascularTree(
        y_tree.xyz_mm[perm],
        np.where(p < 0, -1, inv[np.maximum(p, 0)]),
        y_tree.radius_mm[perm],
        ids=perm + 100,
    )
    assert np.all(t.parent[1:] < np.arange(1, t.n_nodes))
    s0, s1 = y_tree.segments(), t.segments()
    np.testing.assert_allclose(np.sort(s0.length_mm), np.sort(s1.length_mm))
    # ids follow their points through the reordering
    np.testing.assert_allclose(t.xyz_mm[t.ids == 106][0], y_tree.xyz_mm[6])


def test_forests_cycles_and_bad_parents_are_refused():
    xyz = np.zeros((3, 3))
    with pytest.raises(TreeError, match="exactly one root"):
        VascularTree(xyz, [-1, -1, 0], [1, 1, 1])
    with pytest.raises(TreeError, match="cycle"):
        VascularTree(np.zeros((4, 3)), [-1, 2, 3, 1], [1, 1, 1, 1])
    with pytest.raises(TreeError, match="not a point index"):
        VascularTree(xyz, [-1, 0, 7], [1, 1, 1])
    with pytest.raises(TreeError, match="radii"):
        VascularTree(xyz, [-1, 0, 1], [1, -1, 1])


def test_a_trifurcation_gives_three_daughter_segments():
    xyz = np.array([[0, 0, 0], [0, 0, 1], [1, 0, 2], [0, 1, 2], [-1, 0, 2]], float)
    t = VascularTree(xyz, [-1, 0, 1, 1, 1], [1, 1, 0.5, 0.5, 0.5])
    s = t.segments()
    assert s.n == 4 and s.n_children[0] == 3


def test_mirroring_reflects_x_about_the_plane_and_twice_is_identity(y_tree):
    m = mirror_tree(y_tree, plane_x_mm=5.0)
    np.testing.assert_allclose(m.xyz_mm[:, 0], 10.0 - y_tree.xyz_mm[:, 0])
    np.testing.assert_allclose(m.xyz_mm[:, 1:], y_tree.xyz_mm[:, 1:])
    np.testing.assert_allclose(mirror_tree(m, 5.0).xyz_mm, y_tree.xyz_mm)
    np.testing.assert_allclose(m.segments().length_mm, y_tree.segments().length_mm)


def test_subset_drops_every_descendant_of_a_dropped_point(y_tree):
    keep = np.ones(y_tree.n_nodes, bool)
    keep[4] = False  # S_A, so C and D go too
    sub = y_tree.subset(keep)
    assert sub.n_nodes == 6
    s = sub.segments()
    # node 3 now has one child: the root chain runs on into S_B (12 + 13 mm)
    assert s.n == 1 and s.length_mm[0] == pytest.approx(25.0)


def coincident_tree() -> VascularTree:
    """An engine-like tree whose inlet, first bifurcation and second bifurcation coincide (two
    zero-length vessels: a trifurcation at the inlet written as two bifurcations), and with a
    second trifurcation written as two bifurcations further down (nodes 4 and 5)::

        0 (0,0,0) inlet -> 1 (0,0,0) -> 2 (0,0,0)     zero-length vessels 0->1, 1->2
        1 -> 3 (-5, 5, 0) terminal;  2 -> 4 (0, 10, 0);  2 -> 6 (5, 5, 0) terminal
        4 -> 5 (0, 10, 0) (coincident with 4);  4 -> 7 (-3, 14, 0) terminal
        5 -> 8 (0, 16, 0) terminal;  5 -> 9 (3, 14, 0) terminal
    """
    xyz = [
        [0, 0, 0], [0, 0, 0], [0, 0, 0], [-5, 5, 0], [0, 10, 0],
        [0, 10, 0], [5, 5, 0], [-3, 14, 0], [0, 16, 0], [3, 14, 0],
    ]  # fmt: skip
    parent = [-1, 0, 1, 1, 2, 4, 2, 4, 5, 5]
    radius = [2.0, 2.0, 1.8, 1.0, 1.5, 1.4, 1.0, 0.8, 0.9, 0.7]
    return VascularTree(np.array(xyz, float), np.array(parent), np.array(radius), name="coinc")


@pytest.mark.parametrize("via_swc", [False, True])
def test_coincident_branch_points_are_one_branch_point(tmp_path, via_swc):
    from savo_gui.analysis.morphometry import bifurcations
    from savo_gui.analysis.strahler import strahler_order
    from savo_gui.io.swc import read_swc, write_swc

    tree = coincident_tree()
    if via_swc:  # a traced tree is treated alike
        tree = read_swc(write_swc(tree, tmp_path / "c.swc"))
    segs = tree.segments()
    assert segs.n_contracted == 3  # 0->1, 1->2 at the inlet; 4->5 inside
    assert segs.n == 6 and np.all(segs.length_mm > 0)
    # the inlet's three vessels start at the root, with no parent vessel
    ends = {int(tree.ids[e]) if via_swc else int(e): s for s, e in enumerate(segs.end_node)}
    if via_swc:
        ends = {k - 1: v for k, v in ends.items()}  # SWC ids are 1-based
    roots = {s for s in range(segs.n) if segs.parent[s] < 0}
    assert roots == {ends[3], ends[4], ends[6]}
    assert np.all(segs.start_node[list(roots)] == 0)
    # the vessel to node 4 ends at one trifurcation: 7, 8 and 9 are its daughters
    assert {int(c) for c in segs.children(ends[4])} == {ends[7], ends[8], ends[9]}
    b = bifurcations(segs)
    assert b.n == 1 and b.n_daughters[0] == 3
    assert b.r_parent_mm[0] == 1.5 and b.r_large_mm[0] == 0.9 and b.r_small_mm[0] == 0.7
    so = strahler_order(segs)
    assert so[ends[4]] == 2  # three terminals meet: two of the top order raise it
    # no zero-length vessel enters the orders' statistics; the nodes of a contracted vessel
    # belong to the vessel above it (none at the root)
    assert segs.node_segment[1] == -1 and segs.node_segment[2] == -1
    assert segs.node_segment[5] == ends[4]


def test_a_zero_length_terminal_vessel_is_kept():
    xyz = np.array([[0, 0, 0], [0, 5, 0], [0, 5, 0], [3, 8, 0]], float)
    tree = VascularTree(xyz, np.array([-1, 0, 1, 1]), np.array([2.0, 2.0, 1.0, 1.0]))
    segs = tree.segments()
    assert segs.n == 3 and segs.n_contracted == 0
    assert sorted(segs.length_mm.round(6)) == [0.0, round(np.hypot(3, 3), 6), 5.0]
