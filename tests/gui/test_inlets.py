"""Inlets in the window (issue 17): added, moved, selected, renamed and deleted by clicks and
keys in the slice views and in the inlet table, each one undo step; the line under the views
is about the selected inlet and Start names the inlet it refuses; a forest is drawn one colour
per inlet; sessions and new runs keep the inlets."""

from __future__ import annotations

import json

import numpy as np
from gui_helpers import hue_mask, quick
from PySide6.QtCore import QPoint, QPointF, Qt
from PySide6.QtGui import QImage

from savo_gui.core.annealer import Annealer
from savo_gui.gui import runs
from savo_gui.gui.anneal_worker import best_of
from savo_gui.gui.inlet_table import FLOW, MODE, NAME
from savo_gui.gui.ortho_view import ADD_HINT, inlet_rgb
from savo_gui.gui.tree_colours import TERRITORY_RGB, UNASSIGNED_RGB
from savo_gui.model.forest import ROOT_NAME, Forest, Inlet
from savo_gui.model.tree import VascularTree


def _on_slice(w, view_name: str, d_right: float, d_down: float) -> tuple[QPoint, np.ndarray]:
    """A point of slice view ``view_name`` (widget pixels), offset from the crosshair, and the
    world mm a click there lands on."""
    view = w.slices.views[view_name]
    c = view.voxel_to_widget(w.slices.cursor_ijk)
    p = (c + QPointF(d_right, d_down)).toPoint()
    world = w.slices.grid.voxel_to_world_mm(view.widget_to_voxel(QPointF(p)))
    return p, world


def _click(qtbot, view, p: QPoint) -> None:
    qtbot.mouseClick(view, Qt.MouseButton.LeftButton, pos=p)


def _positions(w) -> list[np.ndarray]:
    return [np.array(i.xyz_mm) for i in w.doc.inlets]


def test_inlets_are_added_moved_selected_renamed_and_deleted_by_clicks_with_undo(
    demo_window, qtbot
):
    w = demo_window
    view = w.slices.views["axial"]
    root = w.doc.root_mm.copy()
    assert [i.name for i in w.doc.inlets] == [ROOT_NAME]
    w.slices.set_cursor_world(root)
    tol = max(0.5, 1.5 / view._scale())

    # A, then a click: a second inlet there, selected; the line under the views says so
    view.setFocus()
    qtbot.keyClick(view, Qt.Key.Key_A)
    assert w.slices.adding and w.slices.root_line.text() == ADD_HINT
    p_add, at_add = _on_slice(w, "axial", 40, 25)
    _click(qtbot, view, p_add)
    assert not w.slices.adding
    assert [i.name for i in w.doc.inlets] == [ROOT_NAME, "inlet 2"] and w.doc.selected == 1
    np.testing.assert_allclose(_positions(w)[0], root)
    assert np.abs(_positions(w)[1] - at_add).max() <= tol
    assert w.slices.root_line.text().startswith("2 of 2 inlets. Inlet 2 (")
    # both drawn, each in its colour, the new one selected
    marks = view.inlets
    assert [m.name for m in marks] == [ROOT_NAME, "inlet 2"]
    assert [m.rgb for m in marks] == [inlet_rgb(0), inlet_rgb(1)] and marks[1].selected

    # a plain click moves the selected inlet (the new one), not the root
    p_move, at_move = _on_slice(w, "axial", -30, 35)
    _click(qtbot, view, p_move)
    assert np.abs(_positions(w)[1] - at_move).max() <= tol
    np.testing.assert_allclose(_positions(w)[0], root)
    assert "Moved inlet 2 to (" in w.notifier.texts()  # and the status bar says so

    # a click on the root's marker selects it and moves nothing
    before = _positions(w)
    _click(qtbot, view, view.voxel_to_widget(view.inlets[0].ijk).toPoint())
    assert w.doc.selected == 0
    np.testing.assert_allclose(np.array(_positions(w)), np.array(before))

    # a drag of inlet 2's marker moves it (and selects it), as one step
    p0 = view.voxel_to_widget(view.inlets[1].ijk)
    qtbot.mousePress(view, Qt.MouseButton.LeftButton, pos=p0.toPoint())
    for dx in (5, 10, 20):
        qtbot.mouseMove(view, pos=(p0 + QPointF(dx, dx)).toPoint())
    qtbot.mouseRelease(view, Qt.MouseButton.LeftButton, pos=(p0 + QPointF(20, 20)).toPoint())
    dragged = _positions(w)[1]
    assert w.doc.selected == 1 and np.linalg.norm(dragged - at_move) > 2.0
    np.testing.assert_allclose(_positions(w)[0], root)

    # renamed in the table
    w.inlet_table.table.item(1, NAME).setText("BA")
    assert [i.name for i in w.doc.inlets] == [ROOT_NAME, "BA"]

    # Delete in a slice view removes the selected inlet
    view.setFocus()
    qtbot.keyClick(view, Qt.Key.Key_Delete)
    assert [i.name for i in w.doc.inlets] == [ROOT_NAME] and w.doc.selected == 0
    assert len(view.inlets) == 1 and w.inlet_table.table.rowCount() == 1

    # every step undone, in turn, and redone
    undo, redo = w.menu_actions["undo"], w.menu_actions["redo"]
    undo.trigger()  # the delete
    assert [i.name for i in w.doc.inlets] == [ROOT_NAME, "BA"] and w.doc.selected == 1
    assert "Undone: Delete inlet BA" in w.notifier.texts()  # the status bar says what
    np.testing.assert_allclose(_positions(w)[1], dragged)
    undo.trigger()  # the rename
    assert w.doc.inlets[1].name == "inlet 2"
    assert w.inlet_table.table.item(1, NAME).text() == "inlet 2"
    undo.trigger()  # the drag
    assert np.abs(_positions(w)[1] - at_move).max() <= tol
    np.testing.assert_allclose(w.slices.cursor_world_mm, _positions(w)[1], atol=1e-6)
    undo.trigger()  # the move by click
    assert np.abs(_positions(w)[1] - at_add).max() <= tol
    undo.trigger()  # the add
    assert [i.name for i in w.doc.inlets] == [ROOT_NAME] and len(view.inlets) == 1
    for _ in range(5):
        redo.trigger()
    assert [i.name for i in w.doc.inlets] == [ROOT_NAME]
    undo.trigger()
    assert [i.name for i in w.doc.inlets] == [ROOT_NAME, "BA"]

    # Shift+click only moves the crosshair; Esc cancels an add
    before = _positions(w)
    p, at = _on_slice(w, "axial", 15, -15)
    qtbot.mouseClick(view, Qt.MouseButton.LeftButton, Qt.KeyboardModifier.ShiftModifier, p)
    np.testing.assert_allclose(np.array(_positions(w)), np.array(before))
    view.setFocus()
    qtbot.keyClick(view, Qt.Key.Key_A)
    qtbot.keyClick(view, Qt.Key.Key_Escape)
    _click(qtbot, view, _on_slice(w, "axial", 10, 10)[0])
    assert len(w.doc.inlets) == 2  # moved the selected one, added none


def test_the_inlet_table_edits_names_and_flows_and_its_selection_is_the_views(demo_window):
    w = demo_window
    t = w.inlet_table
    root = w.doc.root_mm.copy()
    w.doc.add_inlet(root + (8.0, -20.0, 4.0), "BA")
    assert t.table.rowCount() == 2 and t.table.item(1, NAME).text() == "BA"

    # a row chosen in the table: that inlet is selected and the crosshair goes to it
    t.table.selectRow(0)
    assert w.doc.selected == 0
    np.testing.assert_allclose(w.slices.cursor_world_mm, root, atol=1e-6)
    assert "Root (" in w.slices.root_line.text()
    t.table.selectRow(1)
    assert w.doc.selected == 1 and "Inlet BA (" in w.slices.root_line.text()
    np.testing.assert_allclose(w.slices.cursor_world_mm, w.doc.inlets[1].xyz_mm, atol=1e-6)

    # a name a file cannot keep: refused beside the table, the name as it was
    t.table.item(1, NAME).setText("BA, left")
    assert w.doc.inlets[1].name == "BA" and t.table.item(1, NAME).text() == "BA"
    assert "Not renamed" in t.message.text() and "choose another name" in t.message.text()
    t.table.item(1, NAME).setText("ICA-R")
    assert w.doc.inlets[1].name == "ICA-R" and t.message.text() == ""

    # the flow: free until prescribed, then its ml/min editable
    spin, box = t.table.cellWidget(1, FLOW), t.table.cellWidget(1, MODE)
    assert not spin.isEnabled() and w.doc.inlets[1].flow_mode == "free"
    box.setCurrentIndex(box.findData("prescribed"))
    box.activated.emit(box.currentIndex())
    assert w.doc.inlets[1].prescribed and spin.isEnabled()
    spin.setValue(180.0)
    assert w.doc.inlets[1].flow_ml_per_min == 180.0
    assert w.doc.inlets[0].flow_mode == "free"  # the other row untouched

    # each edit one undo step
    w.menu_actions["undo"].trigger()
    assert w.doc.inlets[1].prescribed and w.doc.inlets[1].flow_ml_per_min != 180.0
    w.menu_actions["undo"].trigger()
    assert w.doc.inlets[1].flow_mode == "free" and not t.table.cellWidget(1, FLOW).isEnabled()
    w.menu_actions["undo"].trigger()
    assert w.doc.inlets[1].name == "BA" and t.table.item(1, NAME).text() == "BA"

    # Delete inlet deletes the selected row
    t.table.selectRow(0)
    t.delete_button.click()
    assert [i.name for i in w.doc.inlets] == ["BA"] and t.table.rowCount() == 1


def _far(tissue) -> np.ndarray:
    """A point inside the volume's box but far from any tissue: a corner of the box."""
    lo, _hi = tissue.bounds_mm
    return np.asarray(lo, dtype=float) + 1.0


def test_start_is_refused_naming_the_inlet_far_from_tissue_or_sharing_a_name(demo_window):
    w = demo_window
    panel = w.run_panel
    root = w.doc.root_mm.copy()
    assert panel.start_button.isEnabled()
    w.doc.add_inlet(_far(w.doc.tissue), "BA")
    assert not panel.start_button.isEnabled() and not w.menu_actions["start"].isEnabled()
    why = panel.why_label.text()
    assert "inlet BA cannot be used" in why and "no tissue is within reach" in why, why
    # the line under the views, about the selected (new) inlet, says it too, in red
    assert w.slices.root_line.property("level") == "error"
    assert "Inlet BA cannot be used" in w.slices.root_line.text()
    # the root is selected: its line is green, but Start still names BA
    w.slices.show_inlet(0)
    assert w.slices.root_line.property("level") == "ok"
    assert "inlet BA" in panel.why_label.text() and not panel.start_button.isEnabled()
    w.start_run()
    assert w.controller.state == "idle"

    # moved near the root: no longer refused for its place; two names alike are
    w.doc.move_inlet(1, root + (0.0, -6.0, 0.0))
    w.doc.rename_inlet(1, ROOT_NAME)
    why = panel.why_label.text()
    assert "two inlets share the name 'root'" in why and not panel.start_button.isEnabled()
    w.doc.rename_inlet(1, "BA")
    assert panel.why_label.text() == "" and panel.start_button.isEnabled()
    # one inlet again: the run of before
    w.doc.delete_inlet(1)
    assert panel.start_button.isEnabled() and panel.why_label.text() == ""


def _forest_of_three(w) -> Forest:
    """Three copies of an annealed demo tree, 30 mm apart front to back, one per inlet."""
    ann = Annealer(w.doc.tissue, w.doc.root_mm, quick(steps=10**9, n_end=64), seed=0)
    ann.run(20_000)
    t = ann.best_tree()
    offsets = [np.array([0.0, dy, 0.0]) for dy in (30.0, 0.0, -30.0)]
    trees = [
        VascularTree(t.xyz_mm + off, t.parent, t.radius_mm, t.flow_ml_per_min, name=f"t{k}")
        for k, off in enumerate(offsets)
    ]
    inlets = [Inlet(n, t.xyz_mm[0] + off) for n, off in zip(("ICA-L", "MCA", "BA"), offsets)]
    return Forest(inlets, trees)


def test_a_forest_of_three_trees_is_drawn_in_its_three_inlets_colours(demo_window, qtbot):
    w = demo_window
    forest = _forest_of_three(w)
    w.view3d.set_slices_shown(False)  # their outlines are red, green and blue too
    w.show_tree(forest)
    qtbot.waitUntil(lambda: w.detail_settled, timeout=60_000)
    mesh = w.view3d._tree
    assert set(np.unique(mesh.point_data["inlet"]).astype(int)) == {0, 1, 2}
    assert w.view3d.by_inlet
    assert w.view3d._tree_actor.GetMapper().GetArrayName() == "inlet"
    img = w.view3d.screenshot()
    counts = [int(hue_mask(img, inlet_rgb(k), tol_deg=10).sum()) for k in range(3)]
    assert min(counts) > 150, counts
    # each colour where its tree is: the front tree red (inlet 0), the back one green
    cols = []
    for k in range(3):
        rows, cs = np.nonzero(hue_mask(img, inlet_rgb(k), tol_deg=10))
        cols.append(np.median(rows))
    # the bottom view has anterior up: inlet 0 (front) above inlet 1 above inlet 2
    assert cols[0] < cols[1] < cols[2], cols

    # and on the slices, each tree in its inlet's colour (the vessels near each slice)
    w.slices.opacity_slider.setValue(0)  # no blue white matter under the blue tree
    w.slices.set_cursor_world(forest.inlets[1].xyz_mm)
    view = w.slices.views["sagittal"]
    shown = {tuple(c) for c in view.vessels[2]}
    assert shown == {inlet_rgb(0), inlet_rgb(1), inlet_rgb(2)}

    def _picture(v):
        img = v.grab().toImage().convertToFormat(QImage.Format.Format_RGB888)
        a = np.frombuffer(img.constBits(), np.uint8).reshape(img.height(), img.bytesPerLine())
        return a[:, : 3 * img.width()].reshape(img.height(), img.width(), 3)

    with_tree = [hue_mask(_picture(view), inlet_rgb(k), tol_deg=10).sum() for k in range(3)]
    w.slices.tree_box.setChecked(False)
    assert view.vessels is None
    without = [hue_mask(_picture(view), inlet_rgb(k), tol_deg=10).sum() for k in range(3)]
    assert all(a > b + 20 for a, b in zip(with_tree, without)), (with_tree, without)
    w.slices.tree_box.setChecked(True)

    # Inspect analyses the selected inlet's tree (its morphometry is per tree)
    w.doc.set_inlets(forest.inlets, 2)
    w.analyse_current_tree()
    assert "Inspect: the tree of inlet BA" in w.notifier.texts()
    qtbot.waitUntil(lambda: w.inspect.result is not None and not w.inspect.busy, timeout=60_000)
    assert w.inspect.territory_table.rowCount() == 3

    # a forest of one inlet is coloured as a single tree, by its territories (yellow first);
    # the document's inlets too (their markers would be the other inlets' colours)
    single = Forest.single(forest.trees[0])
    w.doc.set_inlets(single.inlets, 0)
    w.show_tree(single)
    qtbot.waitUntil(lambda: w.detail_settled, timeout=60_000)
    assert not w.view3d.by_inlet
    assert w.view3d._tree_actor.GetMapper().GetArrayName() == "territory"
    img = w.view3d.screenshot()
    assert hue_mask(img, (255, 217, 0)).sum() > 100
    assert hue_mask(img, inlet_rgb(1), tol_deg=10).sum() < 0.05 * counts[1]
    palette = {tuple(int(v) for v in c) for c in np.vstack([UNASSIGNED_RGB, TERRITORY_RGB])}
    assert {tuple(c) for c in view.vessels[2]} <= palette  # the slices say it alike


def test_the_anneal_worker_yields_a_forest_for_several_inlets_and_a_tree_for_one(demo_window):
    w = demo_window
    root = w.doc.root_mm
    inlets = (Inlet("ICA-L", root), Inlet("BA", root + (0.0, -20.0, 0.0)))
    params = quick(steps=10**9, n_end=64)
    two = Annealer(w.doc.tissue, None, params, seed=0, inlets=inlets)
    two.run(2_000)
    forest = best_of(two)
    assert isinstance(forest, Forest) and forest.names == ("ICA-L", "BA")
    assert forest.n_terminals_total == 64
    one = Annealer(w.doc.tissue, root, params, seed=0)
    assert isinstance(best_of(one), VascularTree)  # coloured by its territories, as before


def test_a_session_round_trips_the_inlets(demo_window, make_window, tmp_path):
    w = demo_window
    root = w.doc.root_mm.copy()
    w.doc.rename_inlet(0, "ICA-L")
    w.doc.add_inlet(root + (5.0, -25.0, 2.0), "BA")
    w.doc.set_inlet_flow(1, "prescribed", 150.0)
    w.doc.add_inlet(root + (3.0, 10.0, 6.0), "ACA")
    w.slices.show_inlet(1)
    w.slices.tree_box.setChecked(False)
    path = tmp_path / "s.savo.json"
    assert w.inputs.save_session(path)
    saved = json.loads(path.read_text())
    assert [d["name"] for d in saved["inlets"]] == ["ICA-L", "BA", "ACA"]
    w2 = make_window()
    assert w2.inputs.open_session(path), w2.notifier.texts()
    assert w2.doc.inlets == w.doc.inlets and w2.doc.selected == 1
    assert w2.doc.inlets[1].flow_ml_per_min == 150.0
    assert [w2.inlet_table.table.item(k, NAME).text() for k in range(3)] == ["ICA-L", "BA", "ACA"]
    assert [m.name for m in w2.slices.views["axial"].inlets] == ["ICA-L", "BA", "ACA"]
    assert not w2.slices.tree_box.isChecked()
    # a session written before inlets (a root alone) opens with one inlet "root" there
    del saved["inlets"], saved["selected_inlet"]
    saved["root_mm"] = [-20.0, 4.0, -18.0]
    old = tmp_path / "old.savo.json"
    old.write_text(json.dumps(saved))
    assert w2.inputs.open_session(old), w2.notifier.texts()
    assert w2.doc.inlets == (Inlet(ROOT_NAME, (-20.0, 4.0, -18.0)),)


def test_a_new_run_is_made_with_the_inlets_and_reopened_with_them(demo_window, tmp_path):
    w = demo_window
    root = w.doc.root_mm.copy()
    # one inlet "root": the run of before (params.toml's [run] root_mm is that inlet)
    ann, rd = runs.NewRun(tmp_path / "r1", w.doc.tissue, w.doc.inlets, quick(), 0)()
    assert rd.inlets == w.doc.inlets and ann.inlets == w.doc.inlets
    np.testing.assert_allclose(rd.root_mm, root)
    # three, one prescribed: all of them in the run directory and the annealer
    w.doc.rename_inlet(0, "ICA-L")
    w.doc.add_inlet(root + (0.0, -20.0, 0.0), "BA")
    w.doc.set_inlet_flow(1, "prescribed", 150.0)
    w.doc.add_inlet(root + (0.0, 20.0, 5.0), "ACA")
    out = tmp_path / "r3"
    ann, rd = runs.NewRun(out, w.doc.tissue, w.doc.inlets, quick(n_end=64), 0)()
    assert rd.inlets == w.doc.inlets and ann.inlets == w.doc.inlets
    ann.run(5_000)
    rd.finish(ann)
    forest = best_of(ann)
    assert isinstance(forest, Forest) and forest.names == ("ICA-L", "BA", "ACA")
    # reopened: the same inlets in the document and the table, its forest drawn by inlet
    w2 = w
    assert w2.inputs.open_run_dir(out), w2.notifier.texts()
    assert w2.doc.inlets == rd.inlets and w2.doc.selected == 0
    assert w2.inlet_table.table.item(1, NAME).text() == "BA"
    assert isinstance(w2.tree, Forest) and w2.tree.names == ("ICA-L", "BA", "ACA")
    # stopped with these inlets: Start resumes it; an inlet moved, and it is a new run
    assert w2.resumable()
    w2.doc.move_inlet(2, root + (0.0, 22.0, 5.0))
    assert not w2.resumable()
    w2.menu_actions["undo"].trigger()
    assert w2.resumable()


def test_the_inlets_of_a_run_under_way_cannot_change(demo_window, qtbot):
    w = demo_window
    view = w.slices.views["axial"]
    w.slices.set_cursor_world(w.doc.root_mm)
    w.form.set_params(quick(steps=10**9, n_end=64))
    before = w.doc.inlets
    w.start_run()
    qtbot.waitUntil(lambda: w.controller.state == "running", timeout=60_000)
    t = w.inlet_table
    # locked, but in colour: the swatches are the key to the trees while the run is drawn
    assert t.isEnabled() and t.table.editTriggers() == t.table.EditTrigger.NoEditTriggers
    assert not t.add_button.isEnabled() and not t.delete_button.isEnabled()
    assert not t.table.cellWidget(0, 3).isEnabled()
    p, _at = _on_slice(w, "axial", 30, 20)
    _click(qtbot, view, p)
    assert w.doc.inlets == before  # the click moved the crosshair only
    np.testing.assert_allclose(
        w.slices.cursor_world_mm,
        w.slices.grid.voxel_to_world_mm(view.widget_to_voxel(QPointF(p))),
        atol=1e-6,
    )
    assert "inlets of the run under way cannot change" in w.notifier.texts()
    view.setFocus()
    qtbot.keyClick(view, Qt.Key.Key_A)
    assert not w.slices.adding
    qtbot.keyClick(view, Qt.Key.Key_Delete)
    assert w.doc.inlets == before
    w.controller.stop()
    qtbot.waitUntil(lambda: w.controller.state == "stopped", timeout=60_000)
    assert t.add_button.isEnabled() and t.table.cellWidget(0, 3).isEnabled()
    assert t.table.editTriggers() != t.table.EditTrigger.NoEditTriggers
    _click(qtbot, view, p)
    assert w.doc.inlets != before  # stopped: the click moves the root again
