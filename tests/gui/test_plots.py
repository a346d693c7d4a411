"""The live plots are drawn by matplotlib in a thread of their own, never in the GUI thread,
and show what was appended: every report's step, the cost terms, temperature and acceptance."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from savo_gui.core.annealer import Annealer
from savo_gui.core.params import Params
from savo_gui.gui.plots import LivePlots

ROOT = (-10.0, -6.0, -4.0)


@pytest.fixture
def reports(small_tissue):
    ann = Annealer(small_tissue, ROOT, Params(n_end=16, steps=40_000, t_init=1e3), seed=2)
    return [ann.run(1000) for _ in range(40)]


@pytest.fixture
def plots(qtbot):
    p = LivePlots(interval_ms=50)
    qtbot.addWidget(p)
    p.resize(420, 640)
    p.show()
    qtbot.waitExposed(p)
    yield p
    p.shutdown()


def _dark_pixels(img) -> int:
    ptr = img.constBits()
    a = np.frombuffer(ptr, np.uint8).reshape(img.height(), img.bytesPerLine())
    rgba = a[:, : 4 * img.width()].reshape(img.height(), img.width(), 4)
    return int((rgba[..., :3].max(axis=2) < 60).sum())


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
    # the lines hold exactly what was appended: best total, temperature, swap acceptance
    best = plots.cost.lines["best"]
    np.testing.assert_array_equal(best.get_xdata(), steps)
    np.testing.assert_allclose(best.get_ydata(), [r.best.total for r in reports])
    np.testing.assert_allclose(
        plots.temperature.lines["T"].get_ydata(), [r.temperature for r in reports]
    )
    np.testing.assert_allclose(
        plots.acceptance.lines["acc:swap"].get_ydata(), [r.acceptance["swap"] for r in reports]
    )
    # the data fit inside the axes' limits
    lo, hi = plots.temperature.ax.get_ylim()
    t = [r.temperature for r in reports]
    assert lo <= min(t) and max(t) <= hi
    assert plots.cost.ax.get_xlim()[1] >= steps[-1]


def test_plots_blit_while_the_limits_hold(plots, reports, qtbot):
    for r in reports[:20]:
        plots.append(r)
        plots._tick()
        assert plots.wait_drawn()
    full = plots.temperature.n_full
    blits = plots.temperature.n_blit
    # the next points stay inside the (doubled) x range and the temperature's decades
    for r in reports[20:24]:
        plots.append(r)
        plots._tick()
        assert plots.wait_drawn()
    assert plots.temperature.n_blit > blits
    assert plots.temperature.n_full == full


def test_clear_empties_every_line_and_a_resize_redraws(plots, reports, qtbot):
    for r in reports[:5]:
        plots.append(r)
    plots.redraw_all()
    assert plots.wait_drawn()
    plots.clear()
    plots._tick()
    assert plots.wait_drawn()
    assert plots.steps == [] and all(
        len(ln.get_xdata()) == 0 for c in plots.canvases for ln in c.lines.values()
    )
    plots.resize(500, 700)
    qtbot.waitUntil(
        lambda: plots.views[0].image.width() == plots.views[0].size_px()[0], timeout=10_000
    )
