"""Figures show the tables' numbers where they belong; CSV files carry units and values."""

from __future__ import annotations

import matplotlib.image as mpimg
import numpy as np
import pytest

from savo_gui.analysis.compare import ReferenceSet, compare
from savo_gui.analysis.figures import comparison_figures, gamma_figure, order_figure, save_figure
from savo_gui.analysis.morphometry import fit_lognormal, morphometry, order_table
from savo_gui.analysis.strahler import strahler_order
from savo_gui.io.morphometry_csv import (
    SEGMENT_COLUMNS,
    read_csv_table,
    write_orders_csv,
    write_segments_csv,
)


def test_order_figure_plots_each_mean_at_its_order_with_quartile_bars(y_tree):
    s = y_tree.segments()
    tab = order_table(s, strahler_order(s))
    fig = order_figure({"T1": tab}, "length")
    ax = fig.axes[0]
    line = ax.lines[0]
    np.testing.assert_allclose(line.get_xdata(), [1, 2])
    np.testing.assert_allclose(line.get_ydata(), [22 / 3, 8.5])
    # the bar of order 1 spans the 25th..75th percentile of the lengths (4.5 .. 9.0 mm)
    segs = ax.collections[0].get_segments()
    np.testing.assert_allclose(segs[0][:, 1], [4.5, 9.0])
    assert ax.get_xlabel() == "MDDSO" and "length" in ax.get_ylabel()


def test_ratio_figure_skips_orders_without_bifurcations(y_tree):
    s = y_tree.segments()
    fig = order_figure({"T1": order_table(s, strahler_order(s))}, "ratio_large")
    np.testing.assert_allclose(fig.axes[0].lines[0].get_xdata(), [2])  # order 1: none
    with pytest.raises(ValueError, match="quantity"):
        order_figure({}, "width")


def test_gamma_figure_histogram_heights_are_the_density_of_the_values():
    g = np.array([1.1, 1.2, 1.3, 3.1, np.nan])
    fig = gamma_figure({"g": g}, bins=10, range_=(0, 10))
    patch = fig.axes[0].patches[0]
    verts = patch.get_path().vertices
    assert verts[:, 1].max() == pytest.approx(0.75)  # 3 of 4 finite values in a 1-wide bin
    fit = fit_lognormal(np.random.default_rng(0).lognormal(1, 0.3, 500), method="mle")
    fig2 = gamma_figure({"g": g}, fit)
    assert "mean" in fig2.axes[0].lines[0].get_label()


def test_gamma_figure_gives_a_spike_and_a_broad_histogram_their_own_axes():
    """A generated tree's gammas (all 3.2) beside BraVa's spread must not squeeze BraVa's
    histogram into the bottom of a shared density axis: each series fills its own panel."""
    rng = np.random.default_rng(0)
    spike = np.full(400, 3.2)
    broad = rng.lognormal(np.log(3.0), 0.45, 3000)
    fit = fit_lognormal(broad)
    fig = gamma_figure({"generated": spike, "BraVa": broad}, fit)
    assert len(fig.axes) == 2
    for ax, label in zip(fig.axes, ("generated", "BraVa")):
        assert ax.get_legend().get_texts()[0].get_text().startswith(label)
        top = max(p.get_path().vertices[:, 1].max() for p in ax.patches)
        assert top > 0.5 * ax.get_ylim()[1], label  # the histogram fills its axis
    assert fig.axes[0].get_xlim() == fig.axes[1].get_xlim() == (0.0, 10.0)
    assert not fig.axes[0].lines and "log-normal" in fig.axes[1].lines[0].get_label()


def test_comparison_figures_are_written_as_pngs(tmp_path, flow_tree, y_tree):
    cmp = compare(flow_tree, ReferenceSet.from_analyses([morphometry(y_tree)]), rng=1)
    figs = comparison_figures(cmp)
    assert set(figs) == {"radius", "ratio_large", "ratio_small", "length", "gamma"}
    p = save_figure(figs["radius"], tmp_path / "r.png", dpi=50)
    img = mpimg.imread(p)
    assert img.shape[:2] == (200, 250)  # 5 x 4 inches at 50 dpi


def test_segment_csv_has_units_header_and_the_hand_values(tmp_path, y_tree):
    m = morphometry(y_tree)
    p = write_segments_csv(
        tmp_path / "s.csv",
        m.segments,
        strahler=m.strahler,
        ddso=m.ddso.order,
        mddso=m.mddso.order,
        territory=np.array([0, 1, 2, 1, 1]),
    )
    lines = p.read_text().splitlines()
    assert lines[0].startswith("#") and "mm" in lines[0] and "ml/min" in lines[0]
    assert lines[1] == ",".join(SEGMENT_COLUMNS)
    t = read_csv_table(p)
    np.testing.assert_allclose(t["length_mm"], [12, 5, 13, 4, 5])
    np.testing.assert_allclose(t["radius_mm"], [2.0, 1.5, 1.0, 1.0, 1.0])
    np.testing.assert_allclose(t["parent"], [-1, 0, 0, 1, 1])
    np.testing.assert_allclose(t["y1_mm"], [12, 16, 23, 20, 19])
    np.testing.assert_allclose(t["strahler"], [2, 2, 1, 1, 1])
    assert np.all(np.isnan(t["flow_ml_per_min"]))  # SWC-like tree: unknown, written empty


def test_order_csv_round_trips_the_table(tmp_path, y_tree):
    s = y_tree.segments()
    tab = order_table(s, strahler_order(s), scheme="strahler")
    p = write_orders_csv(tmp_path / "o.csv", tab, source="T1")
    assert "STRAHLER" in p.read_text().splitlines()[0]
    t = read_csv_table(p)
    np.testing.assert_allclose(t["count"], [3, 2])
    np.testing.assert_allclose(t["ratio_small_mean"], [np.nan, 1.75], equal_nan=True)
