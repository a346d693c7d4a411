"""Run > What if an inlet is blocked...: the dialog lists the run's inlets (and refuses a run
of one), the occluded run anneals as any run without stalling the window, and the before/after
view shows both territories with a table whose ml add up to the tissue that changed supplier."""

from __future__ import annotations

import os
import shutil
import threading

import numpy as np
import pytest
from gui_helpers import quick
from PySide6.QtCore import QElapsedTimer, QTimer

from savo_gui.core.tissue import Tissue
from savo_gui.gui import occlusion_actions
from savo_gui.gui.occlusion_dialog import OcclusionDialog
from savo_gui.gui.occlusion_view import TABLE_HEADERS, slice_rgb
from savo_gui.io.rundir import RunDirectory, execute
from savo_gui.model.forest import Inlet, inlet_colour

NAMES = ("ICA-L", "ICA-R", "BA")


def _rgb(k: int) -> np.ndarray:
    return np.array([round(255 * c) for c in inlet_colour(k)], np.uint8)


@pytest.fixture(scope="session")
def forest_run(tmp_path_factory):
    """A finished run of three inlets on a small synthetic brain (a 56 x 40 x 28 mm slab of
    grey matter around white), 64 terminals: made once, copied by each test."""
    labels = np.ones((28, 20, 14), np.uint8)
    labels[6:22, 5:15, 4:10] = 2
    affine = np.diag([2.0, 2.0, 2.0, 1.0])
    affine[:3, 3] = (-28.0, -20.0, -14.0)
    tissue = Tissue(labels, affine, name="three-inlet slab")
    inlets = (
        Inlet(NAMES[0], (-16.0, 10.0, 0.0)),
        Inlet(NAMES[1], (16.0, 10.0, 0.0)),
        Inlet(NAMES[2], (0.0, -12.0, 0.0)),
    )
    out = tmp_path_factory.mktemp("forest") / "slab-run"
    rd = RunDirectory.create(out, tissue, None, quick(steps=40_000, n_end=64), 2, inlets=inlets)
    result = execute(rd)
    assert result["state"] == "finished", result
    return out


@pytest.fixture
def runs_copy(forest_run, tmp_path):
    """The forest run copied into the window's runs folder (conftest's settings)."""
    dest = tmp_path / "runs" / forest_run.name
    shutil.copytree(forest_run, dest)
    return dest


def _scan(w, qtbot, *paths):
    """Read the runs list again, until it lists ``paths``."""
    want = {p.resolve() for p in paths}
    w.runs_panel.refresh()
    qtbot.waitUntil(lambda: want <= {r.path.resolve() for r in w.runs_panel.runs}, timeout=20_000)


def test_the_dialog_lists_the_runs_inlets_with_their_flows_and_checks_the_choices(
    window, runs_copy, tmp_path
):
    d = OcclusionDialog(runs_copy, rate=(50_000.0, 64), parent=window)
    try:
        assert d.refusal == ""
        names = [d.inlet_combo.itemData(i) for i in range(d.inlet_combo.count())]
        assert names == list(NAMES)
        flows = {c.name: c.flow_ml_per_min for c in d.choices}
        assert all(f is not None and f > 0 for f in flows.values()), flows
        assert f"{flows['ICA-L']:.0f} ml/min" in d.inlet_combo.itemText(0)
        assert d.start_button.isEnabled(), d.problem()
        assert d.out_edit.text() == str(runs_copy.with_name(f"{runs_copy.name}-without-ICA-L"))
        assert d.steps_spin.value() == 40_000
        assert "About" in d.estimate_label.text()

        # another inlet: the suggested folder follows
        d.inlet_combo.setCurrentIndex(2)
        assert d.out_edit.text().endswith("-without-BA")
        req = d.request()
        assert (req.inlet, req.flow_ml_per_min, req.steps) == ("BA", None, 40_000)

        # a reduced flow must be below the inlet's flow now
        d.reduced_radio.setChecked(True)
        assert d.flow_spin.isEnabled()
        d.flow_spin.setValue(flows["BA"] + 10)
        assert not d.start_button.isEnabled()
        assert "carries" in d.error_label.text() and "less than that" in d.error_label.text()
        d.flow_spin.setValue(flows["BA"] / 2)
        assert d.start_button.isEnabled(), d.problem()
        assert "-BA-at-" in d.out_edit.text()

        # a folder that cannot be written, and one that holds something else
        locked = tmp_path / "locked"
        locked.mkdir()
        os.chmod(locked, 0o500)
        try:
            d.out_edit.setText(str(locked / "new-run"))
            d.out_edit.textEdited.emit(d.out_edit.text())
            if os.geteuid() != 0:
                assert "cannot be written" in d.error_label.text()
                assert not d.start_button.isEnabled() and d.request() is None
        finally:
            os.chmod(locked, 0o700)
        (tmp_path / "busy").mkdir()
        (tmp_path / "busy" / "notes.txt").write_text("mine")
        d.out_edit.setText(str(tmp_path / "busy"))
        d.out_edit.textEdited.emit(d.out_edit.text())
        assert "not empty" in d.error_label.text()
    finally:
        d.close()


def test_an_inlet_whose_every_neighbour_is_prescribed_is_refused(window, runs_copy, tmp_path):
    rd = RunDirectory.open(runs_copy)
    inlets = [rd.inlets[0], *(Inlet(i.name, i.xyz_mm, "prescribed", 10.0) for i in rd.inlets[1:])]
    out = tmp_path / "prescribed"
    made = RunDirectory.create(out, rd.tissue, None, rd.params, 1, inlets=inlets)
    made.write_status("stopped", 0, "")
    d = OcclusionDialog(out, parent=window)
    try:
        assert d.refusal == ""
        assert d.choice().name == "ICA-L"
        assert "prescribed" in d.error_label.text() and "ICA-L" in d.error_label.text()
        assert not d.start_button.isEnabled()
        d.inlet_combo.setCurrentIndex(1)  # ICA-R: ICA-L is free and can take its tissue
        assert "prescribed" not in d.error_label.text()
    finally:
        d.close()


def test_a_run_of_one_inlet_is_refused_in_the_dialog_and_the_menu(window, finished_run, qtbot):
    d = OcclusionDialog(finished_run, parent=window)
    try:
        assert "one inlet" in d.refusal and "two or more inlets" in d.refusal
        assert d.error_label.text() == d.refusal
        assert not d.start_button.isEnabled() and d.request() is None
        assert d.inlet_combo.count() == 0
    finally:
        d.close()
    w = window
    w.run_panel.folder_edit.setText(str(finished_run.parent))
    _scan(w, qtbot, finished_run)
    w.runs_panel.select([finished_run])
    act = w.menu_actions["occlude"]
    assert w.menu_words["occlude"] == "Run > What if an inlet is blocked"
    assert not act.isEnabled()
    assert "one inlet" in act.toolTip()


def test_blocking_an_inlet_from_the_menu_shows_before_and_after_without_stalling(
    window, runs_copy, qtbot, monkeypatch
):
    w = window
    # the new run's making and the territory shift: in worker threads, never the GUI thread
    threads = {}

    def watched(name, fn):
        def call(*args, **kw):
            threads[name] = threading.get_ident()
            return fn(*args, **kw)

        return call

    monkeypatch.setattr(occlusion_actions, "prepare", watched("prepare", occlusion_actions.prepare))
    monkeypatch.setattr(
        occlusion_actions, "compute_shift", watched("shift", occlusion_actions.compute_shift)
    )
    _scan(w, qtbot, runs_copy)
    act = w.menu_actions["occlude"]
    assert not act.isEnabled()  # nothing selected or open
    w.runs_panel.select([runs_copy])
    assert act.isEnabled(), act.toolTip()

    act.trigger()
    d = w.occlusion.dialog
    assert d is not None and d.isVisible()
    out = runs_copy.with_name(f"{runs_copy.name}-without-ICA-L")
    assert d.out_edit.text() == str(out)

    d.steps_spin.setValue(300_000)  # a few seconds of annealing to watch the window through
    gaps, clock = [], QElapsedTimer()
    tick = QTimer()
    tick.setInterval(5)
    tick.timeout.connect(lambda: gaps.append(clock.restart()))
    events = []
    states = []

    def on_state(state):
        states.append(state)
        events.append((state, sum(gaps)))
        if state == "running":  # from here the anneal, then the territory shift, run
            clock.start()
            tick.start()

    w.controller.stateChanged.connect(on_state)
    with qtbot.waitSignal(w.occlusion.shown, timeout=180_000) as got:
        d.start_button.click()  # the window takes the run's tissue (its slices, its surface)
    tick.stop()
    view = got.args[0]
    assert not w.notifier.texts("error"), w.notifier.texts()
    # an ordinary run of the window: its progress and state went through the controller
    assert "running" in states and states[-1] == "finished"
    assert w.doc.run_dir == out
    assert w.plots.steps and w.plots.steps[-1] == 300_000  # the live plots followed it
    assert set(threads) == {"prepare", "shift"}
    assert threading.get_ident() not in threads.values()
    assert len(gaps) > 20  # ticks of the event loop all along the run (a fast machine: ~100)
    # the event loop kept turning. 50 ms is a stall: alone the whole what-if run stays under
    # it (20-50 ms here), but with other anneals on the same two cores the scheduler alone
    # takes the GUI thread off the CPU for 250+ ms, in any run; the bounds below are what a
    # user would notice even then, the run loop's and, held tighter, what this feature adds
    # after the run (the territory shift in its worker, then the view)
    assert max(gaps) < 500, f"the GUI thread stalled {max(gaps)} ms during the what-if run"
    t_end = dict(events)["finished"]
    after_end = [g for g, t in zip(gaps, np.cumsum(gaps)) if t > t_end]
    assert after_end and max(after_end) < 150, f"stalled {max(after_end)} ms after the run"

    for f in ("territory_shift.nii.gz", "feed_path_mm.nii.gz", "territory_shift.csv"):
        assert (out / f).is_file(), f
    res = view.result
    assert res.names == NAMES and res.inlet == "ICA-L"
    inside = res.before >= 0
    # before: every inlet fed some tissue; after: the blocked one feeds none
    assert set(np.unique(res.before[inside])) == {0, 1, 2}
    assert 0 not in set(np.unique(res.after[inside]))
    # all of ICA-L's tissue changed supplier
    assert res.changed[res.before == 0].all()

    # the pictures: the same slice, ICA-L's colour on the left only, the changed tissue at
    # full colour on the right
    plane, index = view.plane(), view.slider.value()
    left, right = view.before_pic.rgb, view.after_pic.rgb
    np.testing.assert_array_equal(left, slice_rgb(res, "before", plane, index))
    assert left.shape == right.shape
    ica_l = np.all(left == _rgb(0), axis=2)
    assert ica_l.any()
    assert not np.all(right == _rgb(0), axis=2).any()
    full = np.zeros(right.shape[:2], bool)
    for k in (1, 2):
        full |= np.all(right == _rgb(k), axis=2)
    changed = plane.image(res.changed, index)
    np.testing.assert_array_equal(full, changed)  # full colour exactly where it changed
    assert view.before_pic.pixmap().width() >= left.shape[1]

    # each artery's flow before and after, from the runs' cost.json: ICA-L's is gone
    import json

    after_cost = json.loads((out / "cost.json").read_text())
    for p in after_cost["per_inlet"]:
        assert f"{p['name']} " in view.flows.text()
        assert f"-> {p['flow_ml_per_min']:.0f}" in view.flows.text()
    assert "ICA-L" in view.flows.text() and "-> blocked" in view.flows.text()

    # the table: clinician words, and its ml add up to the tissue that changed supplier
    heads = [view.table.horizontalHeaderItem(c).text() for c in range(view.table.columnCount())]
    assert heads == list(TABLE_HEADERS)
    assert {view.table.item(r, 0).text() for r in range(view.table.rowCount() - 1)} >= {"ICA-L"}
    ml = view.table_ml()
    assert sum(ml) == pytest.approx(res.changed_ml, abs=0.05 * len(ml) + 1e-9)
    assert res.changed_ml == pytest.approx(float(res.changed.sum()) * res.voxel_ml)
    assert res.changed_ml > 0

    # the 3-D view: the shifted tissue and the new forest (two trees)
    actors = w.view3d.plotter.actors
    assert "territory_shift" in actors and "occlusion_forest" in actors
    for name in ("territory_shift", "occlusion_forest"):
        actors[name].mapper.Update()  # (the window is not shown: nothing has rendered yet)
    pts = actors["territory_shift"].mapper.dataset
    assert pts.n_points == min(int(res.changed.sum()), 60_000)
    vessels = actors["occlusion_forest"].mapper.dataset
    # one line per vessel of the two trees left, in their inlets' colours (not ICA-L's)
    assert vessels.n_cells == sum(t.n_nodes - 1 for t in res.forest.trees)
    assert {tuple(c) for c in vessels.cell_data["rgb"]} == {tuple(_rgb(1)), tuple(_rgb(2))}
    view.show_3d_box.setChecked(False)
    assert "territory_shift" not in w.view3d.plotter.actors

    # the view can be shown again for the selected what-if run
    qtbot.waitUntil(lambda: not w.occlusion.busy, timeout=10_000)
    _scan(w, qtbot, out)
    w.runs_panel.select([out])
    shift = w.menu_actions["territory_shift"]
    assert shift.isEnabled(), shift.toolTip()
    with qtbot.waitSignal(w.occlusion.shown, timeout=60_000) as again:
        shift.trigger()
    assert again.args[0] is not view and again.args[0].result.changed_ml == res.changed_ml
    assert w.menu_actions["occlude"].isEnabled()  # two inlets left: another what-if of it

    # another tissue opened: the what-if's overlay leaves the 3-D view, its view closes
    assert "territory_shift" in w.view3d.plotter.actors
    w.doc.set_tissue(w.doc.tissue, {"kind": "labels", "paths": []}, root_mm=(0.0, 0.0, 0.0))
    assert "territory_shift" not in w.view3d.plotter.actors
    assert "occlusion_forest" not in w.view3d.plotter.actors
    assert w.occlusion.view is None


def test_mirror_is_not_offered_for_the_whole_brain(window):
    w = window
    mirror = w.menu_actions["mirror"]
    assert w.inputs.open_demo("whole-brain"), w.notifier.texts()
    assert not mirror.isEnabled() and not w.view3d.mirror_box.isEnabled()
    assert "both hemispheres" in mirror.toolTip()
    mirror.trigger()
    assert not w.view3d.mirrored
    assert w.inputs.open_demo("left-hemisphere"), w.notifier.texts()
    assert mirror.isEnabled() and w.view3d.mirror_box.isEnabled()
    assert "both hemispheres" not in mirror.toolTip()
    mirror.trigger()
    assert w.view3d.mirrored


def test_a_reduced_flow_run_stopped_and_resumed_still_ends_in_the_shift(window, runs_copy, qtbot):
    w = window
    _scan(w, qtbot, runs_copy)
    w.runs_panel.select([runs_copy])
    d = w.occlusion.open_dialog()
    d.inlet_combo.setCurrentIndex(2)  # BA
    d.reduced_radio.setChecked(True)
    ba = d.choice()
    flow = ba.flow_ml_per_min / 2
    d.flow_spin.setValue(flow)
    d.steps_spin.setValue(3_000_000)
    req = d.request()
    assert (
        req is not None
        and req.inlet == "BA"
        and req.flow_ml_per_min == pytest.approx(flow, abs=0.05)
    )
    d.start_button.click()
    qtbot.waitUntil(lambda: w.controller.state == "running", timeout=60_000)
    w.controller.stop()
    qtbot.waitUntil(lambda: w.controller.state == "stopped", timeout=60_000)
    assert w.occlusion.view is None  # not finished: no shift yet
    assert not (req.out / "territory_shift.csv").exists()
    assert w.run_panel.start_button.text().lower().startswith("resume"), (
        w.run_panel.start_button.text()
    )
    with qtbot.waitSignal(w.occlusion.shown, timeout=180_000) as got:
        w.start_run()  # Start resumes the what-if run, as any stopped run
    res = got.args[0].result
    assert not w.notifier.texts("error"), w.notifier.texts()
    assert res.names == NAMES and res.inlet == "BA" and "reduced" in res.occlusion
    inside = res.before >= 0
    # BA keeps tissue (its reduced flow), less than before
    assert 0 < (res.after[inside] == 2).sum() < (res.before[inside] == 2).sum()
    rd = RunDirectory.open(req.out)
    assert [i.name for i in rd.inlets] == list(NAMES)
    assert rd.inlets[2].flow_mode == "prescribed"
