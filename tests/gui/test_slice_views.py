"""The demo in the slice views: linked crosshair, orientation labels, root picking by click
and drag (checked against the affine), undo/redo, window/level, stepping, readout."""

from __future__ import annotations

import numpy as np
from PySide6.QtCore import QPoint, QPointF, Qt
from PySide6.QtGui import QImage

from savo_gui.io.demo import load_demo


def _crosshair_px(view) -> tuple[int, int]:
    """Column and row of the green crosshair lines in a picture of ``view``."""
    img = view.grab().toImage().convertToFormat(QImage.Format.Format_RGB888)
    w, h = img.width(), img.height()
    a = np.frombuffer(img.constBits(), np.uint8).reshape(h, img.bytesPerLine())[:, : 3 * w]
    a = a.reshape(h, w, 3).astype(int)
    green = (a[..., 1] > 150) & (a[..., 0] < 130) & (a[..., 2] < 130)
    col = int(np.argmax(green.sum(axis=0)))
    row = int(np.argmax(green.sum(axis=1)))
    assert green[:, col].sum() > 0.3 * h and green[row].sum() > 0.05 * w, "no crosshair seen"
    return col, row


def test_demo_opens_with_its_tissue_root_angiogram_and_labels(demo_window):
    w = demo_window
    demo = load_demo()
    assert "demo" in w.windowTitle()
    assert w.doc.tissue.shape == demo.tissue.shape
    np.testing.assert_allclose(w.doc.root_mm, demo.root_mm)
    assert w.doc.angiogram is not None and w.slices.grid.factor == 2
    labels = {n: v._labels for n, v in w.slices.views.items()}
    assert labels["axial"] == {"left": "R", "right": "L", "top": "A", "bottom": "P"}
    assert labels["sagittal"]["top"] == "S"
    assert w.slices.background_box.currentText() == "angiogram"
    # the quick preview preset is offered for a first look
    assert w.form.preset_box.currentData() == "quick-preview"


def test_click_sets_the_root_at_the_world_point_under_the_pointer(demo_window, qtbot):
    w = demo_window
    view = w.slices.views["axial"]
    target = np.array([-30.3, 10.4, 5.7])  # not a voxel centre
    w.slices.goto_edit.setText("-30.3, 10.4, 5.7")
    qtbot.keyClick(w.slices.goto_edit, Qt.Key.Key_Return)
    col, row = _crosshair_px(view)
    qtbot.mouseClick(view, Qt.MouseButton.LeftButton, pos=QPoint(col, row))
    # expected from the affine alone: the in-plane coordinates of the target, on the
    # voxel-centre plane of the slice shown
    aff = w.slices.grid.affine
    ijk = np.linalg.solve(aff[:3, :3], target - aff[:3, 3])
    normal = w.slices.planes["axial"].normal
    ijk[normal] = np.floor(ijk[normal] + 0.5)
    expected = aff[:3, :3] @ ijk + aff[:3, 3]
    screen_px_mm = 1.0 / view._scale()
    assert np.abs(w.doc.root_mm - expected).max() <= max(0.5, 1.5 * screen_px_mm), w.doc.root_mm
    # 30 pixels further right on screen is further left in the world (radiological)
    x_before = w.doc.root_mm[0]
    qtbot.mouseClick(view, Qt.MouseButton.LeftButton, pos=QPoint(col + 30, row))
    assert w.doc.root_mm[0] < x_before - 1.0
    # the root marker is in every view and the 3-D view
    for v in w.slices.views.values():
        np.testing.assert_allclose(
            w.slices.grid.voxel_to_world_mm(v.root_ijk), w.doc.root_mm, atol=1e-9
        )
    assert w.view3d._root_actor is not None
    np.testing.assert_allclose(w.view3d._root_actor.GetCenter(), w.doc.root_mm, atol=0.2)


def test_root_changes_undo_and_redo(demo_window, qtbot):
    w = demo_window
    start = w.doc.root_mm.copy()
    view = w.slices.views["coronal"]
    qtbot.mouseClick(view, Qt.MouseButton.LeftButton, pos=view.rect().center())
    clicked = w.doc.root_mm.copy()
    assert not np.allclose(clicked, start)
    w.menu_actions["undo"].trigger()
    np.testing.assert_allclose(w.doc.root_mm, start)
    # the slices follow the restored root (the usability pass: it had looked off-slice)
    np.testing.assert_allclose(w.slices.cursor_world_mm, start, atol=1e-6)
    w.menu_actions["redo"].trigger()
    np.testing.assert_allclose(w.doc.root_mm, clicked)
    np.testing.assert_allclose(w.slices.cursor_world_mm, clicked, atol=1e-6)


def test_dragging_the_root_marker_moves_it_as_one_undo_step(demo_window, qtbot):
    w = demo_window
    view = w.slices.views["sagittal"]
    start = w.doc.root_mm.copy()
    w.slices.set_cursor_world(start)
    p0 = view.voxel_to_widget(view.root_ijk)
    qtbot.mousePress(view, Qt.MouseButton.LeftButton, pos=p0.toPoint())
    for dx in (5, 10, 20, 40):
        qtbot.mouseMove(view, pos=(p0 + QPointF(dx, -dx / 2)).toPoint())
    qtbot.mouseRelease(view, Qt.MouseButton.LeftButton, pos=(p0 + QPointF(40, -20)).toPoint())
    moved = w.doc.root_mm.copy()
    # sagittal: screen right is posterior (-y), screen up is superior (+z)
    assert moved[1] < start[1] - 2 and moved[2] > start[2] + 1
    assert moved[0] == start[0]  # the drag stays in the plane
    w.menu_actions["undo"].trigger()
    np.testing.assert_allclose(w.doc.root_mm, start)


def test_a_root_deep_in_tissue_is_warned_about_not_refused(demo_window):
    w = demo_window
    t = w.doc.tissue
    deep = np.unravel_index(np.argmax(t.distance_m), t.shape)
    deep_mm = t.voxel_to_world_mm(np.array(deep, float))
    w.doc.push_root(deep_mm)
    np.testing.assert_allclose(w.doc.root_mm, deep_mm)
    # said beside the views, where the root is picked (tests/gui/test_feedback.py)
    assert "deep inside" in w.slices.root_line.text()
    assert w.run_panel.start_button.isEnabled()


def test_wheel_and_keys_step_the_slices_and_the_views_stay_linked(demo_window, qtbot):
    w = demo_window
    ax, cor = w.slices.views["axial"], w.slices.views["coronal"]
    k0 = ax.slice_index
    ax.setFocus()
    qtbot.keyClick(ax, Qt.Key.Key_Up)
    assert ax.slice_index == k0 + 1
    qtbot.keyClick(ax, Qt.Key.Key_PageDown)
    assert ax.slice_index == k0 - 9
    # the coronal view's crosshair follows: its row is the axial slice's height
    row = cor.plane.voxel_to_pixel(w.slices.cursor_ijk)[1]
    assert abs(cor.plane.pixel_to_voxel(0, row, 0)[ax.plane.normal] - ax.slice_index) < 1e-9


def test_window_level_drag_and_auto_window(demo_window, qtbot):
    w = demo_window
    view = w.slices.views["axial"]
    lo, hi = w.slices.window
    c = view.rect().center()
    qtbot.mousePress(view, Qt.MouseButton.RightButton, pos=c)
    qtbot.mouseMove(view, pos=c + QPoint(60, 0))
    qtbot.mouseRelease(view, Qt.MouseButton.RightButton, pos=c + QPoint(60, 0))
    assert (w.slices.window[1] - w.slices.window[0]) > (hi - lo) * 1.1
    box = w.slices.window_box
    box.setCurrentIndex(box.findData("auto"))
    box.activated.emit(box.currentIndex())
    np.testing.assert_allclose(w.slices.window, (lo, hi))


def test_readout_and_go_to_box(demo_window, qtbot):
    w = demo_window
    w.slices.goto_edit.setText("-20, 5, 10")
    qtbot.keyClick(w.slices.goto_edit, Qt.Key.Key_Return)
    np.testing.assert_allclose(w.slices.cursor_world_mm, (-20, 5, 10), atol=1e-9)
    assert "world (-20.0, 5.0, 10.0) mm" in w.slices.readout.text()
    t = w.doc.tissue
    ijk = np.floor(t.world_mm_to_voxel((-20, 5, 10)) + 0.5).astype(int)
    assert f"tissue voxel ({ijk[0]}, {ijk[1]}, {ijk[2]})" in w.slices.readout.text()
    assert "angiogram" in w.slices.readout.text()
    w.slices.goto_edit.setText("left of here")
    qtbot.keyClick(w.slices.goto_edit, Qt.Key.Key_Return)
    assert "three numbers" in w.notifier.texts("status")
    np.testing.assert_allclose(w.slices.cursor_world_mm, (-20, 5, 10), atol=1e-9)


def test_mip_background_shows_the_brightest_vessel_along_the_view(demo_window):
    w = demo_window
    w.slices.background_box.setCurrentText("angiogram MIP")
    view = w.slices.views["axial"]
    w.slices.opacity_slider.setValue(0)
    rgb = view._rgb.astype(int)
    data = w.doc.angiogram.data
    mip = w.slices.planes["axial"].project(data.max(axis=w.slices.planes["axial"].normal))
    lo, hi = w.slices.window
    want = np.clip((mip - lo) * 255.0 / (hi - lo), 0, 255)
    np.testing.assert_allclose(rgb[..., 0], want, atol=1.01)
