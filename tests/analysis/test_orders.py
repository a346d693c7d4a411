"""Strahler, DDSO (Jiang et al.) and MDDSO (the paper's Appendix) on trees worked by hand."""

from __future__ import annotations

import numpy as np
import pytest

from savo_gui.analysis.strahler import (
    OrderingNotConverged,
    ddso,
    mddso,
    order_bounds,
    strahler_order,
)
from savo_gui.model.tree import VascularTree

# segment index of each named vessel of T2 (segment k ends at node k + 1 there)
S0, P, Q, R, U, A, B, C, D, E, F = range(11)


def naive_strahler(segs):
    def order(s):
        kids = segs.children(s)
        if kids.size == 0:
            return 1
        o = [order(int(c)) for c in kids]
        top = max(o)
        return top + 1 if o.count(top) >= 2 else top

    return np.array([order(s) for s in range(segs.n)])


def test_strahler_orders_of_the_hand_trees(y_tree, demotion_tree):
    np.testing.assert_array_equal(strahler_order(y_tree.segments()), [2, 2, 1, 1, 1])
    np.testing.assert_array_equal(
        strahler_order(demotion_tree.segments()), [3, 3, 2, 2, 2, 1, 1, 1, 1, 1, 1]
    )


def test_strahler_rule_at_a_trifurcation_needs_two_daughters_of_the_top_order():
    # root -> 1 -> (2, 3, 4); 2 -> (5, 6), 3 -> (7, 8): daughters of 1 have orders 2, 2, 1
    par = [-1, 0, 1, 1, 1, 2, 2, 3, 3]
    t = VascularTree(np.c_[np.arange(9.0), np.zeros(9), np.zeros(9)], par, np.ones(9))
    so = strahler_order(t.segments())
    assert so[0] == 3
    # with only one order-2 daughter the parent stays at 2
    par2 = [-1, 0, 1, 1, 1, 2, 2]
    t2 = VascularTree(np.c_[np.arange(7.0), np.zeros(7), np.zeros(7)], par2, np.ones(7))
    assert strahler_order(t2.segments())[0] == 2


def test_vectorised_strahler_equals_the_recursive_definition(make_random_tree):
    rng = np.random.default_rng(11)
    for _ in range(15):
        s = make_random_tree(rng, n_bif=int(rng.integers(2, 60))).segments()
        np.testing.assert_array_equal(strahler_order(s), naive_strahler(s))


def test_mddso_bounds_from_25th_and_75th_percentiles_match_hand_values(demotion_tree):
    # Strahler orders of T2. Order 1 radii 1,1,1,1,0.9,0.9: P75 = 1.0; order 2: 2, 2, 1.0:
    # P25 = 1.5, P75 = 2.0; order 3: 3, 4: P25 = 3.25.  Bounds (P75_O + P25_{O+1}) / 2.
    s = demotion_tree.segments()
    b = order_bounds(s.radius_mm, strahler_order(s), "mddso")
    assert b[1] == pytest.approx((1.0 + 1.5) / 2)
    assert b[2] == pytest.approx((2.0 + 3.25) / 2)
    assert np.isinf(b[3])  # no order 4: the top order cannot rise


def test_ddso_bounds_from_mean_and_standard_deviation_match_hand_values(demotion_tree):
    s = demotion_tree.segments()
    b = order_bounds(s.radius_mm, strahler_order(s), "ddso")
    m1, s1 = np.mean([1, 1, 1, 1, 0.9, 0.9]), np.std([1, 1, 1, 1, 0.9, 0.9], ddof=1)
    m2, s2 = np.mean([2, 2, 1.0]), np.std([2, 2, 1.0], ddof=1)
    m3, s3 = 3.5, np.std([3, 4], ddof=1)
    assert b[1] == pytest.approx(((m1 + s1) + (m2 - s2)) / 2)  # 1.053811
    assert b[2] == pytest.approx(((m2 + s2) + (m3 - s3)) / 2)  # 2.51846
    assert b[1] == pytest.approx(1.053811, abs=1e-6)


def test_mddso_demotes_a_thin_vessel_and_converges_in_two_scans(demotion_tree):
    # Scan 1: Q (r 1.0) meets order 1, bound 1.25 -> stays 1; R, U (r 2 > 1.25) -> 2; P
    # (3 > 2.625) -> 3; S0 at the top -> 3.  Scan 2 (order 1 now holds Q: P75 = 1.0; order 2
    # R, U: P25 = 2; bound 1.5): the same orders, so the iteration has converged.
    res = mddso(demotion_tree.segments())
    assert res.converged and res.iterations == 2
    expect = np.ones(11, int)
    expect[[S0, P]] = 3
    expect[[R, U]] = 2
    np.testing.assert_array_equal(res.order, expect)
    assert res.mean_radius_history[-1] == pytest.approx({1: 6.8 / 7, 2: 2.0, 3: 3.5})
    assert res.mean_radius_history[0][2] == pytest.approx(5.0 / 3)  # Strahler: R, U, Q
    # Jiang's DDSO reaches the same assignment on this tree
    dd = ddso(demotion_tree.segments())
    assert dd.converged
    np.testing.assert_array_equal(dd.order, expect)


def test_mddso_that_cycles_is_reported_as_not_converged(cycle_tree):
    # Worked by hand (segment k ends at node k + 1). Strahler: terminals 1, segments 1, 2, 3
    # are 2, segment 0 is 3; order 1 P75 1.24, order 2 P25 0.62 and P75 1.24, order 3 0.93.
    #  assignment A (from Strahler bounds 0.93, 1.085): segment 2 (r 0.93) stays 1, segment 0
    #  (r 0.93 < 1.085) stays 2: only two orders remain
    #  assignment B (order 1 P75 1.1625, order 2 P25 0.62, bound 0.89125): segment 2 -> 2
    #  from B (order 2 now 0.31, 0.93, 0.93, 1.55: P25 0.775, bound 1.0075): back to A.
    s = cycle_tree.segments()
    res = mddso(s)
    assert not res.converged
    assert "cycles with period 2" in res.message
    with pytest.raises(OrderingNotConverged, match="period 2"):
        res.check()
    b_a = order_bounds(s.radius_mm, strahler_order(s), "mddso")
    assert b_a[1] == pytest.approx(0.93) and b_a[2] == pytest.approx(1.085)
    a = np.array([2, 2, 1, 2, 1, 1, 1, 1, 1])
    b = a.copy()
    b[2] = 2
    assert order_bounds(s.radius_mm, a, "mddso")[1] == pytest.approx(0.89125)
    assert order_bounds(s.radius_mm, b, "mddso")[1] == pytest.approx(1.0075)
    assert res.order.tolist() in (a.tolist(), b.tolist())


def test_running_out_of_scans_is_reported_with_the_limit(demotion_tree):
    res = mddso(demotion_tree.segments(), max_iter=1)
    assert not res.converged and "within 1 scans" in res.message


def test_percentiles_must_be_ordered_within_0_and_100(y_tree):
    with pytest.raises(ValueError, match="percentiles"):
        mddso(y_tree.segments(), percentiles=(75, 25))


def test_mddso_on_the_y_tree_keeps_strahler_orders(y_tree):
    # bounds: order 1 all 1.0, order 2 {1.5, 2.0}: P25 1.625 -> bound 1.3125 < r_A = 1.5
    res = mddso(y_tree.segments())
    assert res.converged and res.iterations == 1
    np.testing.assert_array_equal(res.order, [2, 2, 1, 1, 1])


def test_mddso_of_bg0020_does_not_depend_on_the_rounding_of_radii_at_a_tie(brava_cng):
    """BG0020: six segments of radius 0.62 mm meet a bound of exactly (P75 + P25) / 2 = 0.62;
    whether a chain mean or a percentile rounds one ulp up or down must not change an order."""
    import dataclasses
    import math

    from savo_gui.io.swc import read_swc

    tree = read_swc(brava_cng / "BG0020.CNG.swc")
    segs = tree.segments()
    base = mddso(segs).check().order
    r = segs.radius_mm
    assert np.count_nonzero(np.abs(r - 0.62) < 1e-12) >= 6
    # the exactly rounded chain means (math.fsum) give the same orders
    seg, rad = segs.node_segment[1:], tree.radius_mm[1:]
    exact = np.array([math.fsum(rad[seg == k]) / np.count_nonzero(seg == k) for k in range(segs.n)])
    assert np.array_equal(mddso(dataclasses.replace(segs, radius_mm=exact)).order, base)
    # and so do radii moved by up to two ulps either way (another summation order)
    for seed in range(6):
        steps = np.random.default_rng(seed).integers(-2, 3, r.size)
        rr = r.copy()
        for k in range(2):
            rr = np.where(steps > k, np.nextafter(rr, np.inf), rr)
            rr = np.where(steps < -k, np.nextafter(rr, -np.inf), rr)
        moved = mddso(dataclasses.replace(segs, radius_mm=rr)).order
        assert np.array_equal(moved, base), f"seed {seed}: {np.count_nonzero(moved != base)} differ"
