"""Opening a tissue prepares it as the user chose (voxel size, hemisphere, threshold), in a
worker; the tissue a run anneals is shown above the run's controls, and a run records how it
was made."""

from __future__ import annotations

import nibabel as nib
import numpy as np
import pytest
import tomllib
from PySide6.QtWidgets import QDialogButtonBox, QFileDialog

from savo_gui.gui.runs import run_source
from savo_gui.io.volumes import load_labels_nifti

SHAPE = (40, 30, 28)  # 1 mm voxels, x centres -19.5 .. 19.5


def _affine() -> np.ndarray:
    aff = np.eye(4)
    aff[:3, 3] = -(np.asarray(SHAPE) - 1) / 2
    return aff


def _brain() -> np.ndarray:
    idx = np.indices(SHAPE).astype(float)
    c = (np.asarray(SHAPE) - 1) / 2
    rho = np.sqrt(sum(((idx[a] - c[a]) / (c[a] - 0.5)) ** 2 for a in range(3)))
    lab = np.zeros(SHAPE, np.uint8)
    lab[rho <= 1.0] = 1
    lab[rho <= 0.6] = 2
    return lab


def _majority_2mm(lab: np.ndarray) -> np.ndarray:
    """Each 2x2x2 block: tissue when 4 or more of its 8 voxels are, then the more frequent of
    grey and white (grey on a tie)."""
    b = lab.reshape(SHAPE[0] // 2, 2, SHAPE[1] // 2, 2, SHAPE[2] // 2, 2)
    g, w = (b == 1).sum(axis=(1, 3, 5)), (b == 2).sum(axis=(1, 3, 5))
    out = np.zeros(g.shape, np.uint8)
    out[(g + w >= 4) & (g >= w)] = 1
    out[(g + w >= 4) & (g < w)] = 2
    return out


@pytest.fixture
def label_map(tmp_path):
    p = tmp_path / "aseg-1mm.nii.gz"
    nib.save(nib.Nifti1Image(_brain(), _affine()), str(p))
    return p


def _answer(monkeypatch, *paths):
    answers = iter(str(p) for p in paths)
    monkeypatch.setattr(QFileDialog, "getOpenFileName", lambda *a, **k: (next(answers), ""))


def test_a_1mm_label_map_opened_at_2mm_keeping_the_left_hemisphere(
    window, label_map, monkeypatch, qtbot
):
    w = window
    dialog = w.inputs.prep_dialog()
    dialog.set_voxel_mm(2.0)
    dialog.set_hemisphere("left")
    _answer(monkeypatch, label_map)
    w.menu_actions["open_labels"].trigger()
    # read and prepared in a worker: the menu returns at once, the label says so
    assert w.inputs.loading and w.doc.tissue is None
    assert "Opening the tissue: aseg-1mm.nii.gz, left hemisphere" in w.tissue_label.text()
    qtbot.waitUntil(lambda: not w.inputs.loading, timeout=60_000)
    t = w.doc.tissue
    assert t is not None, w.notifier.texts()
    np.testing.assert_allclose(t.voxel_size_mm, [2.0, 2.0, 2.0])
    assert t.voxel_to_world_mm(np.argwhere(t.labels > 0))[:, 0].max() < 0  # left only
    left = _brain()
    left[SHAPE[0] // 2 :] = 0
    want = _majority_2mm(left)
    n_grey, n_white = (int(np.count_nonzero(want == v)) for v in (1, 2))
    assert np.count_nonzero(t.labels == 1) == n_grey
    assert np.count_nonzero(t.labels == 2) == n_white
    # shown above the run's controls, in mm and ml
    text = w.tissue_label.text()
    assert "Tissue: aseg-1mm (left, 2 mm)" in text
    assert "2 mm voxels" in text and f"{n_grey + n_white:,} tissue voxels" in text
    assert f"grey matter {n_grey * 8e-3:.1f} ml" in text
    assert f"white matter {n_white * 8e-3:.1f} ml" in text
    assert w.tissue_label.isVisible()
    # a run of it records the files and the preparation
    src = run_source(t, None, None, w.doc.tissue_source)
    assert src["tissue_files"] == [str(label_map.resolve())]
    assert src["voxel_mm"] == 2.0 and src["hemisphere"] == "left"


def test_a_session_reopens_the_tissue_prepared_as_it_was(
    window, label_map, monkeypatch, qtbot, tmp_path
):
    w = window
    w.inputs.prep_dialog().set_voxel_mm(2.0)
    _answer(monkeypatch, label_map)
    w.menu_actions["open_labels"].trigger()
    qtbot.waitUntil(lambda: not w.inputs.loading, timeout=60_000)
    shape = w.doc.tissue.shape
    assert w.inputs.save_session(tmp_path / "s.savo.json")
    assert w.inputs.open_demo()
    assert w.inputs.open_session(tmp_path / "s.savo.json"), w.notifier.texts()
    assert w.doc.tissue.shape == shape
    np.testing.assert_allclose(w.doc.tissue.voxel_size_mm, [2.0, 2.0, 2.0])


def test_a_hemisphere_without_tissue_is_answered_in_the_menus_words(
    window, tmp_path, monkeypatch, qtbot
):
    w = window
    right_only = _brain()
    right_only[: SHAPE[0] // 2] = 0
    p = tmp_path / "right-only.nii.gz"
    nib.save(nib.Nifti1Image(right_only, _affine()), str(p))
    w.inputs.prep_dialog().set_hemisphere("left")
    _answer(monkeypatch, p)
    w.menu_actions["open_labels"].trigger()
    qtbot.waitUntil(lambda: not w.inputs.loading, timeout=60_000)
    err = w.notifier.messages("error")[-1]
    assert err.title == "File > Open label map (0/1/2 or FreeSurfer)"
    assert "right-only.nii.gz" in err.text and "keeping the left hemisphere" in err.text
    assert "Estimate the midline" in err.text and "Traceback" not in err.text
    assert w.doc.tissue is None and w.tissue_label.text().startswith("No tissue")


def test_the_dialog_asks_for_what_each_kind_of_tissue_needs(window):
    d = window.inputs.prep_dialog()
    d.set_files("probabilities", [])
    ok = d.buttons.button(QDialogButtonBox.StandardButton.Open)
    shown = [lab.text() for lab in d.file_labels if not lab.isHidden()]
    assert shown == ["Grey matter probability map", "White matter probability map"]
    assert not d.threshold_spin.isHidden() and not ok.isEnabled()
    d.file_edits[0].setText("/data/c1.nii")
    assert not ok.isEnabled()  # the white matter map still missing
    d.file_edits[1].setText("/data/c2.nii")
    assert ok.isEnabled()
    d.threshold_spin.setValue(0.4)
    assert d.preparation().threshold == pytest.approx(0.4)
    d.set_files("t1", ["/data/t1.nii", "/data/mask.nii"])
    shown = [lab.text() for lab in d.file_labels if not lab.isHidden()]
    assert shown == ["T1 image", "Brain mask"] and d.threshold_spin.isHidden()
    assert not d.midline_combo.isEnabled()  # both hemispheres: no midline to choose
    d.set_hemisphere("right")
    assert d.midline_combo.isEnabled()
    assert d.preparation().kind == "t1" and d.preparation().hemisphere == "right"


def test_a_run_of_a_prepared_tissue_records_how_it_was_made(
    window, label_map, monkeypatch, qtbot, make_window
):
    from gui_helpers import quick

    w = window
    dialog = w.inputs.prep_dialog()
    dialog.set_voxel_mm(2.0)
    dialog.set_hemisphere("left")
    _answer(monkeypatch, label_map)
    w.menu_actions["open_labels"].trigger()
    qtbot.waitUntil(lambda: not w.inputs.loading, timeout=60_000)
    t = w.doc.tissue
    grey = t.voxel_to_world_mm(np.argwhere(t.labels == 1))
    w.doc.push_root(grey[np.argmin(np.abs(grey[:, 0] + 8) + np.abs(grey[:, 1:]).sum(1))])
    w.form.set_params(quick(steps=2000, n_end=16))
    assert w.form.valid and w.run_panel.start_button.isEnabled(), w.run_panel.why_label.text()
    w.run_panel.start_button.click()
    qtbot.waitUntil(lambda: w.controller.state == "finished", timeout=120_000)
    run = w.doc.run_dir
    source = tomllib.loads((run / "params.toml").read_text())["source"]
    assert source["tissue_name"] == "aseg-1mm (left, 2 mm)"
    assert source["tissue_kind"] == "labels"
    assert source["tissue_files"] == [str(label_map.resolve())]
    assert source["voxel_mm"] == 2.0 and source["hemisphere"] == "left"
    written = load_labels_nifti(run / "tissue.nii.gz")
    np.testing.assert_array_equal(written.labels, t.labels)
    # a run started from the reopened run says the same
    w2 = make_window()
    assert w2.inputs.open_run_dir(run), w2.notifier.texts()
    again = run_source(w2.doc.tissue, None, None, w2.doc.tissue_source)
    assert {k: again[k] for k in source} == source
    assert "Tissue: aseg-1mm (left, 2 mm)" in w2.tissue_label.text()


def test_the_dialog_offers_only_voxel_sizes_coarser_than_the_files(window, label_map, tmp_path):
    d = window.inputs.prep_dialog()
    d.set_files("labels", [label_map])
    assert d.voxel_note.text() == "The file's voxels: 1 x 1 x 1 mm"
    d.set_voxel_mm(1.0)
    coarse = tmp_path / "two-mm.nii.gz"
    nib.save(nib.Nifti1Image(_brain()[::2, ::2, ::2], np.diag([2.0, 2.0, 2.0, 1.0])), str(coarse))
    d.set_files("labels", [coarse])
    assert d.voxel_note.text() == "The file's voxels: 2 x 2 x 2 mm"
    model = d.voxel_combo.model()
    offered = [d.voxel_combo.itemData(i) for i in range(4) if model.item(i).isEnabled()]
    assert offered == [None, 2.0, 3.0]
    assert d.voxel_combo.currentData() is None  # 1 mm no longer offered: as in the file
    d.file_edits[0].setText(str(tmp_path / "no-such-file.nii.gz"))
    assert d.voxel_note.text() == "" and all(model.item(i).isEnabled() for i in range(4))
