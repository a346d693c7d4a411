"""The 3-D view on its own: updates are in place (same polydata, same actors, no growth),
colour modes recolour without new geometry, and the slice views zoom and pan."""

from __future__ import annotations

import time

import numpy as np
from gui_helpers import BusyHelper, hue_mask, quick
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


def test_colour_modes_switch_the_colour_array_not_the_geometry(demo_window, qtbot):
    w = demo_window
    ann = Annealer(w.doc.tissue, w.doc.root_mm, quick(steps=10**9), seed=0)
    ann.run(50_000)
    w.show_tree(ann.best_tree())
    qtbot.waitUntil(lambda: w.detail_settled, timeout=30_000)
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


def test_an_expose_queues_one_render_instead_of_rendering_in_the_paint_event(demo_window, qtbot):
    """The native window's paint events (exposes, relayouts) join the queued render: none
    renders on the spot, several in one pass render once."""
    v = demo_window.view3d
    qtbot.waitUntil(lambda: not v._render_queued, timeout=10_000)
    n = v.n_renders
    for _ in range(3):
        v.plotter.paintEvent(None)
    assert v.n_renders == n  # nothing drawn inside the paint events
    qtbot.waitUntil(lambda: v.n_renders > n, timeout=10_000)
    qtbot.wait(100)
    assert v.n_renders == n + 1


def test_a_render_waits_for_the_plot_thread_without_holding_the_event_loop(
    demo_window, qtbot, monkeypatch
):
    """While a helper is inside a unit of work the render waits (the event loop runs: a timer
    keeps ticking), then draws as soon as the helper is done, and calls its on_drawn."""
    from PySide6.QtCore import QTimer

    from savo_gui.gui import view3d

    monkeypatch.setattr(view3d, "GATE_WAIT_MS", 30_000.0)  # a slow machine must not time out
    v = demo_window.view3d
    gate = v.gate
    assert gate is demo_window.render_gate
    qtbot.waitUntil(lambda: not v._render_queued, timeout=10_000)
    helper = BusyHelper(gate).start()
    ticks = []
    timer = QTimer()
    timer.timeout.connect(lambda: ticks.append(1))
    timer.start(5)
    drawn = []
    n = v.n_renders
    v.set_tree_mesh(_small_tree_mesh(demo_window), on_drawn=lambda: drawn.append(v.n_renders))
    qtbot.wait(300)  # the helper is still drawing: the render waits
    assert v.n_renders == n and not drawn and gate.held
    assert len(ticks) >= 10  # the event loop went on meanwhile
    helper.finish()
    qtbot.waitUntil(lambda: bool(drawn), timeout=10_000)
    timer.stop()
    assert drawn == [n + 1] and not gate.held


def test_a_helper_that_never_finishes_delays_a_render_only_gate_wait_ms(demo_window, qtbot):
    from savo_gui.gui import view3d

    v = demo_window.view3d
    qtbot.waitUntil(lambda: not v._render_queued, timeout=10_000)
    helper = BusyHelper(v.gate).start()
    try:
        n = v.n_renders
        t0 = time.perf_counter()
        v.request_render()
        qtbot.waitUntil(lambda: v.n_renders > n, timeout=10_000)
        assert 1e3 * (time.perf_counter() - t0) >= 0.8 * view3d.GATE_WAIT_MS
    finally:
        helper.finish()


def _small_tree_mesh(win):
    from savo_gui.gui.tree_geometry import three_vessel_tree, tree_mesh

    tree = three_vessel_tree(win.doc.root_mm)
    return tree_mesh(tree, territory=tree.territory)


_SURVIVES_X = r"""
import os, subprocess, sys, time
xvfb = subprocess.Popen(["Xvfb", sys.argv[1], "-screen", "0", "640x480x24"],
                        stderr=subprocess.DEVNULL)
time.sleep(1.0)
os.environ["DISPLAY"] = sys.argv[1]
os.environ["QT_QPA_PLATFORM"] = "xcb"
from PySide6.QtWidgets import QApplication
app = QApplication([])
import pyvista as pv
from savo_gui.gui.vtk_widget import NativeInteractor
w = NativeInteractor(None)
w.resize(200, 200)
w.show()
for _ in range(5):
    app.processEvents()
    time.sleep(0.02)
w.add_mesh(pv.Sphere())
w.render()
w.close()
app.processEvents()
xvfb.terminate()
xvfb.wait()
time.sleep(0.5)  # an X connection left open would end the process here (exit 1)
print("survived", flush=True)
"""


def test_closing_the_native_view_releases_its_x_connection(tmp_path):
    """VTK opens an X connection per render window; left open, the process dies when the X
    server goes first (as pytest-xvfb's does at the end of a test run)."""
    import os
    import random
    import shutil
    import subprocess
    import sys

    import pytest

    if shutil.which("Xvfb") is None:
        pytest.skip("needs Xvfb")
    script = tmp_path / "survives.py"
    script.write_text(_SURVIVES_X)
    free = [n for n in range(200, 900) if not os.path.exists(f"/tmp/.X{n}-lock")]
    display = f":{random.choice(free)}"
    r = subprocess.run(
        [sys.executable, str(script), display], capture_output=True, text=True, timeout=120
    )
    assert r.returncode == 0 and "survived" in r.stdout, r.stderr[-2000:]


def test_a_window_picture_includes_the_3d_view(demo_window, qtbot):
    """``grab_window`` (the docs' screenshots) shows what the native 3-D window shows: the
    tree's territory colours where the view is, as its own screenshot has them."""
    from PySide6.QtCore import QPoint
    from PySide6.QtGui import QImage

    from savo_gui.gui.view3d import TERRITORY_RGB

    w = demo_window
    mesh = _small_tree_mesh(w)
    mesh.points = (mesh.points - w.doc.root_mm) * 6 + w.doc.root_mm  # a big tree on screen
    w.view3d.set_tree_mesh(mesh)
    w.view3d.plotter.reset_camera(render=False)
    shot = w.view3d.screenshot()
    assert hue_mask(shot, TERRITORY_RGB[0]).sum() > 200
    q = w.grab_window().toImage().convertToFormat(QImage.Format.Format_RGB888)
    full = np.frombuffer(q.constBits(), np.uint8).reshape(q.height(), q.bytesPerLine())
    full = full[:, : 3 * q.width()].reshape(q.height(), q.width(), 3)
    p = w.view3d.plotter.interactor
    o = p.mapTo(w, QPoint(0, 0))
    r = full.shape[0] / w.height()  # device pixels per logical pixel
    x0, y0 = int(o.x() * r), int(o.y() * r)
    part = full[y0 : y0 + shot.shape[0], x0 : x0 + shot.shape[1]]
    assert part.shape == shot.shape
    assert (
        abs(
            int(hue_mask(part, TERRITORY_RGB[0]).sum())
            - int(hue_mask(shot, TERRITORY_RGB[0]).sum())
        )
        < 50
    )


def test_the_3d_view_turns_with_a_mouse_drag_and_ignores_vtk_hotkeys(demo_window, qtbot):
    """The native view is interactive as pyvistaqt's was: a left drag orbits the camera; VTK's
    one-letter keys (q, e: quit; w: wireframe) neither close anything nor change the tree."""
    from PySide6.QtCore import QPoint

    w = demo_window
    p = w.view3d.plotter.interactor
    w.view3d.set_tree_mesh(_small_tree_mesh(w))
    w.view3d._render_now()
    before = np.array(w.view3d.plotter.camera.position)
    c = QPoint(p.width() // 2, p.height() // 2)
    qtbot.mousePress(p, Qt.MouseButton.LeftButton, pos=c)
    for dx in range(10, 130, 20):
        qtbot.mouseMove(p, c + QPoint(dx, dx // 3))
        qtbot.wait(10)
    qtbot.mouseRelease(p, Qt.MouseButton.LeftButton, pos=c + QPoint(130, 43))
    after = np.array(w.view3d.plotter.camera.position)
    assert np.linalg.norm(after - before) > 1.0
    rep = w.view3d._tree_actor.GetProperty().GetRepresentation()
    for key in "qew":
        qtbot.keyClick(p, key)
    qtbot.wait(50)
    assert w.isVisible() and not w.view3d._closed
    assert w.view3d._tree_actor.GetProperty().GetRepresentation() == rep
