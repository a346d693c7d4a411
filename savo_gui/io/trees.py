"""Open any tree input by path: a run directory, a ``tree.csv`` or an ``.swc`` file.

:func:`read_tree` returns a :class:`~savo_gui.model.tree.VascularTree` whatever the
source; :func:`read_run_directory` also returns the run's tissue (``tissue.nii.gz``) and
parameters (``params.toml``) when present; :func:`expand_tree_inputs` turns command-line
arguments (files, run directories, folders of ``.swc`` files) into a list of tree paths;
:func:`write_label_nifti` saves a label volume (e.g. territories) with the tissue's affine;
:func:`read_reference_trees` reads the BraVa reference trees the comparison uses.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import nibabel as nib
import numpy as np
import tomllib

from savo_gui.analysis.compare import default_reference_dir
from savo_gui.core.tissue import Tissue
from savo_gui.io.swc import read_swc
from savo_gui.io.treecsv import read_forest, read_tree_csv
from savo_gui.model.forest import Forest, Inlet
from savo_gui.model.tree import VascularTree

from ..core.atomic import atomic_path

__all__ = [
    "RunDirectory",
    "read_tree",
    "read_reference_trees",
    "read_run_directory",
    "read_tissue_nifti",
    "write_label_nifti",
    "expand_tree_inputs",
    "TreeInputError",
]


class TreeInputError(ValueError):
    """A path is not a tree input; the message says what was expected."""


def is_run_directory(path: Path) -> bool:
    return path.is_dir() and (path / "tree.csv").is_file()


def read_tree(path: str | os.PathLike, name: str | None = None, root_mm=None) -> VascularTree:
    """Read a tree from a run directory, a ``tree.csv``, an ``.swc`` or a ``.vtp`` file
    (``root_mm``: a VTP's root, :func:`savo_gui.io.vtp.read_vtp`)."""
    p = Path(path)
    if p.is_dir():
        if not is_run_directory(p):
            raise TreeInputError(f"{p}: a directory must be a run directory holding tree.csv")
        return read_tree_csv(p / "tree.csv", name=name or p.name)
    if p.suffix.lower() == ".swc":
        return read_swc(p, name=name)
    if p.suffix.lower() == ".csv":
        return read_tree_csv(p, name=name)
    if p.suffix.lower() == ".vtp":
        from .vtp import read_vtp

        return read_vtp(p, root_mm=root_mm, name=name)
    if not p.exists():
        raise TreeInputError(f"{p}: no such file or directory")
    raise TreeInputError(f"{p}: not a tree (expected a run directory, tree.csv, .swc or .vtp file)")


def read_reference_trees(directory: str | os.PathLike | None = None) -> list[VascularTree]:
    """Every ``*.swc`` in ``directory`` (default
    :func:`~savo_gui.analysis.compare.default_reference_dir`: all BraVa subjects), sorted by
    name, for :func:`~savo_gui.analysis.compare.analyse_reference_set`."""
    d = default_reference_dir() if directory is None else Path(directory)
    if d is None or not d.is_dir():
        raise FileNotFoundError(
            "no reference trees: set SAVO_BRAVA_DIR to a folder of BraVa .swc files "
            "(e.g. shared/data/brava/CNG) or pass the trees explicitly"
        )
    files = sorted(d.glob("*.swc"))
    if not files:
        raise FileNotFoundError(f"{d}: no .swc files")
    return [read_swc(f) for f in files]


def read_tissue_nifti(path: str | os.PathLike, name: str | None = None) -> Tissue:
    """A label NIfTI (0 outside, 1 grey, 2 white) as a :class:`Tissue` with its affine."""
    p = Path(path)
    img = nib.load(str(p))
    data = np.asarray(img.dataobj)
    if data.ndim == 4 and data.shape[3] == 1:
        data = data[..., 0]
    return Tissue(np.rint(data).astype(np.int16), img.affine, name=name or p.name)


def write_label_nifti(path: str | os.PathLike, labels: np.ndarray, affine: np.ndarray) -> Path:
    """Save an integer label volume as NIfTI-1 with ``affine`` as both qform and sform
    (uint8 if the labels fit, else int16)."""
    p = Path(path)
    lab = np.asarray(labels)
    dtype = np.uint8 if lab.min() >= 0 and lab.max() <= 255 else np.int16
    img = nib.Nifti1Image(lab.astype(dtype), np.asarray(affine, dtype=np.float64))
    img.set_qform(img.affine, code=1)
    img.set_sform(img.affine, code=1)
    img.header.set_xyzt_units("mm")
    with atomic_path(p) as tmp:
        nib.save(img, str(tmp))
    return p


@dataclass
class RunDirectory:
    """A run directory's forest (one tree per inlet), tissue (None if absent) and
    ``params.toml`` tables."""

    path: Path
    forest: Forest
    tissue: Tissue | None
    params: dict = field(default_factory=dict)
    run: dict = field(default_factory=dict)

    @property
    def tree(self) -> VascularTree:
        """The tree of a one-inlet run (a ``TreeError`` naming the inlets for several)."""
        return self.forest.only_tree()

    def q_per_s(self) -> tuple[float, float]:
        """(q_grey, q_white) used by the run, defaulting to the paper's values."""
        return (
            float(self.params.get("q_grey_per_s", 10.9e-3)),
            float(self.params.get("q_white_per_s", 3.57e-3)),
        )


def read_run_directory(path: str | os.PathLike) -> RunDirectory:
    """Read ``tree.csv`` (as a forest: the inlets of ``params.toml``'s ``[[inlets]]`` when it
    lists them) and, when present, ``tissue.nii.gz`` and ``params.toml``."""
    p = Path(path)
    if not is_run_directory(p):
        raise TreeInputError(f"{p}: not a run directory (no tree.csv)")
    params, run, inlets = {}, {}, None
    if (p / "params.toml").is_file():
        with open(p / "params.toml", "rb") as fh:
            doc = tomllib.load(fh)
        params = dict(doc.get("params", {}))
        run = dict(doc.get("run", {}))
        if doc.get("inlets"):
            inlets = [Inlet.from_dict(d) for d in doc["inlets"]]
    forest = read_forest(p / "tree.csv", name=p.name, inlets=inlets)
    tissue = None
    for cand in ("tissue.nii.gz", "tissue.nii"):
        if (p / cand).is_file():
            tissue = read_tissue_nifti(p / cand, name=f"{p.name}/{cand}")
            break
    return RunDirectory(p, forest, tissue, params, run)


def expand_tree_inputs(paths) -> list[Path]:
    """Files and run directories as given; a folder that is not a run directory stands for
    the ``.swc`` files in it (sorted)."""
    out: list[Path] = []
    for a in paths:
        p = Path(a)
        if p.is_dir() and not is_run_directory(p):
            swc = sorted(q for q in p.iterdir() if q.suffix.lower() == ".swc")
            if not swc:
                raise TreeInputError(f"{p}: neither a run directory nor a folder of .swc files")
            out.extend(swc)
        elif p.exists():
            out.append(p)
        else:
            raise TreeInputError(f"{p}: no such file or directory")
    return out
