"""A quick-preview anneal of the demo, live: Start / Pause / Resume / Stop take effect
promptly, the 3-D view shows the tree in its territory colours where the tree is, the run
directory is written and reopening it resumes where it stopped; closing mid-run asks."""

from __future__ import annotations

import json
import time

import numpy as np
import tomllib
from gui_helpers import hue_mask, quick

from savo_gui.gui.view3d import TERRITORY_RGB

LONG = 120_000  # ms: generous, the machine is shared


def _start(w, qtbot, params):
    w.form.set_params(params)
    assert w.form.valid
    w.run_panel.start_button.click()
    qtbot.waitUntil(lambda: w.controller.state == "running", timeout=LONG)
    qtbot.waitUntil(lambda: w.controller.last_report is not None, timeout=LONG)


def _step(w) -> int:
    return w.controller.last_report.step


def test_quick_preview_anneal_shows_the_tree_in_territory_colours(demo_window, qtbot):
    w = demo_window
    _start(w, qtbot, quick(steps=400_000))
    qtbot.waitUntil(lambda: w.view3d.n_updates >= 2, timeout=LONG)
    qtbot.waitUntil(lambda: w.controller.state == "finished", timeout=LONG)
    run = w.doc.run_dir
    params = tomllib.loads((run / "params.toml").read_text())
    assert params["params"] == w.form.params().to_dict()
    np.testing.assert_allclose(params["run"]["root_mm"], w.doc.root_mm)
    assert json.loads((run / "status.json").read_text())["state"] == "finished"
    assert len(w.plots.steps) >= 3 and w.plots.steps[-1] == 400_000
    assert "Finished" in w.notifier.texts("status")
    # the live plots' summary shows the saved tree's numbers; the x axes end at the last step
    cost = json.loads((run / "cost.json").read_text())
    assert w.plots.summary.heading.text().startswith("Final tree")
    unsupplied = w.plots.summary.values["uncovered"].text().replace("\u00a0", " ")
    assert unsupplied.startswith(f"{cost['uncovered_voxels']:,} voxels (")
    assert w.plots.wait_drawn()
    assert all(p.ax.get_xlim() == (0.0, 400_000) for p in w.plots.canvases)
    # the picture, from the side (the paper's territories: front, side, rear): every
    # territory's colour is there, on that territory's vessels, and centred where they are
    w.draw_every_vessel()  # whatever the machine's load makes the still view's budget allow
    qtbot.waitUntil(lambda: w.detail_settled and w._shown_level is None, timeout=LONG)
    w.view3d.view_side()
    img = w.view3d.screenshot()
    terr, tree = w.tree_values["territory"], w.tree
    kids = np.flatnonzero(tree.parent >= 0)
    # five points along every segment
    f = np.linspace(0.0, 1.0, 5)[:, None, None]
    along = tree.xyz_mm[tree.parent[kids]][None] * (1 - f) + tree.xyz_mm[kids][None] * f
    px = np.array([w.view3d.world_to_pixel(p) for p in along.reshape(-1, 3)]).reshape(
        5, len(kids), 2
    )
    centre = {}
    for t, rgb in enumerate(TERRITORY_RGB, start=1):
        mask = hue_mask(img, rgb)
        assert mask.sum() > 100, f"territory {t} colour {rgb} is not in the picture"
        mine = px[:, terr[kids] == t].reshape(-1, 2)
        hits = [
            mask[max(r - 2, 0) : r + 3, max(c - 2, 0) : c + 3].any()
            for c, r in np.round(mine).astype(int)
            if 0 <= r < img.shape[0] and 0 <= c < img.shape[1]
        ]
        assert np.mean(hits) > 0.5, f"territory {t}: its colour is on {np.mean(hits):.0%}"
        ys, xs = np.nonzero(mask)
        centre[t] = (np.array([xs.mean(), ys.mean()]), mine.mean(axis=0))
    for t, (seen, _drawn) in centre.items():
        dists = {u: np.hypot(*(seen - d)) for u, (_s, d) in centre.items()}
        assert min(dists, key=dists.get) == t, (t, dists)


def test_pause_resume_and_stop_take_effect_promptly(demo_window, qtbot):
    w = demo_window
    _start(w, qtbot, quick(steps=10**9))
    qtbot.waitUntil(lambda: _step(w) > 50_000, timeout=LONG)
    t0 = time.perf_counter()
    w.run_panel.pause_button.click()
    qtbot.waitUntil(lambda: w.controller.state == "paused", timeout=LONG)
    assert time.perf_counter() - t0 < 3.0
    assert w.run_panel.resume_button.isEnabled() and not w.run_panel.pause_button.isEnabled()
    paused_at = _step(w)
    qtbot.wait(600)
    assert _step(w) == paused_at
    w.run_panel.resume_button.click()
    qtbot.waitUntil(lambda: _step(w) > paused_at, timeout=LONG)
    t0 = time.perf_counter()
    w.run_panel.stop_button.click()
    qtbot.waitUntil(lambda: w.controller.state == "stopped", timeout=LONG)
    assert time.perf_counter() - t0 < 10.0
    status = json.loads((w.doc.run_dir / "status.json").read_text())
    assert status["state"] == "stopped" and status["step"] == _step(w)
    assert (w.doc.run_dir / "checkpoint.npz").is_file()
    assert (w.doc.run_dir / "tree.csv").is_file()
    assert w.run_panel.start_button.text() == "Resume run"


def test_reopening_a_stopped_run_resumes_where_it_stopped(demo_window, make_window, qtbot):
    w = demo_window
    _start(w, qtbot, quick(steps=10**9))
    qtbot.waitUntil(lambda: _step(w) > 30_000, timeout=LONG)
    w.controller.stop()
    qtbot.waitUntil(lambda: w.controller.state == "stopped", timeout=LONG)
    stopped_at, run = _step(w), w.doc.run_dir
    w2 = make_window()
    assert w2.inputs.open_run_dir(run), w2.notifier.texts()
    assert w2.tree is not None
    # its mesh is built off the GUI thread and refined one level at a time
    qtbot.waitUntil(lambda: w2.detail_settled and w2.view3d.n_updates >= 1, timeout=LONG)
    assert w2.resumable() and w2.run_panel.start_button.text() == "Resume run"
    w2.run_panel.start_button.click()
    qtbot.waitUntil(lambda: w2.controller.last_report is not None, timeout=LONG)
    first = w2.controller.last_report
    assert stopped_at < first.step <= stopped_at + 10 * max(first.step - stopped_at, 1)
    assert w2.doc.run_dir == run
    w2.controller.stop()
    qtbot.waitUntil(lambda: w2.controller.state == "stopped", timeout=LONG)


def test_closing_mid_run_asks_and_stops_with_a_checkpoint(demo_window, qtbot):
    w = demo_window
    _start(w, qtbot, quick(steps=10**9))
    w.notifier.answers = [False]
    assert not w.close()
    assert w.isVisible() and w.controller.active
    assert "Quit while annealing?" in w.notifier.texts("question")
    w.notifier.answers = [True]
    assert w.close()
    assert w.controller.state == "stopped"
    assert json.loads((w.doc.run_dir / "status.json").read_text())["state"] == "stopped"


def test_the_anneal_thread_runs_nicer_than_the_gui_thread():
    """The worker lowers its own priority (so the GUI thread and the rasteriser win the
    cores), absolutely: a pool thread reused for a second run is not made nicer again."""
    import os
    import threading

    from savo_gui.gui.threads import lower_thread_priority

    got = []

    def body():
        for _ in range(2):
            ok = lower_thread_priority(7)
            got.append((ok, os.getpriority(os.PRIO_PROCESS, threading.get_native_id())))

    main = os.getpriority(os.PRIO_PROCESS, os.getpid())
    t = threading.Thread(target=body)
    t.start()
    t.join()
    assert got == [(True, min(19, main + 7))] * 2
    assert os.getpriority(os.PRIO_PROCESS, os.getpid()) == main
    assert lower_thread_priority(0) is False


def test_the_anneal_runs_in_a_thread_pool_of_its_own(demo_window, qtbot):
    """The worker lowers its thread's priority for good (an unprivileged process cannot raise
    it back), so it runs in the controller's pool, never in the one file loads use."""
    w = demo_window
    _start(w, qtbot, quick(steps=10**9))
    assert w.controller.pool.activeThreadCount() == 1
    w.run_panel.stop_button.click()
    qtbot.waitUntil(lambda: w.controller.state == "stopped", timeout=LONG)
