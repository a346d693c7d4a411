"""The live plots show what a user follows, each on a linear axis of its own (unsupplied
tissue, tissue supplied twice or more, the tree's power in W or mW), with the temperature and
the acceptance rates; their x axis ends at the run's last step, no label is cut off at the
dock's default width or a narrow one, and the summary above them gives the final tree's
numbers. They are drawn by matplotlib in a thread of their own, never in the GUI thread."""

from __future__ import annotations

import dataclasses
import math
import re
import threading

import numpy as np
import pytest
from matplotlib.transforms import Bbox

from savo_gui.core.annealer import Annealer
from savo_gui.core.params import Params
from savo_gui.gui.plots import LivePlots
from savo_gui.gui.run_summary import NBSP
from savo_gui.io.rundir import RunDirectory, RunService, run_chunks
from savo_gui.io.treecsv import read_tree_csv

ROOT = (-10.0, -6.0, -4.0)
STEPS = 50_000
REPORTED = 20_000


@pytest.fixture
def reports(small_tissue):
    """The reports of the first REPORTED steps of a run whose schedule goes on to STEPS."""
    ann = Annealer(small_tissue, ROOT, Params(n_end=16, steps=STEPS, t_init=1e3), seed=2)
    return [ann.run(500) for _ in range(REPORTED // 500)]


@pytest.fixture
def plots(qtbot):
    p = LivePlots(interval_ms=50)
    qtbot.addWidget(p)
    p.resize(420, 900)
    p.show()
    qtbot.waitExposed(p)
    yield p
    p.shutdown()


def _dark_pixels(img) -> int:
    ptr = img.constBits()
    a = np.frombuffer(ptr, np.uint8).reshape(img.height(), img.bytesPerLine())
    rgba = a[:, : 4 * img.width()].reshape(img.height(), img.width(), 4)
    return int((rgba[..., :3].max(axis=2) < 60).sum())


def _drawn(plots, qtbot):
    plots.redraw_all()
    assert plots.wait_drawn()


def test_plots_are_drawn_off_the_gui_thread_and_show_the_reports(plots, reports, qtbot):
    blank = [v.n_images for v in plots.views]
    for r in reports:
        plots.append(r)
    qtbot.waitUntil(
        lambda: all(v.n_images > b for v, b in zip(plots.views, blank, strict=True)),
        timeout=20_000,
    )
    assert plots.wait_drawn()
    gui = threading.get_ident()
    for plot, view in zip(plots.canvases, plots.views, strict=True):
        assert plot.drawn_by is not None and plot.drawn_by != gui
        # the image is the widget's size, and has lines and text on it
        assert (view.image.width(), view.image.height()) == view.size_px()
        assert _dark_pixels(view.image) > 200
    steps = [r.step for r in reports]
    assert plots.steps == steps
    # what a user follows, each on a linear axis: voxels and W (here mW), as reported
    for plot in (plots.uncovered, plots.overlap, plots.power, plots.acceptance):
        assert plot.ax.get_yscale() == "linear"
    unc = plots.uncovered.lines["uncovered"]
    np.testing.assert_array_equal(unc.get_xdata(), steps)
    np.testing.assert_array_equal(unc.get_ydata(), [r.supply.uncovered_voxels for r in reports])
    np.testing.assert_array_equal(
        plots.overlap.lines["overlap"].get_ydata(), [r.supply.overlap_voxels for r in reports]
    )
    assert plots.power.ax.get_ylabel() == "mW"  # a few mW: the engine's C_w, C_v are W
    np.testing.assert_allclose(
        plots.power.lines["C_w"].get_ydata(), [1e3 * r.current.c_w for r in reports]
    )
    np.testing.assert_allclose(
        plots.power.lines["C_v"].get_ydata(), [1e3 * r.current.c_v for r in reports]
    )
    np.testing.assert_allclose(
        plots.temperature.lines["T"].get_ydata(), [r.temperature for r in reports]
    )
    np.testing.assert_allclose(
        plots.acceptance.lines["acc:swap"].get_ydata(),
        [100 * r.acceptance["swap"] for r in reports],
    )
    # the % axis: 100 % is the tissue
    total = reports[0].supply.tissue_voxels
    (right,) = plots.uncovered.ax.child_axes
    assert right.get_ylim()[1] == pytest.approx(100 * plots.uncovered.ax.get_ylim()[1] / total)
    # every line inside its axes: linear ones from 0
    for plot in plots.canvases:
        lo, hi = plot.ax.get_ylim()
        for ln in plot.lines.values():
            y = np.asarray(ln.get_ydata(), float)
            y = y[np.isfinite(y)]
            assert lo <= y.min() and y.max() <= hi
        if plot.ax.get_yscale() == "linear" and plot is not plots.acceptance:
            assert lo == 0.0


def test_reports_without_a_supply_count_leave_no_gap_in_its_lines(plots, reports, qtbot):
    # the engine counts the supply only every so many steps (Annealer.supply_every_steps)
    some = [r if i % 3 == 0 else dataclasses.replace(r, supply=None) for i, r in enumerate(reports)]
    for r in some:
        plots.append(r)
    _drawn(plots, qtbot)
    counted = [r for r in some if r.supply is not None]
    line = plots.uncovered.lines["uncovered"]
    np.testing.assert_array_equal(line.get_xdata(), [r.step for r in counted])
    np.testing.assert_array_equal(line.get_ydata(), [r.supply.uncovered_voxels for r in counted])
    assert len(plots.power.lines["C_w"].get_xdata()) == len(some)  # the others: every chunk
    # the summary keeps the last count
    last = counted[-1].supply
    assert _texts(plots)["uncovered"].startswith(f"{last.uncovered_voxels:,} voxels")
    assert _texts(plots)["steps"].startswith(f"{some[-1].step:,} of")


def test_the_x_axis_ends_at_the_schedule_and_at_the_last_step_of_a_stopped_run(
    plots, reports, qtbot
):
    for r in reports:
        plots.append(r)
    _drawn(plots, qtbot)
    assert reports[-1].step == REPORTED  # part-way: the axis spans the whole schedule
    for plot in plots.canvases:
        assert plot.ax.get_xlim() == (0.0, STEPS)
    plots.show_final(None)  # stopped there
    assert plots.wait_drawn()
    for plot in plots.canvases:
        assert plot.ax.get_xlim() == (0.0, REPORTED)


def _outside(canvas) -> list[str]:
    """Every text of the figure that is not wholly inside it, from matplotlib's own extents
    of what the last draw made (tick labels within the view, axis labels, titles, legend)."""
    r = canvas.canvas.get_renderer()
    fig = canvas.figure.bbox
    texts = []
    for ax in [canvas.ax, *canvas.ax.child_axes]:
        texts += [ax.title, ax.xaxis.label, ax.yaxis.label]
        for axis, (lo, hi) in ((ax.xaxis, ax.get_xlim()), (ax.yaxis, ax.get_ylim())):
            lo, hi = sorted((lo, hi))
            for tick in axis.get_major_ticks():
                if lo <= tick.get_loc() <= hi:
                    texts += [t for t in (tick.label1, tick.label2) if t.get_visible()]
        if ax.get_legend() is not None:
            texts.append(ax.get_legend())
    bad = []
    for t in texts:
        if isinstance(t, type(canvas.ax.title)) and not t.get_text():
            continue
        bb: Bbox = t.get_window_extent(r)
        if (
            bb.x0 < fig.x0 - 0.5
            or bb.x1 > fig.x1 + 0.5
            or bb.y0 < fig.y0 - 0.5
            or bb.y1 > fig.y1 + 0.5
        ):
            bad.append(getattr(t, "get_text", lambda: "legend")() or "legend")
    return bad


@pytest.mark.parametrize("width", [238, 220])  # the dock's default (less its scroll bar), narrow
def test_no_label_is_cut_off_at_the_docks_default_width_or_a_narrow_one(
    plots, reports, qtbot, width
):
    for r in reports:
        plots.append(r)
    plots.show_final(None)
    plots.resize(width, 900)
    qtbot.waitUntil(lambda: plots.views[0].size_px()[0] == width, timeout=10_000)
    _drawn(plots, qtbot)
    for plot, view in zip(plots.canvases, plots.views, strict=True):
        assert plot.size_px == view.size_px()
        assert plot.ax.get_xlim()[1] == REPORTED
        assert _outside(plot) == [], plot.ax.get_title()
    # the summary's texts too: these, and those of a demo run and of the longest run the
    # default preset makes (a form that does not wrap cut the first off by 3 px)
    _summary_fits(plots, width, qtbot)
    for values in (
        (2_176, 31_077, 108_664, 0.0291, 3.06, 64, 272_582, 400_000),
        (123_456, 1_234_567, 1_456_789, 0.123456, 12.3456, 65_536, 174_080_000, 174_080_000),
    ):
        keys = ("uncovered", "overlap", "tissue", "pumping_w", "volume_ml", "terminals", "step")
        for title in (
            "Final tree (the best, found at step 174,079,999)",
            "Best tree so far (run stopped at 49 %, found at step 174,079,999)",
        ):
            plots.summary.show_values(
                title, **dict(zip(keys, values[:-1], strict=True)), steps_total=values[-1]
            )
            _summary_fits(plots, width, qtbot)


def _summary_fits(plots, width, qtbot):
    """Each label of the summary as large as its text needs, inside the panel, and the panel
    no wider than the plots."""
    qtbot.wait(50)  # the relayout
    summary = plots.summary
    assert plots.width() == width and summary.minimumSizeHint().width() <= width
    for lab in [summary.heading, *summary.names.values(), *summary.values.values()]:
        assert summary.rect().contains(lab.geometry()), lab.text()
        if lab.wordWrap():
            assert lab.height() >= lab.heightForWidth(lab.width()), lab.text()
        else:
            assert lab.width() >= lab.sizeHint().width(), lab.text()


def test_plots_blit_while_the_limits_hold(plots, reports, qtbot):
    for r in reports[:20]:
        plots.append(r)
        plots._tick()
        assert plots.wait_drawn()
    full = [p.n_full for p in plots.canvases]
    blits = [p.n_blit for p in plots.canvases]
    # the x axis spans the schedule and the y axes have headroom: later points only blit
    for r in reports[20:24]:
        plots.append(r)
        plots._tick()
        assert plots.wait_drawn()
    for plot, f, b in zip(plots.canvases, full, blits, strict=True):
        assert plot.n_blit > b and plot.n_full == f, plot.ax.get_title()


def test_clear_empties_every_line_and_a_resize_redraws(plots, reports, qtbot):
    for r in reports[:5]:
        plots.append(r)
    _drawn(plots, qtbot)
    plots.clear()
    plots._tick()
    assert plots.wait_drawn()
    assert plots.steps == [] and all(
        len(ln.get_xdata()) == 0 for c in plots.canvases for ln in c.lines.values()
    )
    assert plots.summary.values["steps"].text() == "—"
    plots.resize(500, 950)
    qtbot.waitUntil(
        lambda: plots.views[0].image.width() == plots.views[0].size_px()[0], timeout=10_000
    )


def _texts(plots) -> dict[str, str]:
    """The summary's values as read (no-break spaces as spaces)."""
    return {k: lab.text().replace(NBSP, " ") for k, lab in plots.summary.values.items()}


def _number(text: str) -> float:
    return float(re.match(r"[\d,.]+", text).group().replace(",", ""))


def test_the_summary_shows_the_tree_now_and_then_the_final_trees_numbers(
    plots, small_tissue, tmp_path, qtbot
):
    params = Params(n_end=16, steps=STEPS, t_init=1e3, checkpoint_every_steps=10_000)
    rd = RunDirectory.create(tmp_path / "run", small_tissue, ROOT, params, seed=3)
    ann = rd.new_annealer()
    service = RunService(run_chunks(ann, rd, chunk_steps=4_000))
    for got in service:
        plots.append(got.report)
        if got.report.step == 20_000:  # live: the tree the anneal is at
            plots._tick()
            now = _texts(plots)
            sup = got.report.supply
            assert plots.summary.heading.text() == "The tree now"
            assert now["uncovered"].startswith(f"{sup.uncovered_voxels:,} voxels")
            assert now["steps"] == f"20,000 of {STEPS:,}"
    cost = service.result["cost"]
    tree = read_tree_csv(rd.path / "tree.csv")
    plots.show_final(cost, tree)
    v = _texts(plots)
    assert "Final tree" in plots.summary.heading.text()
    # computed here from the saved tree, not from what the engine reported: terminals,
    # blood volume (sum of pi r^2 L) and pumping power (Poiseuille: 8 mu L f^2 / (pi r^4))
    kids = np.flatnonzero(tree.parent >= 0)
    r_m = tree.radius_mm[kids] * 1e-3
    length_m = tree.compartment_length_mm[kids] * 1e-3
    f_m3s = tree.flow_ml_per_min[kids] / 6e7
    volume_ml = float(np.sum(math.pi * r_m**2 * length_m)) * 1e6
    pumping_w = float(np.sum(8 * params.mu_pa_s * length_m * f_m3s**2 / (math.pi * r_m**4)))
    no_children = set(range(len(tree.parent))) - set(tree.parent.tolist())
    assert v["terminals"] == str(len(no_children)) == "16"
    assert v["volume"].endswith(" ml") and _number(v["volume"]) == pytest.approx(
        volume_ml, rel=5e-3
    )
    value, unit = v["pumping"].split()
    assert float(value) * {"W": 1, "mW": 1e-3, "µW": 1e-6}[unit] == pytest.approx(
        pumping_w, rel=5e-3
    )
    assert v["steps"] == f"{STEPS:,} of {STEPS:,}"
    # supply: the tissue voxels no sphere of the saved tree's terminals holds, counted here
    n_tissue = int(np.count_nonzero(small_tissue.labels))
    unc = _brute_force_uncovered(tree, small_tissue, params)
    pct = 100 * unc / n_tissue
    assert v["uncovered"].startswith(f"{unc:,} voxels (")
    assert _number(v["uncovered"].split("(")[1]) == pytest.approx(pct, rel=0.06, abs=0.06)


def _brute_force_uncovered(tree, tissue, params) -> int:
    """Voxel centres farther than its supply radius from every terminal (paper: a terminal
    supplies the sphere of the volume its flow perfuses, q_grey or q_white by its voxel)."""
    ijk = np.argwhere(tissue.labels > 0)
    centres = tissue.voxel_to_world_mm(ijk.astype(float)) * 1e-3
    terms = tree.terminals
    f_term = tree.flow_ml_per_min[terms] / 6e7
    at = np.floor(tissue.world_mm_to_voxel(tree.xyz_mm[terms]) + 0.5).astype(int)
    lab = tissue.labels[tuple(at.T)]
    q = np.where(lab == 2, params.q_white_per_s, params.q_grey_per_s)
    rad = (3 * f_term / (4 * math.pi * q)) ** (1 / 3)
    d2 = ((centres[:, None, :] - tree.xyz_mm[terms][None] * 1e-3) ** 2).sum(axis=2)
    return int(np.count_nonzero(~(d2 <= rad[None] ** 2).any(axis=1)))
