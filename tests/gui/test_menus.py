"""Every menu action reaches its function: file dialogs are answered by monkeypatching
QFileDialog, so the wiring from menu to io/analysis is what is tested."""

from __future__ import annotations

from PySide6.QtWidgets import QFileDialog

from savo_gui.io.demo import load_demo


def test_file_menu_opens_tissue_angiogram_and_run(window, finished_run, monkeypatch, qtbot):
    w = window
    demo_dir = load_demo().directory
    answers = iter(
        [
            str(finished_run / "tissue.nii.gz"),  # Open label map
            str(demo_dir / "angiogram_braincharter_left_1mm.nii.gz"),  # Open angiogram
        ]
    )
    monkeypatch.setattr(QFileDialog, "getOpenFileName", lambda *a, **k: (next(answers), ""))
    monkeypatch.setattr(QFileDialog, "getExistingDirectory", lambda *a, **k: str(finished_run))
    w.menu_actions["open_labels"].trigger()
    qtbot.waitUntil(lambda: not w.inputs.loading, timeout=60_000)  # read in a worker
    assert w.doc.tissue_source["kind"] == "labels", w.notifier.texts()
    w.menu_actions["open_angiogram"].trigger()
    assert w.doc.angiogram is not None and w.slices.grid.factor == 2
    w.menu_actions["open_run"].trigger()
    assert w.doc.run_dir == finished_run and w.tree is not None
    w.menu_actions["demo"].trigger()
    assert w.doc.tissue_source == {"kind": "demo"}
    w.menu_actions["notices"].trigger()
    assert "MNI" in w.notifier.messages("info")[-1].text
    w.menu_actions["about"].trigger()  # the dialog only (the version in the status bar)
    assert "SAVO Studio" in w.notifier.messages("status")[-1].text
    assert w.about_dialog.isVisible()
    w.about_dialog.close()


def test_export_and_session_menus_write_files(window, finished_run, tmp_path, monkeypatch, qtbot):
    w = window
    assert w.inputs.open_run_dir(finished_run)
    target = {}
    monkeypatch.setattr(QFileDialog, "getSaveFileName", lambda *a, **k: (str(target["path"]), ""))
    for key, name in [
        ("export_swc", "t.swc"),
        ("export_vtp", "t.vtp"),
        ("export_nifti", "terr.nii.gz"),
        ("export_povray", "scene.pov"),
        ("export_png", "view.png"),
        ("save_session", "s.savo.json"),
    ]:
        target["path"] = tmp_path / name
        w.menu_actions[key].trigger()
        qtbot.waitUntil(lambda: not w.exports.busy, timeout=60_000)  # exports: in a worker
        assert (tmp_path / name).is_file(), (key, w.notifier.texts("error"))
    target["path"] = tmp_path / "m.csv"
    w.menu_actions["export_csv"].trigger()
    qtbot.waitUntil(lambda: not w.exports.busy, timeout=60_000)
    assert (tmp_path / "m_segments.csv").is_file() and (tmp_path / "m_orders.csv").is_file()


def test_view_menu_sets_the_cameras_and_mirror(demo_window):
    w = demo_window
    w.menu_actions["view_top"].trigger()
    assert w.view3d.plotter.camera.position[2] > w.view3d.plotter.camera.focal_point[2]
    w.menu_actions["view_bottom"].trigger()
    assert w.view3d.plotter.camera.position[2] < w.view3d.plotter.camera.focal_point[2]
    w.menu_actions["view_side"].trigger()  # the demo is a left hemisphere: seen from -x
    assert w.view3d.plotter.camera.position[0] < w.view3d.plotter.camera.focal_point[0]
    w.menu_actions["mirror"].trigger()
    assert w.view3d.mirrored and w.view3d.mirror_box.isChecked()
    assert w.view3d._mirror_surface_actor.GetVisibility()
