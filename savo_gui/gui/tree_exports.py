"""Writing the current tree to files, through the same io/analysis functions as ``savo export``.

No Qt here. Each function takes the model tree (:class:`~savo_gui.model.tree.VascularTree`,
as ``Annealer.best_tree()`` and ``RunDirectory.read_tree()`` give it), the file name the user
typed, and returns the paths it wrote. A typed name that ends in the format's suffix (in any
case) is kept exactly; one without gets the suffix appended (:func:`typed_path`). Territories
are k = 3 (:func:`~savo_gui.analysis.territories.split_territories`).

:func:`run_exports` runs several exports one after the other (Export > Export all, in a worker
thread), each on its own: one that fails is reported and the others are still written.
"""

from __future__ import annotations

import gzip
import os
import shutil
import tempfile
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

from savo_gui.core.atomic import atomic_path
from savo_gui.io.export import export_tree
from savo_gui.io.povray import PovScene
from savo_gui.model.tree import VascularTree

from .tree_colours import N_TERRITORIES

__all__ = [
    "typed_path",
    "write_povray",
    "export_povray",
    "export_morphometry_csv",
    "export_vtp",
    "export_swc",
    "export_tree_csv",
    "export_territory_nifti",
    "ExportStep",
    "run_exports",
]

_TEMP_PREFIX = ".savo-export-"


def typed_path(path, suffixes: Iterable[str]) -> Path:
    """The file the user named: ``path`` itself when its name ends in one of ``suffixes``
    (ignoring case), else ``path`` with the first suffix appended (``"my tree"`` ->
    ``"my tree.swc"``, ``"v2.final"`` -> ``"v2.final.swc"``)."""
    p, suffixes = Path(path), tuple(suffixes)
    if p.name.lower().endswith(tuple(s.lower() for s in suffixes)):
        return p
    return p.with_name(p.name + suffixes[0])


def _stem(path, suffix: str) -> Path:
    """The stem of a format that writes several files beside it (POV-Ray, CSV)."""
    p = typed_path(path, (suffix,))
    return p.with_name(p.name[: -len(suffix)])


def _export_as(vt: VascularTree, target: Path, fmt: str, **kw) -> list[Path]:
    """Write ``fmt`` (a one-file format) as exactly ``target``: :func:`export_tree` writes it
    in a temporary folder beside ``target``, whence it is renamed (decompressed for a
    ``.nii`` target, which export_tree writes as ``.nii.gz``)."""
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(prefix=_TEMP_PREFIX, dir=target.parent) as tmp:
            res = export_tree(vt, Path(tmp) / "export", [fmt], territories=N_TERRITORIES, **kw)
            if not res.paths:
                why = res.skipped.get(fmt, "nothing to write")
                raise ValueError(f"{target}: not written ({why})")
            if len(res.paths) > 1:  # a forest: one file per inlet, or a volume and its tables
                return _move_all(res.paths, target)
            (src,) = res.paths
            if target.name.lower().endswith(".nii") and src.name.endswith(".gz"):
                with gzip.open(src, "rb") as fin, atomic_path(target) as tmp_out:
                    with open(tmp_out, "wb") as fout:
                        shutil.copyfileobj(fin, fout)
            else:
                os.replace(src, target)
    except OSError as e:  # name the file the user asked for, not the temporary one
        if not e.filename or _TEMP_PREFIX in str(e.filename):
            e.filename = str(target)
        raise
    return [target]


def _move_all(paths, target: Path) -> list[Path]:
    """Several files written as ``export...`` in a temporary folder, renamed beside
    ``target`` with its stem in place of ``export`` (``brain.swc`` -> ``brain_ICA-L.swc``,
    ``brain_BA.swc``; a label volume keeps its tables beside it)."""
    name = target.name
    for suf in (".nii.gz", ".tree.csv", ".nii", ".swc", ".vtp", ".csv"):
        if name.lower().endswith(suf):
            name = name[: -len(suf)]
            break
    out = []
    for src in paths:
        dest = target.with_name(name + src.name[len("export") :])
        os.replace(src, dest)
        out.append(dest)
    return out


def write_povray(
    vt: VascularTree,
    path,
    *,
    radius_scale: float = 2.0,
    mirror_plane_x_mm=None,
    colour_by: str = "territory",
    view: str = "inferior",
    width: int | None = None,
    height: int | None = None,
    legend: bool = False,
) -> PovScene:
    """``<stem>.pov`` and ``<stem>.ini`` (``povray <stem>.ini`` renders ``<stem>.png``);
    ``legend`` adds the colour key, anatomical directions and scale bar (as
    ``savo export --render``)."""
    res = export_tree(
        vt, _stem(path, ".pov"), ["pov"], territories=N_TERRITORIES, radius_scale=radius_scale,
        mirror_plane_x_mm=mirror_plane_x_mm, colour_by=colour_by, view=view, width=width,
        height=height, legend=legend,
    )  # fmt: skip
    return res.scene


def export_povray(vt: VascularTree, path, **kw) -> list[Path]:
    """``<stem>.pov`` and ``<stem>.ini`` (options: :func:`write_povray`)."""
    scene = write_povray(vt, path, **kw)
    return [Path(scene.pov_path), Path(scene.ini_path)]


def export_morphometry_csv(vt: VascularTree, path) -> list[Path]:
    """``<stem>_segments.csv`` (one row per segment) and ``<stem>_orders.csv`` (per MDDSO)."""
    return export_tree(vt, _stem(path, ".csv"), ["csv"], territories=N_TERRITORIES).paths


def export_vtp(vt: VascularTree, path, *, mirror_plane_x_mm=None) -> list[Path]:
    return _export_as(vt, typed_path(path, (".vtp",)), "vtp", mirror_plane_x_mm=mirror_plane_x_mm)


def export_swc(vt: VascularTree, path) -> list[Path]:
    return _export_as(vt, typed_path(path, (".swc",)), "swc")


def export_tree_csv(vt: VascularTree, path) -> list[Path]:
    """The tree as a run directory's ``tree.csv`` (mm, ml/min)."""
    return _export_as(vt, typed_path(path, (".csv",)), "treecsv")


def export_territory_nifti(vt: VascularTree, tissue, params, path, *, mirror_plane_x_mm=None):
    """Tissue voxels labelled 0 outside, 1..3 by the territory supplying them."""
    return _export_as(
        vt,
        typed_path(path, (".nii.gz", ".nii")),
        "nifti",
        tissue=tissue,
        q_grey_per_s=params.q_grey_per_s,
        q_white_per_s=params.q_white_per_s,
        mirror_plane_x_mm=mirror_plane_x_mm,
    )


@dataclass
class ExportStep:
    """One export of :func:`run_exports`: what it is (menu words), what it wrote, or why
    not."""

    label: str
    paths: list[Path] = field(default_factory=list)
    error: BaseException | None = None


def run_exports(jobs: Iterable[tuple[str, Callable[[], list[Path]]]]) -> Iterator[ExportStep]:
    """Run each ``(label, job)`` in turn and yield its :class:`ExportStep`; an export that
    raises is yielded with its error and the next one still runs."""
    for label, job in jobs:
        try:
            paths = job()
        except Exception as e:  # kept in its step: the others are still written
            yield ExportStep(label, error=e)
        else:
            yield ExportStep(label, list(paths))
