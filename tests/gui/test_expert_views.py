"""What users of Slicer, ITK-SNAP and FSLeyes expect: window and level as numbers and presets,
the anatomical directions and the slices in the 3-D view, undo of parameter edits, and a page
of every shortcut read from the actions themselves."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyvista as pv
from gui_helpers import hue_mask
from PySide6.QtCore import QPoint, Qt
from PySide6.QtGui import QAction, QKeySequence
from PySide6.QtWidgets import QMenu

from savo_gui.core.params import Params, display_value, preset
from savo_gui.gui.slicing import PLANE_COLOURS, WINDOW_PRESETS, window_level

ROOT = Path(__file__).resolve().parents[2]


def _type(qtbot, widget, text):
    """Replace the text of a line edit (or a spin box's) and press Enter."""
    edit = widget.lineEdit() if hasattr(widget, "lineEdit") else widget
    edit.selectAll()
    qtbot.keyClicks(edit, text)
    qtbot.keyClick(edit, Qt.Key.Key_Return)


def _pick(box, data):
    """Choose the item of ``box`` holding ``data`` as a user does (activated)."""
    i = box.findData(data)
    assert i >= 0, data
    box.setCurrentIndex(i)
    box.activated.emit(i)


def _shown(spin) -> float:
    return float(spin.text().replace(",", ""))


# --- window and level ---


def test_window_and_level_are_numbers_a_right_drag_moves_and_typing_sets(demo_window, qtbot):
    s = demo_window.slices
    lo, hi = s.window
    assert s.window_box.currentData() == "auto"
    # the numbers are the window's, in the angiogram's intensities (0-1 here: 3 decimals)
    width, level = window_level(lo, hi)
    assert s.window_spin.decimals() == 3
    assert abs(_shown(s.window_spin) - width) <= 5e-4
    assert abs(_shown(s.level_spin) - level) <= 5e-4
    # a right drag sideways widens the window: the number follows, the preset is Custom
    view = s.views["axial"]
    c = view.rect().center()
    qtbot.mousePress(view, Qt.MouseButton.RightButton, pos=c)
    qtbot.mouseMove(view, pos=c + QPoint(80, 0))
    qtbot.mouseRelease(view, Qt.MouseButton.RightButton, pos=c + QPoint(80, 0))
    width2, level2 = window_level(*s.window)
    assert width2 > 1.2 * width
    assert abs(_shown(s.window_spin) - width2) <= 5e-4
    assert s.window_box.currentData() is None and s.window_box.currentText() == "Custom"
    # typed numbers set the image: black at level - window/2, white at level + window/2
    _type(qtbot, s.window_spin, "0.2")
    _type(qtbot, s.level_spin, "0.3")
    np.testing.assert_allclose(s.window, (0.2, 0.4), atol=1e-9)
    s.opacity_slider.setValue(0)
    k = view.slice_index
    bg = s.planes["axial"].image(demo_window.doc.angiogram.data, k)
    want = np.clip((bg - 0.2) * 255.0 / 0.2, 0, 255)
    np.testing.assert_allclose(view._rgb[..., 0], want, atol=1.01)


def test_window_presets_read_what_is_shown(demo_window):
    s = demo_window.slices
    data = demo_window.doc.angiogram.data
    nz = data[data != 0]
    _pick(s.window_box, "full")
    np.testing.assert_allclose(s.window, (data.min(), data.max()))
    _pick(s.window_box, "vessels")
    assert s.background_box.currentText() == "angiogram"
    np.testing.assert_allclose(s.window, np.percentile(nz, [90, 99.9]), rtol=0.02)
    # the tissue between the vessels is black, the brightest voxels white
    assert s.window[0] > np.median(nz)
    # the MIP preset shows the MIP and windows it from its own values
    _pick(s.window_box, "vessels_mip")
    assert s.background_box.currentText() == "angiogram MIP"
    mips = np.concatenate([s._mip(n).ravel() for n in s.views])
    np.testing.assert_allclose(
        s.window, np.percentile(mips[mips != 0], [50, 99.5]), rtol=0.02, atol=1e-6
    )
    # back to the slice: the vessel preset follows the background
    s.background_box.setCurrentText("angiogram")
    assert s.window_box.currentData() == "vessels"
    # the label map has no vessels: Auto, and its own window
    s.background_box.setCurrentText("labels")
    assert s.window_box.currentData() == "auto"
    assert s.window == (0.0, 2.5)
    assert all(WINDOW_PRESETS[k].why for k in WINDOW_PRESETS)


def test_vessel_presets_wait_for_an_angiogram(window, qtbot):
    from savo_gui.io.demo import load_demo

    demo = load_demo()
    window.doc.set_tissue(demo.tissue, {"kind": "demo"}, root_mm=demo.root_mm)
    s = window.slices
    model = s.window_box.model()
    enabled = {s.window_box.itemData(i): model.item(i).isEnabled() for i in range(4)}
    assert enabled == {"auto": True, "full": True, "vessels": False, "vessels_mip": False}
    s.apply_window_preset("vessels")
    assert "open an angiogram" in window.notifier.texts("status")
    assert s.background_box.currentText() == "labels"


def test_the_window_preset_is_saved_with_the_session(demo_window, tmp_path):
    w = demo_window
    _pick(w.slices.window_box, "vessels")
    window = w.slices.window
    path = tmp_path / "s.savo.json"
    assert w.inputs.save_session(path)
    _pick(w.slices.window_box, "full")
    assert w.inputs.open_session(path)
    assert w.slices.window_box.currentData() == "vessels"
    np.testing.assert_allclose(w.slices.window, window)


# --- the 3-D view: orientation and slices ---


def test_the_3d_view_shows_which_way_the_subject_faces(demo_window):
    v = demo_window.view3d
    # the cube in the corner: each letter lies flat on its face (world RAS: +x is right)
    cube = pv.wrap(v.marker.GetOrientationMarker().GetMapper().GetInput())
    letter = cube.cell_data["letter"]
    centres = cube.cell_centers().points
    faces = (("R", 0, 1), ("L", 0, -1), ("A", 1, 1), ("P", 1, -1), ("S", 2, 1), ("I", 2, -1))
    for ch, axis, sign in faces:
        on = centres[letter == ord(ch)]
        assert len(on) > 0, ch
        np.testing.assert_allclose(on[:, axis], 0.505 * sign, atol=1e-6, err_msg=ch)
        assert np.abs(np.delete(on, axis, axis=1)).max() < 0.45, ch  # within the face
    # the letters at the edges, as the slice views': from below, the subject's right on the
    # left (as the axial slice); from the side of a left hemisphere, anterior on the left
    v.view_bottom()
    v.screenshot()
    assert v._edge_text == {"left": "R", "right": "L", "top": "A", "bottom": "P"}
    v.view_side()
    with_marker = v.screenshot()
    assert v._edge_text == {"left": "A", "right": "P", "top": "S", "bottom": "I"}
    assert v.edge_annotation.GetText(7) == "S"
    # the picture: the cube in the lower left corner, the letters at the edges
    v.set_marker_shown(False)
    plain = v.screenshot()
    h, w, _ = plain.shape
    corner = (slice(int(h * 0.86), h), slice(0, int(w * 0.15)))
    top = (slice(0, int(h * 0.05)), slice(int(w * 0.45), int(w * 0.55)))
    for part in (corner, top):
        changed = np.abs(with_marker[part].astype(int) - plain[part]).max(axis=2) > 40
        assert changed.sum() > 30, part
    bg = np.abs(plain[corner].astype(int) - plain[2, 2]).max(axis=2) > 10
    assert bg.sum() == 0  # nothing there without the marker
    assert not demo_window.menu_actions["orientation_marker"].isChecked()
    demo_window.menu_actions["orientation_marker"].trigger()
    assert v.marker_shown and v.edge_annotation.GetVisibility()


def test_the_slices_shown_are_outlined_in_3d_and_follow_the_crosshair(demo_window, qtbot):
    w = demo_window
    v, s = w.view3d, w.slices
    v.view_side()
    assert v.slices_shown and v._slices_actor.GetVisibility()
    pts = np.asarray(v._slices.points)
    assert pts.shape == (12, 3)
    # each outline is its slice: the axial one at the crosshair's height, the whole grid wide
    s.goto_edit.setText("-30, 10, 12")
    qtbot.keyClick(s.goto_edit, Qt.Key.Key_Return)
    k = w.slices._slice_of("axial")
    g = s.grid
    want = {n: g.voxel_to_world_mm(s.planes[n].outline_voxels(s._slice_of(n))) for n in s.views}
    pts = np.asarray(v._slices.points)
    np.testing.assert_allclose(pts, np.concatenate(list(want.values())), atol=1e-6)
    z_slice = g.voxel_to_world_mm([0, 0, k])[2]
    np.testing.assert_allclose(pts[:4, 2], z_slice, atol=1e-6)
    assert abs(z_slice - 12) <= 0.5 * g.voxel_size_mm[2] + 1e-9
    # drawn in the slice view's frame colour: the sagittal outline (face on from the side)
    img = v.screenshot()
    mask = hue_mask(img, PLANE_COLOURS["sagittal"], tol_deg=15)
    c0, c1 = (np.array(v.world_to_pixel(p)) for p in want["sagittal"][:2])
    mid = np.round((c0 + c1) / 2).astype(int)  # the middle of one edge
    assert mask[mid[1] - 3 : mid[1] + 4, mid[0] - 3 : mid[0] + 4].any()
    # the camera frames the tissue, not the larger image box the outlines span
    ren = v.plotter.renderer
    bounds = ren.ComputeVisiblePropBounds()
    v.set_slices_shown(False)
    assert ren.ComputeVisiblePropBounds() == bounds
    v.set_slices_shown(True)


def test_moving_the_crosshair_renders_the_3d_view_only_when_a_slice_moves(demo_window, qtbot):
    w = demo_window
    v, s = w.view3d, w.slices
    qtbot.wait(50)
    moved = []
    s.slicesMoved.connect(moved.append)
    n0 = v.n_renders
    # within the voxels shown: no slice moves, nothing is sent, no render
    s.set_cursor_voxel(np.floor(s.cursor_ijk + 0.5) + 0.3)
    s.set_cursor_voxel(np.floor(s.cursor_ijk + 0.5) - 0.3)
    qtbot.wait(50)
    assert moved == [] and v.n_renders == n0
    # three slice steps in one event-loop pass: three moves, one render
    view = s.views["axial"]
    for _ in range(3):
        qtbot.keyClick(view, Qt.Key.Key_Up)
    assert len(moved) == 3
    qtbot.waitUntil(lambda: v.n_renders > n0, timeout=2000)
    qtbot.wait(50)
    assert v.n_renders == n0 + 1
    # hidden outlines: a move renders nothing, and showing them again shows where they are now
    w.menu_actions["slice_planes"].trigger()
    assert not v.slices_shown
    qtbot.wait(50)
    n1 = v.n_renders
    qtbot.keyClick(view, Qt.Key.Key_Up)
    qtbot.wait(50)
    assert v.n_renders == n1
    v.set_slices_shown(True)
    assert w.menu_actions["slice_planes"].isChecked()
    np.testing.assert_allclose(
        np.asarray(v._slices.points)[:4], s.slice_outlines_mm()["axial"], atol=1e-9
    )


# --- undo of parameter edits ---


def test_a_committed_parameter_edit_is_one_undo_step_and_the_form_shows_it(window, qtbot):
    w = window
    form, stack = w.form, w.doc.undo_stack
    edit = form.edits["r_ex_m"]
    before = w.doc.params.r_ex_m
    assert edit.text() == "150"
    n = stack.count()
    edit.selectAll()
    qtbot.keyClicks(edit, "200")  # three keystrokes...
    assert stack.count() == n  # ...nothing recorded until the edit is committed
    qtbot.keyClick(edit, Qt.Key.Key_Return)
    assert stack.count() == n + 1
    assert w.doc.params.r_ex_m == 200e-6
    assert w.menu_actions["undo"].text() == "&Undo Change exclusion radius"
    w.menu_actions["undo"].trigger()
    assert w.doc.params.r_ex_m == before
    assert edit.text() == "150"
    w.menu_actions["redo"].trigger()
    assert w.doc.params.r_ex_m == 200e-6 and edit.text() == "200"
    # committing again with nothing changed records nothing; an invalid value neither
    qtbot.keyClick(edit, Qt.Key.Key_Return)
    _type(qtbot, form.edits["gamma"], "0.5")
    assert stack.count() == n + 1
    w.menu_actions["undo"].trigger()  # back to before, the invalid gamma replaced too
    assert form.valid and form.edits["gamma"].text() == display_value("gamma", Params().gamma)
    assert edit.text() == "150"


def test_presets_and_choices_are_undone_and_redone(window, qtbot):
    w = window
    form = w.form
    assert form.preset_box.currentData() == "savo-fast"
    _pick(form.preset_box, "paper")
    assert w.doc.params.to_dict() == preset("paper").to_dict()
    assert w.menu_actions["undo"].text() == "&Undo Preset Paper"
    box = form.edits["t_schedule"]
    i = box.findText("measured")
    box.setCurrentIndex(i)
    box.activated.emit(i)
    assert w.doc.params.t_schedule == "measured"
    assert form.preset_box.currentText() == "(custom)"
    w.menu_actions["undo"].trigger()
    assert box.currentText() == "paper" and form.preset_box.currentData() == "paper"
    w.menu_actions["undo"].trigger()
    assert form.preset_box.currentData() == "savo-fast"
    assert w.doc.params.to_dict() == preset("savo-fast").to_dict()
    assert form.edits["steps"].text() == display_value("steps", preset("savo-fast").steps)
    w.menu_actions["redo"].trigger()
    assert form.preset_box.currentData() == "paper"


def test_parameter_and_root_edits_share_one_history(demo_window, qtbot):
    w = demo_window
    root = w.doc.root_mm.copy()
    view = w.slices.views["coronal"]
    qtbot.mouseClick(view, Qt.MouseButton.LeftButton, pos=view.rect().center())
    moved = w.doc.root_mm.copy()
    _type(qtbot, w.form.edits["n_end"], "300")
    w.menu_actions["undo"].trigger()
    assert w.doc.params.n_end == preset("quick-preview").n_end
    np.testing.assert_allclose(w.doc.root_mm, moved)
    w.menu_actions["undo"].trigger()
    np.testing.assert_allclose(w.doc.root_mm, root)


def test_an_edit_still_in_its_box_is_committed_before_the_edit_menu_undoes(window, qtbot):
    w = window
    edit = w.form.edits["n_end"]
    edit.selectAll()
    qtbot.keyClicks(edit, "512")  # not committed: the focus is still in the box
    (edit_menu,) = [m for m in w.menuBar().findChildren(QMenu) if m.title() == "&Edit"]
    edit_menu.aboutToShow.emit()
    assert w.menu_actions["undo"].isEnabled()
    w.menu_actions["undo"].trigger()
    assert edit.text() == display_value("n_end", preset("savo-fast").n_end)


# --- the shortcuts page ---


def _menu_actions(menu):
    for a in menu.actions():
        if a.menu() is not None:
            yield from _menu_actions(a.menu())
        elif not a.isSeparator():
            yield a


def test_help_lists_every_menu_shortcut_and_every_slice_view_key(window, qtbot):
    from savo_gui.gui.slice_view import KEY_BINDINGS, MOUSE_BINDINGS

    w = window
    w.menu_actions["shortcuts"].trigger()
    w.menu_actions["shortcuts"].trigger()  # asked again: the same dialog
    dialogs = [d for d in w.findChildren(type(w.shortcuts_dialog)) if d.isVisible()]
    assert len(dialogs) == 1
    text = w.shortcuts_dialog.browser.toPlainText()
    cells = [c.strip() for c in text.splitlines()]  # a table's cells, one a line
    native = QKeySequence.SequenceFormat.NativeText
    listed = 0
    for top in w.menuBar().actions():
        menu = top.text().replace("&", "")
        for a in _menu_actions(top.menu()):
            for seq in a.shortcuts():
                name = a.text().replace("&", "").rstrip(".")
                rows = [i for i, c in enumerate(cells) if c.startswith(menu) and c.endswith(name)]
                assert rows, f"{menu} > {name} is not on the page"
                assert seq.toString(native) in cells[rows[0] - 1].split(", "), (name, seq)
                listed += 1
    assert listed >= 12
    for keys, does, _m, _a in KEY_BINDINGS:
        assert does in text
        for k in keys:
            assert QKeySequence(k).toString(native) in text
    for mouse, does in MOUSE_BINDINGS:
        assert mouse in text and does in text
    # read from the actions, not copied: a shortcut added later is on the page
    extra = QAction("Frobnicate the tree", w)
    extra.setShortcut(QKeySequence("Ctrl+Alt+F"))
    w.menuBar().actions()[0].menu().addAction(extra)
    w.menu_actions["shortcuts"].trigger()
    assert "Ctrl+Alt+F" in w.shortcuts_dialog.browser.toPlainText()
    w.shortcuts_dialog.close()


def test_the_slice_view_keys_do_what_the_page_says(demo_window, qtbot):
    from savo_gui.gui.slice_view import KEY_BINDINGS

    slices, doc = demo_window.slices, demo_window.doc
    view = slices.views["axial"]
    for keys, _does, method, arg in KEY_BINDINGS:
        for key in keys:
            k0, z0, n0 = view.slice_index, view.zoom, len(doc.inlets)
            qtbot.keyClick(view, key)
            if method == "step":
                assert view.slice_index == k0 + arg, key
            elif method == "zoom_by":
                assert view.zoom == min(max(z0 * arg, 0.25), 40.0), key
            elif method == "request_add":  # the next click adds an inlet
                assert slices.adding, key
            elif method == "request_delete":  # the selected inlet (the root, then none)
                assert len(doc.inlets) == max(n0 - 1, 0), key
            elif method == "request_cancel":
                assert not slices.adding, key
            else:
                assert view.zoom == 1.0 and view.pan.isNull(), key


def test_the_docs_carry_the_current_shortcut_tables(window):
    from savo_gui.gui.shortcuts import markdown

    docs = (ROOT / "docs" / "gui.md").read_text(encoding="utf-8")
    assert markdown(window) in docs, "regenerate docs/gui.md's shortcut tables"
