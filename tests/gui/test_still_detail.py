"""A tree that stays on screen is refined within a render budget, its meshes built off the GUI
thread; every vessel as a tube is drawn when cheap, or when asked for (View > Draw every
vessel). And the mesh thread builds only the newest request."""

from __future__ import annotations

import threading
import time

import numpy as np
from gui_helpers import quick

from savo_gui.core.annealer import Annealer
from savo_gui.gui import main_window as mw
from savo_gui.gui.mesh_builder import MeshBuilder, MeshRequest
from savo_gui.gui.threads import RenderGate
from savo_gui.gui.tree_geometry import max_live_level, tree_fill_mm2


def _tree(w, steps=50_000):
    ann = Annealer(w.doc.tissue, w.doc.root_mm, quick(steps=10**9), seed=0)
    ann.run(steps)
    return ann.best_tree()


def test_a_cheap_tree_is_refined_to_every_vessel_as_a_tube(demo_window, qtbot, monkeypatch):
    w = demo_window
    # within any budget a loaded test machine leaves (the budget's own test is below)
    monkeypatch.setattr(mw, "STILL_BUDGET_MS", 1e6)
    tree = _tree(w)
    w.show_tree(tree)
    qtbot.waitUntil(lambda: w.detail_settled, timeout=30_000)
    assert w._shown_level is None  # every vessel as a tube
    assert w.detail_note == ""
    # the mesh shown is the full one: a tube (8 sides) per segment
    full = w.recipe.build(tree, None)[0]
    assert w.view3d._tree.n_cells == full.n_cells
    assert w.tree_values["fill_mm2"] == tree_fill_mm2(tree, w.recipe.radius_scale)


def test_refinement_stops_where_the_next_render_would_exceed_the_budget(
    demo_window, qtbot, monkeypatch
):
    w = demo_window
    # a budget no render fits: nothing finer than the first (coarsest) level may be drawn
    monkeypatch.setattr(mw, "STILL_BUDGET_MS", -1.0)
    tree = _tree(w)
    w.show_tree(tree)
    qtbot.waitUntil(lambda: w.detail_settled and w.detail_note != "", timeout=30_000)
    coarsest = max_live_level(256)
    assert w._shown_level == coarsest
    assert "View > Draw every vessel" in w.detail_note
    assert "View > Draw every vessel" in w.view3d.detail_label.text()
    # asked for, every vessel is drawn whatever it costs
    w.menu_actions["draw_every_vessel"].trigger()
    qtbot.waitUntil(lambda: w.detail_settled and w._shown_level is None, timeout=30_000)
    assert w.view3d._tree.n_cells == w.recipe.build(tree, None)[0].n_cells


def test_the_prediction_scales_the_last_render_by_the_area_drawn(demo_window):
    w = demo_window
    w.view3d.base_render_ms = 10.0
    w.view3d.last_render_ms = 30.0  # 20 ms of it the tree's
    w.view3d._tree.shallow_copy(w.recipe.build(_tree(w, 5_000), 3)[0])
    w._shown_fill = 100.0
    assert np.isclose(w._predicted_ms(250.0), 10.0 + 20.0 * 2.5)


class _SlowRecipe:
    def __init__(self):
        self.built: list = []
        self.threads: set = set()

    def build(self, tree, level):
        self.threads.add(threading.get_ident())
        time.sleep(0.05)
        self.built.append(tree)
        return f"mesh of {tree}", {"fill_mm2": 1.0}


def test_the_mesh_thread_builds_only_the_newest_request_off_the_gui_thread(qtbot):
    recipe = _SlowRecipe()
    builder = MeshBuilder(recipe, gate=RenderGate())
    got = []
    builder.built.connect(lambda req: got.append(req.mesh))
    try:
        for i in range(6):  # submitted faster than built: the middle ones are dropped
            builder.submit(MeshRequest(i, 0))
        qtbot.waitUntil(lambda: builder.idle and got and got[-1] == "mesh of 5", timeout=5000)
        assert recipe.built[-1] == 5 and len(recipe.built) < 6
        assert threading.get_ident() not in recipe.threads
    finally:
        builder.stop()


def test_no_mesh_is_built_during_a_render(qtbot):
    gate = RenderGate()
    recipe = _SlowRecipe()
    builder = MeshBuilder(recipe, gate=gate)
    try:
        gate.hold()
        builder.submit(MeshRequest("a", 0))
        time.sleep(0.2)
        assert recipe.built == []  # waits while the gate is held (at most its timeout)
        gate.release()
        qtbot.waitUntil(lambda: recipe.built == ["a"], timeout=5000)
    finally:
        builder.stop()
