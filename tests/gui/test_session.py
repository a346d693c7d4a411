"""Sessions save and reopen the whole state; recent files and the last folder are remembered;
the application entry point opens the demo, a session or a run directory."""

from __future__ import annotations

import json

import numpy as np
from gui_helpers import quick
from PySide6.QtCore import QMimeData, QPointF, Qt, QUrl
from PySide6.QtGui import QDropEvent

from savo_gui.gui.app import build_parser, create_window
from savo_gui.gui.session import load_session


def test_a_session_round_trips_the_whole_state(demo_window, make_window, finished_run, tmp_path):
    w = demo_window
    w.doc.push_root((-20.0, 4.0, -18.0))
    w.form.set_params(quick(steps=123_456, n_end=300))
    w.run_panel.seed_spin.setValue(7)
    w.doc.set_run_dir(finished_run)
    w.slices.background_box.setCurrentText("angiogram MIP")
    w.slices.opacity_slider.setValue(30)
    w.slices.set_cursor_world((-25.0, 0.0, 10.0))
    w.view3d.set_colour_mode("radius")
    w.view3d.set_mirrored(True)
    w.view3d.view_top()
    path = tmp_path / "s.savo.json"
    assert w.inputs.save_session(path)
    doc = json.loads(path.read_text())
    assert doc["format"] == "savo-session" and doc["tissue"] == {"kind": "demo"}
    w2 = make_window()
    assert w2.inputs.open_session(path), w2.notifier.texts()
    np.testing.assert_allclose(w2.doc.root_mm, (-20.0, 4.0, -18.0))
    assert w2.doc.params.to_dict() == quick(steps=123_456, n_end=300).to_dict()
    assert w2.form.edits["steps"].text() == "123\u202f456"  # SI digit groups, not "_"
    assert w2.doc.seed == 7 and w2.run_panel.seed_spin.value() == 7
    assert w2.doc.run_dir == finished_run
    assert w2.slices.background_box.currentText() == "angiogram MIP"
    assert w2.slices.opacity_slider.value() == 30
    np.testing.assert_allclose(w2.slices.cursor_world_mm, (-25.0, 0.0, 10.0), atol=1e-9)
    assert w2.view3d.colour_mode == "radius" and w2.view3d.mirrored
    np.testing.assert_allclose(
        w2.view3d.plotter.camera.position, w.view3d.plotter.camera.position, atol=1e-6
    )
    assert w2.inputs.session() == load_session(path)
    recent = w2.settings.recent()
    assert recent[0] == {"kind": "session", "paths": [str(path)]}


def test_recent_files_reopen_and_the_last_folder_is_remembered(window, finished_run):
    w = window
    tissue = finished_run / "tissue.nii.gz"
    assert w.inputs.open_tissue([tissue], kind="labels")
    assert w.settings.recent()[0] == {"kind": "labels", "paths": [str(tissue)]}
    assert w.settings.last_folder() == str(finished_run)
    w.inputs.open_demo()
    assert w.inputs.open_recent(w.settings.recent()[0])
    assert w.doc.tissue_source == {"kind": "labels", "paths": [str(tissue)]}


def test_dropping_a_run_folder_opens_it(window, finished_run):
    w = window
    mime = QMimeData()
    mime.setUrls([QUrl.fromLocalFile(str(finished_run))])
    ev = QDropEvent(
        QPointF(10, 10),
        Qt.DropAction.CopyAction,
        mime,
        Qt.MouseButton.LeftButton,
        Qt.KeyboardModifier.NoModifier,
    )
    w.dropEvent(ev)
    assert w.doc.run_dir == finished_run and w.tree is not None


def test_the_entry_point_opens_the_demo_by_default_or_a_given_path(qtbot, settings, finished_run):
    for argv, check in (
        ([], lambda w: w.doc.tissue_source == {"kind": "demo"}),
        ([str(finished_run)], lambda w: w.doc.run_dir == finished_run),
    ):
        win = create_window(build_parser().parse_args(argv), settings=settings, interactive=False)
        qtbot.addWidget(win)
        qtbot.waitUntil(lambda w=win: w.doc.tissue is not None, timeout=30_000)
        assert check(win), argv
        win.close()
