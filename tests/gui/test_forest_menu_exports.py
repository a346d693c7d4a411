"""The Export menu's writers take a forest: one SWC per inlet beside the name typed, a label
volume with its tables (a forest's formats write several files)."""

from __future__ import annotations

import numpy as np

from savo_gui.core.params import Params
from savo_gui.core.tissue import GREY, Tissue
from savo_gui.gui.tree_exports import export_swc, export_territory_nifti, export_tree_csv
from savo_gui.io.treecsv import read_forest
from savo_gui.model.forest import Forest, Inlet


def _forest():
    inl = (Inlet("ICA-L", (2, 2, 2)), Inlet("BA", (14, 2, 2)))
    par = [-1, -1, 0, 2, 2, 1, 5, 5]
    xyz = np.array(
        [[2, 2, 2], [14, 2, 2], [4, 4, 4], [6, 6, 6], [4, 8, 4], [14, 6, 4], [12, 8, 6],
         [16, 8, 6]], float,
    )  # fmt: skip
    return Forest.from_node_table(inl, par, xyz, np.ones(8), np.ones(8))


def test_swc_of_a_forest_is_one_file_per_inlet_named_after_the_typed_one(tmp_path):
    paths = export_swc(_forest(), tmp_path / "brain.swc")
    assert [p.name for p in paths] == ["brain_ICA-L.swc", "brain_BA.swc"]
    assert all(p.exists() for p in paths)
    assert not list(tmp_path.glob("export*")) and not list(tmp_path.glob(".*"))


def test_tree_csv_and_territories_of_a_forest(tmp_path):
    f = _forest()
    (p,) = export_tree_csv(f, tmp_path / "brain.csv")
    assert read_forest(p).names == ("ICA-L", "BA")
    labels = np.zeros((10, 6, 5), np.int8)
    labels[:, :, :] = GREY
    tissue = Tissue(labels, np.diag([2.0, 2.0, 2.0, 1.0]), name="slab")
    paths = export_territory_nifti(f, tissue, Params(), tmp_path / "terr.nii.gz")
    names = {p.name for p in paths}
    # by inlet and by named territory, each with its ITK-SNAP, FSLeyes and Slicer tables
    for stem in ("terr_territories", "terr_named_territories"):
        for suf in (".nii.gz", "_itksnap.txt", ".lut", ".ctbl"):
            assert stem + suf in names, names
    assert all(p.exists() for p in paths)
