"""Export dialogs open in the open run's folder (else where the last export went) with the
name Export all gives the file, and keep the name the user typed; Export > Export all writes
every export into one folder in a worker thread, with progress and a closing message, and an
export that fails loses none of the others."""

from __future__ import annotations

import os
import time
from pathlib import Path

import nibabel as nib
import numpy as np
import pytest
import pyvista as pv
from PySide6.QtWidgets import QFileDialog

from savo_gui.gui.tree_colours import N_TERRITORIES
from savo_gui.gui.view3d import read_png
from savo_gui.io.export import EXPORT_FORMATS, export_tree
from savo_gui.io.rundir import RunDirectory
from savo_gui.io.swc import read_swc
from savo_gui.io.treecsv import read_tree_csv

LONG = 120_000
#: what Export all writes for the run "demo-run" (savo export's files, and the 3-D view)
ALL_FILES = {
    "demo-run.swc",
    "demo-run.tree.csv",
    "demo-run.vtp",
    "demo-run_segments.csv",
    "demo-run_orders.csv",
    "demo-run.pov",
    "demo-run.ini",
    "demo-run_territories.nii.gz",
    "demo-run_3d-view.png",
}


@pytest.fixture
def run_window(window, finished_run):
    assert window.inputs.open_run_dir(finished_run), window.notifier.texts()
    return window


class SaveDialog:
    """QFileDialog.getSaveFileName answered with the names a user types, recording the
    file each dialog proposed."""

    def __init__(self, monkeypatch):
        self.typed: list[Path] = []
        self.proposed: list[Path] = []
        monkeypatch.setattr(QFileDialog, "getSaveFileName", self._answer)

    def _answer(self, parent, title, start, filt):
        self.proposed.append(Path(start))
        return str(self.typed.pop(0)), ""


def test_export_dialogs_open_in_the_run_folder_with_the_runs_name(
    run_window, finished_run, tmp_path, monkeypatch, qtbot
):
    w = run_window
    dialog = SaveDialog(monkeypatch)
    dialog.typed = [tmp_path / "elsewhere" / "a.swc", tmp_path / "elsewhere" / "b.vtp"]
    w.menu_actions["export_swc"].trigger()
    qtbot.waitUntil(lambda: not w.exports.busy, timeout=LONG)  # written in a worker
    assert (tmp_path / "elsewhere" / "a.swc").is_file(), w.notifier.texts("error")
    w.menu_actions["export_vtp"].trigger()  # after an export elsewhere: still the run's folder
    assert dialog.proposed == [finished_run / "demo-run.swc", finished_run / "demo-run.vtp"]


def test_without_a_run_dialogs_open_where_the_last_export_went(
    demo_window, finished_run, tmp_path, monkeypatch, qtbot
):
    w = demo_window
    w.show_tree(RunDirectory.open(finished_run).read_tree())
    assert w.doc.run_dir is None
    dialog = SaveDialog(monkeypatch)
    dialog.typed = [tmp_path / "exports" / "x.swc", tmp_path / "exports" / "y.pov"]
    w.menu_actions["export_swc"].trigger()
    qtbot.waitUntil(lambda: not w.exports.busy, timeout=LONG)
    # opening a file elsewhere moves the open dialogs' folder, not the export dialogs'
    angio = tmp_path / "elsewhere" / "angio.nii.gz"
    angio.parent.mkdir()
    nib.save(nib.Nifti1Image(np.ones((4, 4, 4), np.float32), w.doc.tissue.affine), str(angio))
    w.inputs.open_angiogram(angio)
    assert Path(w.settings.last_folder()) == angio.parent
    w.menu_actions["export_povray"].trigger()
    qtbot.waitUntil(lambda: not w.exports.busy, timeout=LONG)
    assert dialog.proposed[1].parent == tmp_path / "exports"
    assert (tmp_path / "exports" / "y.pov").is_file()


@pytest.mark.parametrize(
    "key, typed, written",
    [
        ("export_swc", "my tree", ["my tree.swc"]),  # no suffix: the format's appended
        ("export_swc", "T.SWC", ["T.SWC"]),  # a suffix: kept exactly
        ("export_vtp", "v2.final", ["v2.final.vtp"]),  # a dot in the name is no suffix
        ("export_nifti", "terr.nii", ["terr.nii"]),  # uncompressed, as the name says
        ("export_nifti", "terr", ["terr.nii.gz"]),
        ("export_png", "shot.PNG", ["shot.PNG"]),
        ("export_povray", "scene", ["scene.ini", "scene.pov"]),
        ("export_csv", "m.csv", ["m_orders.csv", "m_segments.csv"]),  # two tables
    ],
)
def test_export_dialogs_keep_the_file_name_typed(
    run_window, tmp_path, monkeypatch, qtbot, key, typed, written
):
    w = run_window
    out = tmp_path / "out"
    out.mkdir()
    SaveDialog(monkeypatch).typed = [out / typed]
    w.menu_actions[key].trigger()
    qtbot.waitUntil(lambda: not w.exports.busy, timeout=LONG)
    assert sorted(os.listdir(out)) == written, w.notifier.texts("error")  # no temporary left
    path = out / written[0]
    if key == "export_nifti":
        gzipped = path.read_bytes()[:2] == b"\x1f\x8b"
        assert gzipped == path.name.endswith(".gz")  # .nii plain, .nii.gz compressed
        lab = np.asarray(nib.load(path).dataobj)
        assert np.array_equal(lab > 0, w.doc.tissue.mask)
    if key == "export_png":
        assert read_png(path).shape[:2] == tuple(w.view3d.plotter.window_size[::-1])
    if key == "export_swc":
        assert read_swc(path).n_nodes == w.tree.n_nodes


def test_export_all_writes_every_export_into_one_folder_in_a_worker(
    run_window, finished_run, tmp_path, monkeypatch, qtbot
):
    w = run_window
    folder = tmp_path / "all"
    asked = []

    def choose(parent, title, start):
        asked.append(Path(start))
        return str(folder)

    monkeypatch.setattr(QFileDialog, "getExistingDirectory", choose)
    w.menu_actions["export_all"].trigger()
    assert asked == [finished_run]  # the chooser opens in the run's folder
    batch = w.exports.batch
    # the menu action has returned while the worker writes: the window is not held
    assert batch is not None and not batch.done
    assert batch.progress.isVisible() and batch.progress.maximum() == 7
    qtbot.waitUntil(lambda: w.exports.batch is None, timeout=LONG)
    assert set(os.listdir(folder)) == ALL_FILES
    tree = w.tree
    assert read_swc(folder / "demo-run.swc").n_nodes == tree.n_nodes
    assert read_tree_csv(folder / "demo-run.tree.csv").n_nodes == tree.n_nodes
    assert "territory" in pv.read(folder / "demo-run.vtp").cell_data
    lab = np.asarray(nib.load(folder / "demo-run_territories.nii.gz").dataobj)
    assert set(np.unique(lab)) == {0, 1, 2, 3}
    assert read_png(folder / "demo-run_3d-view.png").shape[:2] == tuple(
        w.view3d.plotter.window_size[::-1]
    )
    # the same files as savo export writes (the one export path)
    cli = export_tree(
        tree, tmp_path / "cli" / "demo-run", EXPORT_FORMATS, territories=N_TERRITORIES
    )
    for name in ("demo-run.swc", "demo-run.tree.csv", "demo-run_segments.csv"):
        assert (folder / name).read_bytes() == (tmp_path / "cli" / name).read_bytes(), name
    assert len(cli.paths) == 7  # no tissue given: no NIfTI there
    msg = w.notifier.messages("info")[-1]
    assert msg.title == "Export > Export all"
    assert str(folder) in msg.text and all(name in msg.text for name in ALL_FILES)
    assert "Not written" not in msg.text


def test_export_all_reports_a_failed_export_and_writes_the_others(run_window, tmp_path, qtbot):
    w = run_window
    folder = tmp_path / "all"
    (folder / "demo-run.vtp").mkdir(parents=True)  # a folder where the VTP would go
    assert w.exports.export_all(folder) is not None
    qtbot.waitUntil(lambda: w.exports.batch is None, timeout=LONG)
    assert set(os.listdir(folder)) == ALL_FILES  # every other file written
    assert (folder / "demo-run.vtp").is_dir()
    msg = w.notifier.messages("warning")[-1]
    assert msg.title == "Export > Export all"
    assert "Not written" in msg.text and "VTP (ParaView)" in msg.text
    assert "a folder of this name is in the way" in msg.text
    assert "demo-run_territories.nii.gz" in msg.text and "Traceback" not in msg.text


def test_export_all_can_be_cancelled_and_says_what_it_did_not_write(run_window, tmp_path, qtbot):
    w = run_window
    folder = tmp_path / "all"
    batch = w.exports.export_all(folder)
    batch.cancel()  # before the worker has written more than the export it is on
    qtbot.waitUntil(lambda: w.exports.batch is None, timeout=LONG)
    assert len(batch.steps) < 7
    msg = w.notifier.messages("info")[-1]
    assert "Cancelled before:" in msg.text and "PNG screenshot" in msg.text
    assert not (folder / "demo-run_3d-view.png").exists()


def test_a_menu_export_is_written_off_the_gui_thread(run_window, tmp_path, monkeypatch, qtbot):
    """A territory NIfTI of a large tissue takes seconds: the window must not wait for it."""
    import threading

    from savo_gui.gui import tree_exports

    w = run_window
    seen = []
    real = tree_exports.export_swc

    def slow_swc(*args, **kw):
        seen.append(threading.get_ident())
        time.sleep(0.5)
        return real(*args, **kw)

    monkeypatch.setattr(tree_exports, "export_swc", slow_swc)
    SaveDialog(monkeypatch).typed = [tmp_path / "t.swc"]
    t0 = time.perf_counter()
    w.menu_actions["export_swc"].trigger()
    assert time.perf_counter() - t0 < 0.4  # the menu returned at once
    assert w.exports.busy
    qtbot.waitUntil(lambda: not w.exports.busy, timeout=LONG)
    assert seen and seen[0] != threading.get_ident()
    assert (tmp_path / "t.swc").is_file()
    assert f"Wrote {tmp_path / 't.swc'}" in w.notifier.texts("status")
