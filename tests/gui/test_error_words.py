"""Error messages say what the user did in the menu's words ("File > Open label map ...") and
what to do, with no code words: no ``kind='...'``, no snake_case identifiers, no exception
class names, no traceback. Bad inputs go in through the menu actions (their file dialogs
answered), as a user gives them."""

from __future__ import annotations

import re

import nibabel as nib
import numpy as np
import pytest
from PySide6.QtWidgets import QFileDialog

#: what must never reach a user: API keywords, identifiers, exception class names, tracebacks
CODE_WORDS = re.compile(
    r"kind=|Traceback|\b[A-Za-z]\w*_\w+\b|\b[A-Z][a-z]+(?:[A-Z][a-z]*)*(?:Error|Exception)\b"
)


def _menu_text(w, key: str) -> str:
    """The action's words as the menu shows them ("File > Open angiogram")."""
    action = w.menu_actions[key]
    menu = next(m for m in action.associatedObjects() if hasattr(m, "title"))
    return f"{menu.title()} > {action.text()}".replace("&", "").removesuffix("...")


def _check(w, key: str, tmp_path, *fix: str) -> str:
    """The last error names the menu action ``key`` and ``fix``, in words a user knows."""
    err = w.notifier.messages("error")[-1]
    assert err.title == _menu_text(w, key)
    words = err.text.replace(str(tmp_path), "FOLDER")  # file names are the user's, not code
    assert not CODE_WORDS.search(words), words
    for f in fix:
        assert f in err.text, err.text
    return err.text


@pytest.fixture
def files(tmp_path):
    """Bad inputs: a text file named .nii.gz, a 4-D series, a probability map, and a
    grey/white pair whose affines disagree."""
    out = {}
    out["junk"] = tmp_path / "labels.nii.gz"
    out["junk"].write_bytes(b"this is not an image")
    out["series"] = tmp_path / "series.nii.gz"
    nib.save(nib.Nifti1Image(np.zeros((6, 6, 6, 3), np.uint8), np.eye(4)), str(out["series"]))
    p = np.random.default_rng(0).random((8, 8, 8)).astype(np.float32)
    out["grey"] = tmp_path / "c1.nii.gz"
    nib.save(nib.Nifti1Image(p, np.eye(4)), str(out["grey"]))
    moved = np.eye(4)
    moved[0, 3] = 5.0
    out["white"] = tmp_path / "c2.nii.gz"
    nib.save(nib.Nifti1Image(1 - p, moved), str(out["white"]))
    return out


def _answer(monkeypatch, *paths):
    answers = iter(str(p) for p in paths)
    monkeypatch.setattr(QFileDialog, "getOpenFileName", lambda *a, **k: (next(answers), ""))


def test_bad_tissue_files_are_answered_in_the_menus_words(
    demo_window, files, tmp_path, monkeypatch, qtbot
):
    w = demo_window
    _answer(monkeypatch, files["junk"])
    w.menu_actions["open_labels"].trigger()
    qtbot.waitUntil(lambda: not w.inputs.loading, timeout=60_000)  # read in a worker
    assert "labels.nii.gz" in _check(w, "open_labels", tmp_path, "is it really an image file")
    _answer(monkeypatch, files["series"])
    w.menu_actions["open_labels"].trigger()
    qtbot.waitUntil(lambda: not w.inputs.loading, timeout=60_000)  # read in a worker
    _check(w, "open_labels", tmp_path, "series of 3 volumes", "needs one 3-D volume", "extract")
    # a probability map opened as a label map: the message names the menu items that open it
    _answer(monkeypatch, files["grey"])
    w.menu_actions["open_labels"].trigger()
    qtbot.waitUntil(lambda: not w.inputs.loading, timeout=60_000)  # read in a worker
    text = _check(w, "open_labels", tmp_path, "not a label map")
    assert _menu_text(w, "open_probabilities") in text and _menu_text(w, "open_t1") in text
    _answer(monkeypatch, files["grey"], files["white"])
    w.menu_actions["open_probabilities"].trigger()
    qtbot.waitUntil(lambda: not w.inputs.loading, timeout=60_000)  # read in a worker
    _check(w, "open_probabilities", tmp_path, "different affines", "resample one onto the other")
    assert w.doc.tissue_source == {"kind": "demo"}  # nothing changed


def test_a_bad_angiogram_and_an_unwritable_export_are_answered_in_the_menus_words(
    demo_window, finished_run, files, tmp_path, monkeypatch, qtbot
):
    w = demo_window
    _answer(monkeypatch, files["series"])
    w.menu_actions["open_angiogram"].trigger()
    _check(w, "open_angiogram", tmp_path, "needs one 3-D volume")
    assert w.inputs.open_run_dir(finished_run)
    monkeypatch.setattr(
        QFileDialog, "getSaveFileName", lambda *a, **k: ("/sys/savo-export/tree.swc", "")
    )
    w.menu_actions["export_swc"].trigger()
    qtbot.waitUntil(lambda: not w.exports.busy, timeout=60_000)  # written in a worker
    _check(w, "export_swc", tmp_path, "/sys/savo-export", "choose a folder you can write to")
