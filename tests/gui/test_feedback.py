"""Feedback that is about something sits beside it and is never stale: the root's line under
the slice views (every change, undo and redo included), Start refused for a root far from
tissue, what a click in CSF lands on, the pointer readout, the progress line and percentage,
the Run menu, the Inspect tab during a new run, the territory colour key, and a dialog for an
angiogram that covers almost none of the tissue."""

from __future__ import annotations

import colorsys

import nibabel as nib
import numpy as np
from gui_helpers import hue_mask, quick
from PySide6.QtCore import QPoint, Qt
from PySide6.QtGui import QColor, QImage
from scipy.ndimage import distance_transform_edt

from savo_gui.core.annealer import ChunkReport
from savo_gui.gui.ortho_view import READOUT_HINT
from savo_gui.gui.tree_colours import TERRITORY_RGB
from savo_gui.io.demo import load_demo
from savo_gui.io.root import MAX_GAP_MM, check_root

LONG = 120_000  # ms: the machine is shared


# --- helpers ---
def _pixels(widget) -> np.ndarray:
    img = widget.grab().toImage().convertToFormat(QImage.Format.Format_RGB888)
    w, h = img.width(), img.height()
    a = np.frombuffer(img.constBits(), np.uint8).reshape(h, img.bytesPerLine())[:, : 3 * w]
    return a.reshape(h, w, 3).copy()


def _line_hue(widget) -> float:
    """Hue (degrees) of the most common colour of a widget's picture: its background."""
    px = _pixels(widget).reshape(-1, 3)
    colours, counts = np.unique(px, axis=0, return_counts=True)
    r, g, b = colours[np.argmax(counts)] / 255.0
    h, s, _v = colorsys.rgb_to_hsv(r, g, b)
    assert s > 0.08, f"the line's background {colours[np.argmax(counts)]} has no colour"
    return 360.0 * h


def _hue_is(hue: float, want: float, tol: float = 25.0) -> bool:
    return abs((hue - want + 180.0) % 360.0 - 180.0) <= tol


GREEN, AMBER, RED = 130.0, 42.0, 4.0


def _world(tissue, ijk) -> np.ndarray:
    return tissue.voxel_to_world_mm(np.asarray(ijk, dtype=float))


def _far_root(tissue, mm: float = 22.5) -> np.ndarray:
    """A voxel centre inside the tissue's box about ``mm`` from the nearest tissue voxel."""
    d = distance_transform_edt(~tissue.mask, sampling=tissue.voxel_size_mm)
    k = np.argmin(np.abs(d - mm))
    return _world(tissue, np.unravel_index(k, d.shape))


def _deep_root(tissue) -> np.ndarray:
    return _world(tissue, np.unravel_index(np.argmax(tissue.distance_m), tissue.shape))


def _state(w):
    return w.slices.root_line.property("level"), w.slices.root_line.text()


# --- the root ---
def test_the_root_line_follows_every_change_undo_redo_and_tissue(demo_window, qtbot):
    w = demo_window
    t = w.doc.tissue
    line = w.slices.root_line
    # under the slice views, across both columns
    top_of_views = max(
        v.mapTo(w.slices, QPoint(0, v.height())).y() for v in w.slices.views.values()
    )
    assert line.isVisible() and line.mapTo(w.slices, QPoint(0, 0)).y() >= top_of_views
    level, text = _state(w)
    assert level == "ok" and "outside grey and white matter" in text, text
    assert _hue_is(_line_hue(line), GREEN)

    w.doc.push_root(_deep_root(t))
    level, text = _state(w)
    assert level == "warning" and "deep inside white matter" in text
    assert "is this the root you meant" in text
    assert _hue_is(_line_hue(line), AMBER)
    assert w.run_panel.start_button.isEnabled()  # a deep root only warns

    w.doc.push_root(_far_root(t))
    level, text = _state(w)
    assert level == "error" and "cannot be used" in text and "Start is disabled" in text
    assert _hue_is(_line_hue(line), RED)

    w.menu_actions["undo"].trigger()  # back to the deep root
    assert _state(w)[0] == "warning"
    w.menu_actions["undo"].trigger()  # back to the demo's root
    assert _state(w)[0] == "ok" and _hue_is(_line_hue(line), GREEN)
    w.menu_actions["redo"].trigger()
    level, text = _state(w)
    assert level == "warning" and _hue_is(_line_hue(line), AMBER)

    # a click outside the image (the view's black margin) leaves it as it is
    view = w.slices.views["axial"]
    qtbot.mouseClick(view, Qt.MouseButton.LeftButton, pos=QPoint(2, 2))
    assert _state(w) == (level, text)

    # a new tissue without a root
    w.doc.set_tissue(t, {"kind": "demo"}, root_mm=None)
    level, text = _state(w)
    assert level == "none" and "not set" in text


def test_start_is_refused_for_a_root_far_from_tissue_and_allowed_near_it(demo_window):
    w = demo_window
    t = w.doc.tissue
    far = _far_root(t)
    with np.testing.assert_raises(ValueError):  # io's own verdict, as the command line's
        check_root(t, far, warn=False)
    w.doc.push_root(far)
    panel = w.run_panel
    assert not panel.start_button.isEnabled() and not w.menu_actions["start"].isEnabled()
    assert "root" in panel.why_label.text() and panel.why_label.isVisible()
    w.start_run()
    assert w.controller.state == "idle"
    # just within reach, on the surface, deep inside: all allowed
    near = _far_root(t, MAX_GAP_MM - 2.0)
    for root in (near, load_demo().root_mm, _deep_root(t)):
        w.doc.push_root(root)
        assert panel.start_button.isEnabled() and w.menu_actions["start"].isEnabled(), root
        assert panel.why_label.text() == ""


def test_a_click_in_csf_next_to_a_vessel_says_what_it_landed_on(demo_window, qtbot):
    w = demo_window
    t, angio = w.doc.tissue, w.doc.angiogram
    g = w.slices.grid
    # a CSF point of the 1 mm angiogram grid, dark itself, a bright vessel 1-4 mm away
    data = angio.data
    bright = distance_transform_edt(data < 0.8, sampling=g.voxel_size_mm)
    tissue_near = distance_transform_edt(~t.mask, sampling=t.voxel_size_mm)
    cands = np.argwhere((data < 0.2) & (bright >= 1.0) & (bright <= 4.0))
    world = g.voxel_to_world_mm(cands.astype(float))
    tv = np.floor(t.world_mm_to_voxel(world) + 0.5).astype(int)
    ok = (t.labels[tuple(tv.T)] == 0) & (tissue_near[tuple(tv.T)] < 8.0)
    ijk = cands[np.flatnonzero(ok)[0]].astype(float)
    w.slices.set_cursor_voxel(ijk)
    view = w.slices.views["axial"]
    pos = view.voxel_to_widget(ijk)
    qtbot.mouseClick(view, Qt.MouseButton.LeftButton, pos=QPoint(round(pos.x()), round(pos.y())))
    assert w.doc.root_mm is not None
    check = check_root(t, w.doc.root_mm, warn=False)
    level, text = _state(w)
    # dark here, a bright vessel a few mm away: amber, saying the root missed the vessel
    # (the usability pass: a green line had reassured a user who had missed it)
    assert level == "warning" and check.label == "outside"
    assert "not on a bright vessel" in text
    assert "outside grey and white matter" in text
    assert f"{check.distance_mm:.1f} mm from the nearest" in text, text
    here = data[tuple(np.floor(g.world_mm_to_voxel(w.doc.root_mm) + 0.5).astype(int))]
    assert f"angiogram {here:.2f} here" in text, text
    best = float(text.split("brightest within 5 mm ")[1].split(" ")[0])
    assert best >= 0.8, text


def test_the_pointer_readout_clears_when_the_pointer_leaves_the_image(demo_window, qtbot):
    w = demo_window
    view = w.slices.views["coronal"]
    centre = view.rect().center()
    qtbot.mouseMove(view, centre)
    qtbot.waitUntil(lambda: "world (" in w.slices.readout.text(), timeout=5_000)
    qtbot.mouseMove(view, QPoint(1, 1))  # the black margin beside the image
    qtbot.waitUntil(lambda: w.slices.readout.text() == READOUT_HINT, timeout=5_000)
    qtbot.mouseMove(view, centre)
    qtbot.waitUntil(lambda: "world (" in w.slices.readout.text(), timeout=5_000)
    qtbot.mouseMove(w.run_panel.start_button)  # out of the view altogether
    qtbot.waitUntil(lambda: w.slices.readout.text() == READOUT_HINT, timeout=5_000)


# --- the run ---
def _report(step: int, total: int, rate: float = 250_000.0) -> ChunkReport:
    fields = dict.fromkeys(ChunkReport.__dataclass_fields__, 0.0)
    fields.update(step=step, steps_total=total, temperature=0.5, steps_per_second=rate)
    fields["done"] = step >= total
    return ChunkReport(**fields)


def _contrast(a: QColor, b: QColor) -> float:
    def lum(c: QColor) -> float:
        ch = [v / 255.0 for v in (c.red(), c.green(), c.blue())]
        ch = [v / 12.92 if v <= 0.03928 else ((v + 0.055) / 1.055) ** 2.4 for v in ch]
        return 0.2126 * ch[0] + 0.7152 * ch[1] + 0.0722 * ch[2]

    hi, lo = sorted((lum(a), lum(b)), reverse=True)
    return (hi + 0.05) / (lo + 0.05)


def test_the_progress_percentage_is_legible_at_every_fill(window, qtbot):
    panel = window.run_panel
    bar, label = panel.progress, panel.percent_label
    for frac in (0.0, 0.07, 0.5, 0.97, 1.0):
        panel.show_report(_report(round(frac * 1_000_000), 1_000_000))
        # nothing is written on the bar (white over the fill, dark over the rest): the
        # percentage is beside it, clear of it, in the window's own text colours
        assert not bar.isTextVisible()
        assert label.isVisible() and label.text() == (
            f"{100 * frac:.1f} %" if frac < 1 else "100 %"
        )
        lab_rect = label.geometry().translated(label.parentWidget().mapTo(panel, QPoint(0, 0)))
        bar_rect = bar.geometry().translated(bar.parentWidget().mapTo(panel, QPoint(0, 0)))
        assert not lab_rect.intersects(bar_rect)
        pal = label.palette()
        assert _contrast(pal.color(label.foregroundRole()), pal.color(label.backgroundRole())) > 4.5
        assert label.fontMetrics().horizontalAdvance(label.text()) <= label.width()
    assert "ETA" in panel.rate_label.text() or "done" in panel.rate_label.text()


def test_run_menu_follows_the_buttons_and_the_eta_stays_when_paused_and_stopped(demo_window, qtbot):
    w = demo_window
    acts, panel = w.menu_actions, w.run_panel

    def menu():
        return {k: acts[k].isEnabled() for k in ("start", "pause", "resume", "stop")}

    assert menu() == {"start": True, "pause": False, "resume": False, "stop": False}
    w.form.set_params(quick(steps=10**9))
    acts["start"].trigger()
    qtbot.waitUntil(lambda: w.controller.state == "running", timeout=LONG)
    qtbot.waitUntil(lambda: "ETA" in panel.rate_label.text(), timeout=LONG)
    assert menu() == {"start": False, "pause": True, "resume": False, "stop": True}

    acts["pause"].trigger()
    qtbot.waitUntil(lambda: w.controller.state == "paused", timeout=LONG)
    assert menu() == {"start": False, "pause": False, "resume": True, "stop": True}
    text = panel.rate_label.text().replace("\u00a0", " ")
    assert "steps/s" in text and "ETA" in text and "once resumed" in text, text
    assert "Paused" in panel.state_label.text()

    acts["resume"].trigger()
    qtbot.waitUntil(lambda: w.controller.state == "running", timeout=LONG)
    assert menu() == {"start": False, "pause": True, "resume": False, "stop": True}
    acts["stop"].trigger()
    qtbot.waitUntil(lambda: w.controller.state == "stopped", timeout=LONG)
    assert menu() == {"start": True, "pause": False, "resume": False, "stop": False}
    text = panel.rate_label.text().replace("\u00a0", " ")
    step = w.controller.last_report.step
    assert f"step {step:,}" in text and "left if resumed" in text, text
    assert "Stopped" in panel.state_label.text()


def test_inspect_drops_the_previous_runs_results_when_a_new_run_starts(window, finished_run, qtbot):
    w = window
    assert w.inputs.open_run_dir(finished_run), w.notifier.texts()
    w.tabs.setCurrentWidget(w.inspect)
    qtbot.waitUntil(lambda: w.inspect.result is not None and not w.inspect.busy, timeout=LONG)
    assert w.inspect.territory_table.rowCount() == 3
    # a new run (other seed): nothing of the previous tree may stay on show
    w.run_panel.seed_spin.setValue(11)
    w.form.set_params(quick(steps=10**9))
    assert not w.resumable()
    w.run_panel.start_button.click()
    assert w.inspect.result is None
    assert w.inspect.territory_table.rowCount() == 0 and w.inspect.order_table.rowCount() == 0
    assert w.inspect.figure_box.count() == 0
    assert "run is under way" in w.inspect.state_label.text()
    qtbot.waitUntil(lambda: w.controller.last_report is not None, timeout=LONG)
    qtbot.wait(500)
    assert w.inspect.territory_table.rowCount() == 0
    w.controller.stop()
    qtbot.waitUntil(lambda: w.controller.state == "stopped", timeout=LONG)


def test_an_analysis_under_way_when_a_run_starts_is_not_shown(window, finished_run, qtbot):
    w = window
    assert w.inputs.open_run_dir(finished_run)
    w.analyse_current_tree()
    assert w.inspect.busy
    w.inspect.clear("cleared")
    qtbot.waitUntil(lambda: not w.inspect.busy, timeout=LONG)
    assert w.inspect.result is None and w.inspect.territory_table.rowCount() == 0
    assert w.inspect.state_label.text() == "cleared"


def test_the_territory_table_shows_each_territorys_colour_and_name(window, finished_run, qtbot):
    w = window
    assert w.inputs.open_run_dir(finished_run)
    w.tabs.setCurrentWidget(w.inspect)
    qtbot.waitUntil(lambda: w.inspect.result is not None and not w.inspect.busy, timeout=LONG)
    tab = w.inspect.territory_table
    names = ("largest (yellow)", "second (green)", "third (purple)")
    img = _pixels(tab.viewport())
    for row, (rgb, name) in enumerate(zip(TERRITORY_RGB, names, strict=True)):
        item = tab.item(row, 0)
        assert item.text().startswith(f"{row + 1}  ") and name in item.text(), item.text()
        assert item.data(Qt.ItemDataRole.DecorationRole) == QColor(*rgb)
        # the swatch is drawn: the territory's colour in its row of the first column, and
        # in no other row
        r = tab.visualItemRect(item)
        for other, rgb2 in enumerate(TERRITORY_RGB):
            rr = tab.visualItemRect(tab.item(other, 0))
            seen = hue_mask(img[rr.top() : rr.bottom(), r.left() : r.right()], rgb).sum()
            assert (seen > 20) == (other == row), (row, other, seen, rgb2)


# --- the angiogram ---
def test_an_angiogram_covering_one_percent_of_the_tissue_gets_a_dialog(demo_window, tmp_path):
    w = demo_window
    t = w.doc.tissue
    # a 10 x 10 x 11 voxel block of the tissue grid, inside the tissue: ~1 % of its voxels
    i, j, k = np.unravel_index(np.argmax(t.distance_m), t.shape)
    lo = np.array([i - 5, j - 5, k - 5])
    aff = t.affine.copy()
    aff[:3, 3] = t.voxel_to_world_mm(lo.astype(float))
    block = np.zeros(t.shape, bool)
    block[lo[0] : lo[0] + 10, lo[1] : lo[1] + 10, lo[2] : lo[2] + 11] = True
    share = (block & t.mask).sum() / t.mask.sum()
    assert 0.005 < share < 0.02, share
    path = tmp_path / "small-angio.nii.gz"
    nib.save(nib.Nifti1Image(np.ones((10, 10, 11), np.float32), aff), str(path))
    before = len(w.notifier.messages("warning"))
    assert w.inputs.open_angiogram(path)
    warnings = w.notifier.messages("warning")[before:]
    assert len(warnings) == 1, w.notifier.texts()
    assert f"{100 * share:.1f} %" in warnings[0].text and path.name in warnings[0].text
    # a whole-brain angiogram draws none
    assert w.inputs.open_angiogram(load_demo().angiogram.meta["path"])
    assert len(w.notifier.messages("warning")) == before + 1


def test_the_root_line_mentions_the_angiogram_only_when_one_is_open(demo_window):
    w = demo_window
    assert "angiogram" in w.slices.root_line.text()
    w.doc.set_angiogram(None, None)
    assert "angiogram" not in w.slices.root_line.text() and _state(w)[0] == "ok"
