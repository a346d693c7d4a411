"""Inspect and export the tree of a reopened run: each export writes a file that reads back
as what it claims, through the same io functions as ``savo export``; the Inspect tab shows the
morphometry beside BraVa, the paper's figures and the territory volumes."""

from __future__ import annotations

import nibabel as nib
import numpy as np
import pytest
import pyvista as pv
from gui_helpers import hue_mask

from savo_gui.gui.view3d import TERRITORY_RGB, read_png
from savo_gui.io.morphometry_csv import read_csv_table
from savo_gui.io.swc import read_swc


@pytest.fixture
def run_window(window, finished_run, qtbot):
    assert window.inputs.open_run_dir(finished_run), window.notifier.texts()
    # the tree's mesh is built off the GUI thread and refined level by level
    qtbot.waitUntil(lambda: window.detail_settled and window.view3d.n_updates > 0, timeout=60_000)
    return window


def test_opening_a_finished_run_shows_its_tree(run_window, finished_run):
    w = run_window
    assert w.tree is not None and w.tree.n_nodes == 2 * 256
    assert w.doc.run_dir == finished_run
    assert not w.resumable()  # finished: Start makes a new run
    assert w.run_panel.start_button.text() == "Start"
    assert "finished at step 300,000" in w.notifier.texts("status")


def test_exports_write_files_that_read_back(run_window, tmp_path):
    w = run_window
    tree = w.tree
    (swc,) = w.exports.export("swc", tmp_path / "tree.swc")
    assert read_swc(swc).n_nodes == tree.n_nodes
    (vtp,) = w.exports.export("vtp", tmp_path / "tree.vtp")
    mesh = pv.read(vtp)
    assert {"territory", "mddso", "strahler", "radius_mm"} <= set(mesh.cell_data.keys())
    assert set(np.unique(mesh.cell_data["territory"])) <= {0, 1, 2, 3}
    seg_csv, ord_csv = w.exports.export("csv", tmp_path / "morph.csv")
    segs = read_csv_table(seg_csv)
    assert len(segs["segment"]) == mesh.n_cells
    orders = read_csv_table(ord_csv)
    for flag in (0, 1):  # the tree's table, then the MRI-emulated tree's, each in order
        assert np.all(np.diff(orders["order"][orders["mri_emulated"] == flag]) > 0)
    assert np.any(orders["mri_emulated"] == 1)
    (nii,) = w.exports.export("nifti", tmp_path / "territories.nii.gz")
    img = nib.load(nii)
    lab = np.asarray(img.dataobj)
    np.testing.assert_allclose(img.affine, w.doc.tissue.affine)
    assert set(np.unique(lab)) == {0, 1, 2, 3}
    assert np.array_equal(lab > 0, w.doc.tissue.mask)
    pov, ini = w.exports.export("povray", tmp_path / "scene.pov")
    text = pov.read_text()
    assert "camera" in text and text.count("cylinder") >= tree.n_nodes - 1
    assert "Input_File_Name=scene.pov" in ini.read_text()
    w.view3d.view_side()
    (png,) = w.exports.export("png", tmp_path / "view.png")
    pic = read_png(png)
    assert pic.shape[:2] == tuple(w.view3d.plotter.window_size[::-1])
    np.testing.assert_array_equal(pic, w.view3d.screenshot())  # the view, as shown
    assert hue_mask(pic, TERRITORY_RGB[0]).sum() > 100  # the largest territory's colour
    written = w.notifier.texts("status")
    assert str(png) in written and str(nii) in written


def test_an_export_into_an_unwritable_folder_reports_and_carries_on(run_window, tmp_path):
    w = run_window
    assert w.exports.export("swc", "/sys/savo-export/tree.swc") == []
    assert w.exports.export("png", "/sys/savo-export/view.png") == []
    errors = w.notifier.texts("error")
    assert "Export > SWC" in errors and "Export > PNG screenshot" in errors
    assert "/sys/savo-export" in errors
    (swc,) = w.exports.export("swc", tmp_path / "ok.swc")
    assert swc.is_file()


def test_inspect_tab_shows_morphometry_beside_brava_and_territories(run_window, qtbot):
    from savo_gui.analysis.compare import default_reference_dir

    if default_reference_dir() is None:
        pytest.skip("the BraVa trees are not here (../shared/data/brava/CNG or $SAVO_BRAVA_DIR)")
    w = run_window
    w.tabs.setCurrentWidget(w.inspect)
    qtbot.waitUntil(lambda: w.inspect.result is not None and not w.inspect.busy, timeout=120_000)
    res = w.inspect.result
    tab = w.inspect.territory_table
    assert tab.rowCount() == 3
    vol = sum(float(tab.item(r, 3).text()) for r in range(3))
    assert vol == pytest.approx(w.doc.tissue.grey_ml + w.doc.tissue.white_ml, rel=0.01)
    flows = [float(tab.item(r, 2).text()) for r in range(3)]
    assert flows == sorted(flows, reverse=True)
    series = [w.inspect.series_box.itemText(i) for i in range(w.inspect.series_box.count())]
    assert series[0] == "generated" and any(s.startswith("BraVa") for s in series)
    assert w.inspect.order_table.rowCount() == len(res.comparison.raw.table.orders)
    assert set(w.inspect.canvases) == {"radius", "ratio_large", "ratio_small", "length", "gamma"}
    # the realism row: the score of the MRI-emulated tree in words, the cells out in the tip
    score = res.comparison.realism
    text = w.inspect.realism_label.text()
    assert text.startswith("Realism (tree as MRI would show it, against BraVa): ")
    assert f"{score.n_in_band} of {len(score.cells)} per-order means" in text
    out = [c for c in score.cells if not c.inside]
    assert w.inspect.realism_label.toolTip().count("\norder ") == len(out)
