"""File > Open demo: whole brain opens the whole-brain demo (tissue, angiogram, root at the left
ICA terminus, the three inlets kept for the window), and the left hemisphere keeps Ctrl+D."""

from __future__ import annotations

import numpy as np
from gui_helpers import quick
from PySide6.QtGui import QKeySequence

from savo_gui.gui.runs import DEMO_ANGIOGRAM
from savo_gui.io.demo import load_demo
from savo_gui.io.rundir import RunDirectory


def test_the_file_menu_opens_either_demo_and_ctrl_d_stays_on_the_hemisphere(window, qtbot):
    w = window
    whole = load_demo("whole-brain")
    assert w.menu_words["demo"] == "File > Open demo: left hemisphere"
    assert w.menu_words["demo_whole_brain"] == "File > Open demo: whole brain"
    assert w.menu_actions["demo"].shortcut() == QKeySequence("Ctrl+D")

    w.menu_actions["demo_whole_brain"].trigger()
    assert not w.notifier.texts("error")
    assert w.doc.tissue_source == {"kind": "demo", "name": "whole-brain"}
    assert w.doc.tissue.name == whole.tissue.name
    np.testing.assert_array_equal(w.doc.tissue.labels, whole.tissue.labels)
    np.testing.assert_allclose(w.doc.root_mm, whole.inlets[0][1])  # ICA-L
    assert w.doc.angiogram.shape == whole.angiogram.shape
    assert [n for n, _ in w.demo_inlets] == ["ICA-L", "ICA-R", "BA"]
    # the document has the three inlets, the first selected (issue 17's GUI)
    assert [i.name for i in w.doc.inlets] == ["ICA-L", "ICA-R", "BA"] and w.doc.selected == 0
    for inlet, (_n, xyz) in zip(w.doc.inlets, whole.inlets):
        np.testing.assert_allclose(inlet.xyz_mm, xyz)
    assert w.inlet_table.table.rowCount() == 3
    status = w.notifier.messages("status")[-1].text
    assert "whole brain" in status and "inlets ICA-L, ICA-R, BA" in status
    qtbot.waitUntil(lambda: w.slices.views["axial"]._qimage is not None, timeout=10_000)

    w.menu_actions["demo"].trigger()
    assert w.doc.tissue_source == {"kind": "demo"}
    assert w.doc.tissue.name == load_demo().tissue.name
    np.testing.assert_allclose(w.doc.root_mm, load_demo().root_mm)
    assert w.demo_inlets == (("root", tuple(load_demo().root_mm)),)
    assert [i.name for i in w.doc.inlets] == ["root"]


def test_a_session_of_the_whole_brain_demo_reopens_it(window, tmp_path):
    w = window
    assert w.inputs.open_demo("whole-brain"), w.notifier.texts()
    path = tmp_path / "s.savo.json"
    assert w.inputs.save_session(path)
    assert w.inputs.open_demo("left-hemisphere")
    assert w.inputs.open_session(path), w.notifier.texts()
    assert w.doc.tissue_source == {"kind": "demo", "name": "whole-brain"}
    assert w.doc.tissue.name == load_demo("whole-brain").tissue.name


def test_a_reopened_whole_brain_run_shows_the_whole_brain_angiogram(window, tmp_path):
    w = window
    whole = load_demo("whole-brain")
    out = tmp_path / "wb-run"
    RunDirectory.create(  # a run made and not started is enough: it names its angiogram
        out,
        whole.tissue,
        whole.root_mm,
        quick(steps=20_000, n_end=16),
        seed=1,
        source={"tissue_name": whole.tissue.name, "angiogram": DEMO_ANGIOGRAM},
    )
    assert w.inputs.open_run_dir(out), w.notifier.texts()
    assert w.doc.angiogram is not None
    assert w.doc.angiogram.shape == whole.angiogram.shape
    np.testing.assert_array_equal(w.doc.angiogram.data, whole.angiogram.data)
