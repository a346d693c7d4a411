"""The one export path: a tree to SWC, tree.csv, VTP, segment/order CSV, POV-Ray and NIfTI.

``savo export`` and the desktop application's Export menu both call :func:`export_tree`, so
the same tree gives the same files with the same arrays whichever wrote them
(``tests/io/test_one_export.py`` compares them).

>>> res = export_tree(tree, out / "tree", ["vtp", "csv"], tissue=tissue)
>>> res.paths
[.../tree.vtp, .../tree_segments.csv, .../tree_orders.csv]
"""

from __future__ import annotations

from collections.abc import Iterable
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

from ..analysis.morphometry import Morphometry, morphometry
from ..analysis.territories import (
    Territories,
    TerritoryMap,
    label_tissue,
    mirror_label_volume,
    split_territories,
)
from ..core.params import Params
from ..model.tree import VascularTree
from .morphometry_csv import write_orders_csv, write_segments_csv
from .povray import PovScene, write_povray_scene
from .swc import write_swc
from .treecsv import write_tree_csv
from .trees import write_label_nifti
from .vtp import write_vtp

__all__ = ["EXPORT_FORMATS", "ExportResult", "export_tree", "naming", "safe_stem", "suffixes"]

#: every format, in the order they are written
EXPORT_FORMATS = ("swc", "treecsv", "vtp", "csv", "pov", "nifti")

#: what each format adds to the stem
_SUFFIXES = {
    "swc": (".swc",),
    "treecsv": (".tree.csv",),
    "vtp": (".vtp",),
    "csv": ("_segments.csv", "_orders.csv"),
    "pov": (".pov", ".ini"),
    "nifti": ("_territories.nii.gz",),
}


def suffixes(fmt: str) -> tuple[str, ...]:
    """The endings a format's files get after the stem (``"csv"``: two files)."""
    return _SUFFIXES[fmt]


def safe_stem(name: str) -> str:
    """A tree's name as a file name stem: letters, digits, ``.``, ``_`` and ``-`` kept, any
    other character ``_`` (``savo export``'s default names and the GUI's Export all)."""
    return "".join(c if c.isalnum() or c in "._-" else "_" for c in name) or "tree"


@dataclass
class ExportResult:
    """What :func:`export_tree` wrote and computed on the way."""

    paths: list[Path] = field(default_factory=list)
    morphometry: Morphometry | None = None
    territories: Territories | None = None
    territory_map: TerritoryMap | None = None
    scene: PovScene | None = None
    #: formats asked for but not written, with the reason (e.g. no tissue for NIfTI)
    skipped: dict[str, str] = field(default_factory=dict)


@contextmanager
def naming(path):
    """Give an OSError raised inside the block ``path`` as its file name when it has none (a
    ``write()`` on a full disk names no file)."""
    try:
        yield
    except OSError as e:
        if not e.filename:
            e.filename = str(path)
        raise


def export_tree(
    tree: VascularTree,
    stem,
    formats: Iterable[str] = EXPORT_FORMATS,
    *,
    tissue=None,
    q_grey_per_s: float | None = None,
    q_white_per_s: float | None = None,
    territories: int = 3,
    radius: str = "mean",
    percentiles=(25.0, 75.0),
    mirror_plane_x_mm: float | None = None,
    radius_scale: float = 2.0,
    colour_by: str = "territory",
    view: str = "inferior",
    width: int | None = None,
    height: int | None = None,
) -> ExportResult:
    """Write ``tree`` in each of ``formats`` beside ``stem`` (``<stem>.vtp``, ...).

    Parameters
    ----------
    tree : VascularTree
        The model tree (mm, ml/min).
    stem : path-like
        Folder and base name of the files; each format adds its :func:`suffixes`.
    formats : iterable of str
        Any of :data:`EXPORT_FORMATS`.
    tissue : Tissue, optional
        For ``nifti``: the tissue labelled by the territory that supplies each voxel
        (skipped, and said in :attr:`ExportResult.skipped`, without it).
    q_grey_per_s, q_white_per_s : float, optional
        Perfusion (1/s) for the territory volume (the paper's defaults when None).
    territories : int
        Number of sub-territories (the largest subtrees below the root, analysis.md).
    radius : {"mean", "median"}
        How a segment's radius is taken from its compartments.
    mirror_plane_x_mm : float, optional
        Add the reflection about the plane x = this (mm): VTP, POV-Ray and NIfTI.
    radius_scale, colour_by, view, width, height
        POV-Ray scene options (:func:`~savo_gui.io.povray.write_povray_scene`).

    Returns
    -------
    ExportResult

    Raises
    ------
    OSError
        A file could not be written; ``filename`` names it.
    """
    formats = list(formats)
    bad = sorted(set(formats) - set(EXPORT_FORMATS))
    if bad:
        raise ValueError(f"unknown export format(s) {', '.join(bad)}; choose from "
                         f"{', '.join(EXPORT_FORMATS)}")  # fmt: skip
    stem = Path(stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    defaults = Params()
    m = morphometry(tree, radius=radius, percentiles=percentiles)
    terr = split_territories(m.segments, territories)
    res = ExportResult(morphometry=m, territories=terr)
    if tissue is not None and "nifti" in formats:
        res.territory_map = label_tissue(
            terr,
            tissue,
            q_grey_per_s=q_grey_per_s or defaults.q_grey_per_s,
            q_white_per_s=q_white_per_s or defaults.q_white_per_s,
        )

    def at(suffix: str) -> Path:
        return stem.with_name(stem.name + suffix)

    cells = {
        "strahler": m.strahler,
        "ddso": m.ddso.order,
        "mddso": m.mddso.order,
        "territory": terr.segment_label,
    }
    for fmt in formats:
        if fmt == "swc":
            with naming(at(".swc")):
                res.paths.append(Path(write_swc(tree, at(".swc"), comment="SAVO Studio tree")))
        elif fmt == "treecsv":
            with naming(at(".tree.csv")):
                res.paths.append(Path(write_tree_csv(tree, at(".tree.csv"))))
        elif fmt == "vtp":
            with naming(at(".vtp")):
                out = write_vtp(at(".vtp"), m.segments, cells, mirror_plane_x_mm=mirror_plane_x_mm)
                res.paths.append(Path(out))
        elif fmt == "csv":
            with naming(at("_segments.csv")):
                res.paths.append(Path(write_segments_csv(at("_segments.csv"), m.segments, **cells)))
            with naming(at("_orders.csv")):
                res.paths.append(
                    Path(write_orders_csv(at("_orders.csv"), m.table, source=tree.name))
                )
        elif fmt == "pov":
            size = {k: v for k, v in (("width", width), ("height", height)) if v is not None}
            with naming(at(".pov")):
                res.scene = write_povray_scene(
                    at(".pov"),
                    tree,
                    node_label=terr.node_label,
                    k=terr.k,
                    colour_by=colour_by,
                    radius_scale=radius_scale,
                    mirror_plane_x_mm=mirror_plane_x_mm,
                    view=view,
                    **size,
                )
            res.paths += [Path(res.scene.pov_path), Path(res.scene.ini_path)]
        elif fmt == "nifti":
            if res.territory_map is None:
                res.skipped["nifti"] = "no tissue (not a run directory with tissue.nii.gz)"
                continue
            lab, aff = res.territory_map.labels, res.territory_map.affine
            if mirror_plane_x_mm is not None:
                lab, aff = mirror_label_volume(lab, aff, terr.k, mirror_plane_x_mm)
            with naming(at("_territories.nii.gz")):
                res.paths.append(Path(write_label_nifti(at("_territories.nii.gz"), lab, aff)))
    return res
