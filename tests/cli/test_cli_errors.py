"""Errors a user can cause reach them as one clear line and a non-zero exit, no traceback:
more terminals than tissue voxels (``savo run``, both initial trees), and outputs of
``savo analyse`` / ``savo export`` that cannot be written (an existing file in the way, a
read-only place, a full disk)."""

from __future__ import annotations

import errno
import os
from pathlib import Path

import nibabel as nib
import numpy as np
import pytest

from savo_gui.cli import main
from savo_gui.core.params import ParamError, Params
from savo_gui.core.tissue import Tissue
from savo_gui.io.treecsv import write_tree_csv
from savo_gui.io.trees import write_label_nifti
from savo_gui.model.tree import VascularTree


def _one_error_line(err: str, prefix: str) -> str:
    """The single error line of ``err`` (starting with ``prefix``); no traceback."""
    assert "Traceback" not in err, err
    lines = [ln for ln in err.splitlines() if "error" in ln.lower()]
    assert len(lines) == 1 and lines[0].startswith(prefix), err
    return lines[0]


# ------------------------------------------------------------------ more terminals than voxels


@pytest.fixture
def ten_voxels(tmp_path) -> str:
    """A label map with 10 tissue voxels (5 grey, 5 white) of 2 mm."""
    lab = np.zeros((6, 6, 6), np.uint8)
    lab[2, 2, 1:6] = 1
    lab[3, 2, 1:6] = 2
    p = tmp_path / "ten.nii.gz"
    nib.save(nib.Nifti1Image(lab, np.diag([2.0, 2.0, 2.0, 1.0])), p)
    return str(p)


@pytest.mark.parametrize("preset", ["savo-fast", "paper"])
def test_more_terminals_than_tissue_voxels_is_one_clear_line(ten_voxels, tmp_path, capsys, preset):
    argv = ["run", "--tissue", ten_voxels, "--root", "4", "4", "2", "--out", str(tmp_path / "r")]
    argv += ["--n-end", "20", "--steps", "1000", "--quiet", "--preset", preset]
    code = main(argv)
    err = capsys.readouterr().err
    assert code != 0
    line = _one_error_line(err, "savo: error: ")
    assert "20 terminals" in line and "10 tissue voxels" in line
    assert "n_end <= 10" in line and "finer voxels" in line


def test_the_initial_trees_raise_a_param_error_naming_the_counts():
    from savo_gui.core.annealer import Annealer
    from savo_gui.core.cco import check_terminals_fit

    lab = np.zeros((6, 6, 6), np.int8)
    lab[2, 2, 1:6] = 1
    lab[3, 2, 1:6] = 2
    tissue = Tissue(lab, np.diag([2.0, 2.0, 2.0, 1.0]), name="ten")
    check_terminals_fit(tissue, 10)  # as many as voxels: fine
    with pytest.raises(ParamError, match="20 terminals .* 10 tissue voxels"):
        check_terminals_fit(tissue, 20)
    for init in ("constructive", "random"):
        with pytest.raises(ParamError, match="n_end <= 10"):
            Annealer(tissue, (4.0, 4.0, 2.0), Params(n_end=20, steps=100, init_tree=init))


# ------------------------------------------------------------------ unwritable outputs


@pytest.fixture
def run_dir(tmp_path) -> Path:
    """A small run directory: a 5-terminal tree.csv, its tissue and params."""
    parent = np.array([-1, 0, 1, 1, 2, 2, 3, 3, 4, 4])
    flow = np.array([100.0, 100, 60, 40, 35, 25, 20, 20, 20, 15])
    xyz = np.array(
        [[0, 0, 0], [0, 0, 10], [10, 0, 20], [-10, 0, 20], [15, 0, 30], [10, 5, 28]]
        + [[-15, 0, 30], [-10, -5, 30], [20, 0, 35], [15, 5, 37]],
        dtype=float,
    )
    tree = VascularTree(xyz, parent, 1.5 * (flow / 100.0) ** (1 / 3.2), flow, name="T4")
    d = tmp_path / "run"
    d.mkdir()
    write_tree_csv(tree, d / "tree.csv")
    lab = np.ones((25, 8, 25), np.uint8)
    lab[8:17, 2:6, 8:17] = 2
    aff = np.diag([2.0, 2.0, 2.0, 1.0])
    aff[:3, 3] = (-24.0, -8.0, -4.0)
    write_label_nifti(d / "tissue.nii.gz", lab, aff)
    (d / "params.toml").write_text("[params]\nq_grey_per_s = 0.0109\nq_white_per_s = 0.00357\n")
    return d


COMMANDS = {
    "analyse": ["--reference", "none", "--no-figures"],
    "export": ["--formats", "swc,treecsv,vtp,csv,pov,nifti"],
}


def _savo(cmd, run_dir, out, capsys) -> tuple[int, str]:
    code = main([cmd, str(run_dir), "--out", str(out), *COMMANDS[cmd]])
    return code, capsys.readouterr().err


@pytest.mark.parametrize("cmd", COMMANDS)
def test_an_existing_file_as_out_is_one_line_naming_it(cmd, run_dir, tmp_path, capsys):
    f = tmp_path / "results.txt"
    f.write_text("not a folder")
    code, err = _savo(cmd, run_dir, f, capsys)
    assert code != 0
    line = _one_error_line(err, f"savo {cmd}: error: ")
    assert f"{f} is an existing file, not a folder" in line and "give --out a folder" in line
    assert f.read_text() == "not a folder"
    # a file further up the path
    code, err = _savo(cmd, run_dir, f / "sub", capsys)
    assert code != 0
    line = _one_error_line(err, f"savo {cmd}: error: ")
    assert f"{f} is a file, not a folder, so {f / 'sub'} cannot be made" in line


def _read_only_place(tmp_path) -> Path:
    """A folder path that cannot be created or written, meaningful as root too: as root
    (chmod does not stop root) a path under /sys, whose kernel refuses new entries."""
    if os.geteuid() != 0:
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o555)
        return ro / "out"
    return Path("/sys/savo-test-out")


@pytest.mark.parametrize("cmd", COMMANDS)
def test_a_read_only_out_is_one_line_naming_it(cmd, run_dir, tmp_path, capsys):
    out = _read_only_place(tmp_path)
    try:
        code, err = _savo(cmd, run_dir, out, capsys)
    finally:
        if out.parent != Path("/sys"):
            out.parent.chmod(0o755)
    assert code != 0
    line = _one_error_line(err, f"savo {cmd}: error: ")
    assert str(out) in line and "choose an --out folder you can write to" in line


# the writer of each command that the tests make fail, and the file it writes
WRITERS = {
    "analyse": ("savo_gui.commands.analyse.write_vtp", "tree.vtp"),
    "export": ("savo_gui.io.export.write_vtp", "run.vtp"),  # savo export writes via io.export
}


def _failing(exc):
    def write(path, *args, **kwargs):
        Path(path).write_bytes(b"partial")
        raise exc(path)

    return write


@pytest.mark.parametrize("cmd", COMMANDS)
def test_a_read_only_file_system_met_while_writing_is_one_line(
    cmd, run_dir, tmp_path, monkeypatch, capsys
):
    target, name = WRITERS[cmd]
    monkeypatch.setattr(
        target, _failing(lambda p: OSError(errno.EROFS, "Read-only file system", str(p)))
    )
    code, err = _savo(cmd, run_dir, tmp_path / "o", capsys)
    assert code != 0
    line = _one_error_line(err, f"savo {cmd}: error: ")
    assert name in line and "Read-only file system" in line and "you can write to" in line


@pytest.mark.parametrize("cmd", COMMANDS)
def test_a_full_disk_is_one_line_naming_the_path_and_the_space_needed(
    cmd, run_dir, tmp_path, monkeypatch, capsys
):
    target, name = WRITERS[cmd]
    # a write() on a full disk: an OSError without a file name
    monkeypatch.setattr(
        target, _failing(lambda p: OSError(errno.ENOSPC, "No space left on device"))
    )
    out = tmp_path / "o"
    code, err = _savo(cmd, run_dir, out, capsys)
    assert code != 0
    line = _one_error_line(err, f"savo {cmd}: error: ")
    assert "is full" in line and str(out) in line and name in line
    assert "free some space" in line and " MB" in line
    assert "the outputs need about" in line
