"""Errors a user can cause are readable messages, the window keeps working and no work is
lost: bad input files, an unwritable runs folder, a full disk mid-run, a corrupt checkpoint;
an unexpected exception is logged to a file and reported."""

from __future__ import annotations

import errno
import json
import sys

import nibabel as nib
import numpy as np
from gui_helpers import quick
from PySide6.QtCore import QPoint, Qt

from savo_gui.gui.notifier import install_excepthook
from savo_gui.io.demo import load_demo
from savo_gui.io.rundir import RunDirectory

LONG = 120_000


def _still_usable(w, qtbot):
    """The window still answers: a click in a slice view sets the root."""
    view = w.slices.views["axial"]
    before = None if w.doc.root_mm is None else w.doc.root_mm.copy()
    qtbot.mouseClick(view, Qt.MouseButton.LeftButton, pos=view.rect().center() + QPoint(7, 3))
    assert w.doc.root_mm is not None and (before is None or not np.allclose(before, w.doc.root_mm))


def test_bad_input_files_give_a_message_and_change_nothing(demo_window, qtbot, tmp_path):
    w = demo_window
    junk = tmp_path / "labels.nii.gz"
    junk.write_bytes(b"this is not an image")
    assert not w.inputs.open_tissue([junk])
    err = w.notifier.messages("error")[-1]
    assert err.title == "Opening labels.nii.gz" and "labels.nii.gz" in err.text
    assert "Traceback" not in err.text
    assert w.doc.tissue_source == {"kind": "demo"}
    # an image of other values is no label map: the io layer says which values it found
    odd = tmp_path / "odd.nii.gz"
    values = np.random.default_rng(0).random((5, 6, 7)).astype(np.float32)  # intensities
    nib.save(nib.Nifti1Image(values, np.eye(4)), str(odd))
    assert not w.inputs.open_tissue([odd], kind="labels")
    assert "odd.nii.gz" in w.notifier.messages("error")[-1].text
    assert w.doc.tissue_source == {"kind": "demo"}
    bad_session = tmp_path / "broken.savo.json"
    bad_session.write_text("{ not json")
    assert not w.inputs.open_session(bad_session)
    assert "not valid JSON" in w.notifier.messages("error")[-1].text
    missing = tmp_path / "nowhere.nii.gz"
    assert not w.inputs.open_angiogram(missing)
    assert "nowhere.nii.gz" in w.notifier.messages("error")[-1].text
    _still_usable(w, qtbot)


def test_an_unwritable_runs_folder_is_reported_and_another_can_be_chosen(
    demo_window, qtbot, tmp_path
):
    w = demo_window
    w.form.set_params(quick(steps=50_000))
    w.run_panel.folder_edit.setText("/sys/savo-runs")
    w.run_panel.start_button.click()
    qtbot.waitUntil(lambda: w.controller.state == "failed", timeout=LONG)
    err = w.notifier.messages("error")[-1]
    assert "/sys/savo-runs" in err.text and "Traceback" not in err.text
    assert w.run_panel.start_button.isEnabled()
    _still_usable(w, qtbot)
    w.run_panel.folder_edit.setText(str(tmp_path / "runs-ok"))
    w.run_panel.start_button.click()
    qtbot.waitUntil(lambda: w.controller.state in ("finished", "failed"), timeout=LONG)
    assert w.controller.state == "finished", w.notifier.texts("error")


def test_a_full_disk_mid_run_loses_no_work(demo_window, qtbot, tmp_path, monkeypatch):
    w = demo_window

    def full(self, ann, *a, **k):
        raise OSError(errno.ENOSPC, "No space left on device", str(self.checkpoint_path))

    monkeypatch.setattr(RunDirectory, "checkpoint", full)
    monkeypatch.setattr(RunDirectory, "finish", full)
    p = quick(steps=10**9).replace(checkpoint_every_steps=20_000)
    w.form.set_params(p)
    w.run_panel.start_button.click()
    qtbot.waitUntil(lambda: "the disk is full" in w.notifier.texts("warning"), timeout=LONG)
    step = w.controller.last_report.step
    qtbot.waitUntil(lambda: w.controller.last_report.step > step, timeout=LONG)  # goes on
    assert len(w.notifier.messages("warning")) == 1  # one dialog, then status lines
    w.controller.stop()
    qtbot.waitUntil(lambda: w.controller.state == "stopped", timeout=LONG)
    assert "The run is not saved" in w.notifier.texts("warning")
    kept = w.controller.annealer
    assert kept is not None and kept.step == w.controller.last_report.step
    monkeypatch.undo()
    out = w.save_run_as(tmp_path / "elsewhere")
    assert out is not None and (out / "checkpoint.npz").is_file()
    status = json.loads((out / "status.json").read_text())
    assert status == {**status, "state": "stopped", "step": kept.step}
    assert RunDirectory.open(out).resume().step == kept.step


def test_a_corrupt_checkpoint_is_reported_and_the_window_carries_on(window, qtbot, tmp_path):
    demo = load_demo()
    out = tmp_path / "stopped-run"
    rd = RunDirectory.create(out, demo.tissue, demo.root_mm, quick(steps=10**9), seed=1)
    ann = rd.new_annealer()
    rd.record(ann.run(20_000))
    rd.finish(ann)  # stopped: tree.csv, checkpoint, status
    blob = (out / "checkpoint.npz").read_bytes()
    (out / "checkpoint.npz").write_bytes(blob[: len(blob) // 2])
    w = window
    assert w.inputs.open_run_dir(out), w.notifier.texts()
    assert w.resumable()
    w.run_panel.start_button.click()
    qtbot.waitUntil(lambda: w.controller.state == "failed", timeout=LONG)
    err = w.notifier.messages("error")[-1]
    assert "checkpoint is corrupt" in err.text and "checkpoint.npz" in err.text
    assert (out / "checkpoint.npz").read_bytes() == blob[: len(blob) // 2]  # left untouched
    status = json.loads((out / "status.json").read_text())
    assert status["state"] == "failed" and "corrupt" in status["message"]
    _still_usable(w, qtbot)


def test_an_unexpected_exception_is_logged_and_reported(window, tmp_path):
    log = tmp_path / "logs" / "savo-gui.log"
    before = sys.excepthook
    path, uninstall = install_excepthook(window.notifier, log)
    assert sys.excepthook is not before
    try:
        try:
            raise ZeroDivisionError("a bug")
        except ZeroDivisionError:
            sys.excepthook(*sys.exc_info())
    finally:
        uninstall()
    text = log.read_text()
    assert "Traceback" in text and "ZeroDivisionError: a bug" in text
    err = window.notifier.messages("error")[-1]
    assert err.title == "Unexpected error" and str(log) in err.text
    assert sys.excepthook is before  # uninstalled
