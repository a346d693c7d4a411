"""One export path: ``savo export`` and the desktop application's Export menu write the same
files with the same arrays (the GUI's VTP had lacked the ``ddso`` array ``savo export`` wrote)."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import nibabel as nib
import numpy as np
import pytest

from savo_gui.cli import main
from savo_gui.gui import tree_exports
from savo_gui.io.rundir import RunDirectory


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    d = tmp_path_factory.mktemp("exp") / "run"
    args = ["run", "--demo", "--n-end", "48", "--steps", "3e4", "--seed", "4", "--quiet"]
    assert main([*args, "--out", str(d)]) == 0
    return d


def _vtp_arrays(path):
    root = ET.parse(path).getroot()
    return {a.get("Name"): a.text.split() for a in root.iter("DataArray") if a.get("Name")}


def test_savo_export_and_the_export_menu_write_the_same_files(run, tmp_path, capsys):
    cli = tmp_path / "cli"
    # the menu's scene options: twice the radius, seen from below
    cli_args = ["--name", "tree", "--radius-scale", "2", "--view", "inferior"]
    assert main(["export", str(run), "--out", str(cli), *cli_args]) == 0
    capsys.readouterr()
    rd = RunDirectory.open(run)
    tree = rd.read_tree()
    gui = tmp_path / "gui"
    gui.mkdir()
    written = [
        *tree_exports.export_vtp(tree, gui / "tree.vtp"),
        *tree_exports.export_morphometry_csv(tree, gui / "tree.csv"),
        *tree_exports.export_swc(tree, gui / "tree.swc"),
        *tree_exports.export_povray(tree, gui / "tree.pov"),
        *tree_exports.export_territory_nifti(tree, rd.tissue, rd.params, gui / "terr.nii.gz"),
    ]
    assert all(p.is_file() for p in written)
    assert "ddso" in _vtp_arrays(gui / "tree.vtp")
    assert _vtp_arrays(gui / "tree.vtp") == _vtp_arrays(cli / "tree.vtp")
    for name in ("tree.vtp", "tree_segments.csv", "tree_orders.csv", "tree.swc", "tree.pov"):
        assert (gui / name).read_bytes() == (cli / name).read_bytes(), name
    a = nib.load(gui / "terr.nii.gz")
    b = nib.load(cli / "tree_territories.nii.gz")
    np.testing.assert_array_equal(np.asanyarray(a.dataobj), np.asanyarray(b.dataobj))
    np.testing.assert_array_equal(a.affine, b.affine)
