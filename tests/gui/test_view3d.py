"""The 3-D view on its own: updates are in place (same polydata, same actors, no growth),
colour modes recolour without new geometry, and the slice views zoom and pan."""

from __future__ import annotations

import numpy as np
from gui_helpers import hue_mask, quick
from PySide6.QtCore import QPoint, Qt

from savo_gui.core.annealer import Annealer
from savo_gui.gui.tree_colours import MeshRecipe


def test_tree_updates_are_in_place_and_nothing_accumulates(demo_window):
    w = demo_window
    ann = Annealer(w.doc.tissue, w.doc.root_mm, quick(steps=10**9), seed=0)
    recipe = MeshRecipe()
    ann.run(20_000)
    w.view3d.set_tree_mesh(recipe(ann.best_tree(), live=True)[0])
    w.view3d._render_now()
    ren = w.view3d.plotter.renderer
    actors = set(ren.actors)
    tree_obj = w.view3d._tree
    mapper_input = w.view3d._tree_actor.GetMapper().GetInputDataObject(0, 0)
    assert mapper_input is tree_obj
    n_arrays = tree_obj.point_data.GetNumberOfArrays()
    for _ in range(15):
        ann.run(5_000)
        mesh, _ = recipe(ann.best_tree(), live=True)
        w.view3d.set_tree_mesh(mesh)
        w.view3d._render_now()
        assert w.view3d._tree is tree_obj
        assert w.view3d._tree_actor.GetMapper().GetInputDataObject(0, 0) is tree_obj
        assert tree_obj.n_cells == mesh.n_cells
    assert set(ren.actors) == actors
    assert tree_obj.point_data.GetNumberOfArrays() == n_arrays
    assert w.view3d.n_updates >= 16


def test_colour_modes_switch_the_colour_array_not_the_geometry(demo_window):
    w = demo_window
    ann = Annealer(w.doc.tissue, w.doc.root_mm, quick(steps=10**9), seed=0)
    ann.run(50_000)
    w.show_tree(ann.best_tree())
    w.view3d.view_side()
    cells = w.view3d._tree.n_cells
    yellow = hue_mask(w.view3d.screenshot(), (255, 217, 0)).sum()
    assert yellow > 100
    w.view3d.set_colour_mode("radius")
    assert w.view3d._tree_actor.GetMapper().GetArrayName() == "log_radius"
    img = w.view3d.screenshot()
    assert hue_mask(img, (255, 217, 0)).sum() < 0.2 * yellow  # territory yellow gone
    w.view3d.set_colour_mode("order")
    assert w.view3d._tree_actor.GetMapper().GetArrayName() == "order"
    assert w.view3d._tree.n_cells == cells


def test_slice_views_zoom_about_the_pointer_and_pan(demo_window, qtbot):
    w = demo_window
    view = w.slices.views["coronal"]
    p = view.rect().center() + QPoint(20, -30)
    under = view.widget_to_voxel(p.toPointF())
    view.zoom_by(2.0, p.toPointF())
    assert view.zoom == 2.0
    np.testing.assert_allclose(view.widget_to_voxel(p.toPointF()), under, atol=1e-9)
    before = view.widget_to_voxel(p.toPointF())
    qtbot.mousePress(view, Qt.MouseButton.MiddleButton, pos=p)
    qtbot.mouseMove(view, pos=p + QPoint(25, 0))
    qtbot.mouseRelease(view, Qt.MouseButton.MiddleButton, pos=p + QPoint(25, 0))
    moved = view.widget_to_voxel(p.toPointF())
    assert not np.allclose(moved, before)
    view.setFocus()
    qtbot.keyClick(view, Qt.Key.Key_0)
    assert view.zoom == 1.0 and view.pan.x() == 0.0


def test_the_live_detail_does_not_go_back_to_a_level_seen_over_budget():
    from savo_gui.gui.view3d import next_live_level

    mem: dict = {}
    # level 3 drew in 40 ms against a 15 ms budget: one level coarser
    assert next_live_level(3, 40.0, 15.0, 8, mem) == 4
    # level 4 is cheap (2 ms < budget / 4) but level 3 was over budget: stay
    assert next_live_level(4, 2.0, 15.0, 8, mem) == 4
    # once the caller forgets (the tree changed), it tries finer again
    mem.clear()
    assert next_live_level(4, 2.0, 15.0, 8, mem) == 3
    # without memory: the plain rule, and never past the coarsest level
    assert next_live_level(4, 2.0, 15.0, 8) == 3
    assert next_live_level(8, 99.0, 15.0, 8) == 8


def test_opening_a_tissue_warms_the_tree_shaders_and_leaves_no_tree(demo_window, qtbot):
    v = demo_window.view3d
    qtbot.wait(50)  # the warm-up runs once the event loop is free
    assert v._tree_actor is None and v._mirror_tree_actor is None
    assert v.n_updates == 0
    assert v._tree.n_points == 0
