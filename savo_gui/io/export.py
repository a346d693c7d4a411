"""The one export path: a tree to SWC, tree.csv, VTP, segment/order CSV, POV-Ray and NIfTI.

``savo export`` and the desktop application's Export menu both call :func:`export_tree`, so
the same tree gives the same files with the same arrays whichever wrote them
(``tests/io/test_one_export.py`` compares them).

A :class:`~savo_gui.model.forest.Forest` (several inlets) is exported with its inlets in every
file (``docs/io.md``, "Forests"): tree.csv with the ``inlet`` column; one SWC per inlet
(``<stem>_<inlet>.swc``; one inlet keeps ``<stem>.swc``); one VTP with the ``inlet`` cell and
point array and the inlet and territory names as field data; the segments CSV with an
``inlet`` column and the orders CSV with a table per inlet; the POV-Ray scene with each tree in
its inlet's colour and the inlets named in the legend; and two label volumes with their
ITK-SNAP / FSLeyes / 3D Slicer tables: ``<stem>_territories.nii.gz`` by inlet and
``<stem>_named_territories.nii.gz`` by named territory
(:mod:`~savo_gui.analysis.territories_forest`).

>>> res = export_tree(tree, out / "tree", ["vtp", "csv"], tissue=tissue)
>>> res.paths
[.../tree.vtp, .../tree_segments.csv, .../tree_orders.csv]
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..analysis.morphometry import Morphometry, morphometry
from ..analysis.mri_emulation import R_C_MM, emulate_mri
from ..analysis.territories import (
    Territories,
    TerritoryMap,
    label_tissue,
    mirror_label_volume,
    mirrored_labels,
    split_territories,
)
from ..analysis.territories_anatomy import TRUNK_COLOUR, territory_name_colour
from ..analysis.territories_forest import ForestTerritories, forest_territories
from ..core.params import Params
from ..model.forest import Forest
from ..model.tree import VascularTree, mirror_tree
from .morphometry_csv import write_forest_orders_csv, write_orders_csv, write_segments_csv
from .povray import PovScene, write_povray_scene
from .swc import write_swc
from .territories import inlet_label_table, named_label_table, write_labelled_volume
from .treecsv import write_forest, write_tree_csv
from .trees import write_label_nifti
from .vtp import write_vtp

__all__ = ["EXPORT_FORMATS", "ExportResult", "export_tree", "naming", "safe_stem", "suffixes"]

#: every format, in the order they are written
EXPORT_FORMATS = ("swc", "treecsv", "vtp", "csv", "pov", "nifti")

#: what each format adds to the stem (with a mirror, swc, treecsv and the segments CSV also
#: write the reflected tree to the stem + ``_mirrored``: see :func:`export_tree`)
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
    #: the MRI-emulated tree's morphometry (in the orders CSV), None for a traced tree
    emulated: Morphometry | None = None
    #: formats asked for but not written, with the reason (e.g. no tissue for NIfTI)
    skipped: dict[str, str] = field(default_factory=dict)
    #: a forest's territories (per inlet, named), None for a tree
    forest_territories: ForestTerritories | None = None
    #: a forest's per-tree morphometry, in the order of its inlets
    tree_morphometry: list[Morphometry] = field(default_factory=list)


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
    tree: VascularTree | Forest,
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
    colour_by: str | None = None,
    view: str = "inferior",
    width: int | None = None,
    height: int | None = None,
    legend: bool = False,
    mri_emulation: bool | None = None,
    r_c_mm: float = R_C_MM,
    alias_fraction: float = 0.2,
    seed: int = 0,
    territory_naming: str = "auto",
    territory_names: Mapping | None = None,
) -> ExportResult:
    """Write ``tree`` in each of ``formats`` beside ``stem`` (``<stem>.vtp``, ...).

    Parameters
    ----------
    tree : VascularTree or Forest
        The model tree (mm, ml/min), or a forest (one tree per inlet: see the module's notes).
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
        Add the reflection about the plane x = this (mm): to the VTP, the POV-Ray scene and
        the NIfTI volume in the same file; as a second file ``<stem>_mirrored.swc``,
        ``<stem>_mirrored.tree.csv`` and ``<stem>_mirrored_segments.csv`` (territories
        k+1..2k) for the one-tree formats. The orders CSV is the same for both copies.
    radius_scale, colour_by, view, width, height, legend
        POV-Ray scene options (:func:`~savo_gui.io.povray.write_povray_scene`); colour_by
        None is ``"territory"`` for a tree and ``"inlet"`` for a forest (``"territory"``
        colours a forest by named territory).
    mri_emulation : bool, optional
        Add the MRI-emulated tree's table to the orders CSV (rows ``mri_emulated`` = 1); by
        default for every tree but a traced SWC (which already is MRI), as ``savo analyse``.
    r_c_mm, alias_fraction, seed
        The emulation (:func:`~savo_gui.analysis.mri_emulation.emulate_mri`).
    territory_naming, territory_names
        How a forest's sub-territories are named
        (:func:`~savo_gui.analysis.territories_forest.forest_territories`).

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
    qg = q_grey_per_s or defaults.q_grey_per_s
    qw = q_white_per_s or defaults.q_white_per_s
    if isinstance(tree, Forest):
        return _export_forest(
            tree, stem, formats, tissue=tissue, q=(qg, qw), territories=territories,
            radius=radius, percentiles=percentiles, mirror_plane_x_mm=mirror_plane_x_mm,
            radius_scale=radius_scale, colour_by=colour_by or "inlet", view=view, width=width,
            height=height, legend=legend, mri_emulation=mri_emulation, r_c_mm=r_c_mm,
            alias_fraction=alias_fraction, seed=seed, rule=territory_naming,
            names=territory_names,
        )  # fmt: skip
    colour_by = colour_by or "territory"
    m = morphometry(tree, radius=radius, percentiles=percentiles)
    terr = split_territories(m.segments, territories)
    res = ExportResult(morphometry=m, territories=terr)
    if tissue is not None and "nifti" in formats:
        res.territory_map = label_tissue(terr, tissue, q_grey_per_s=qg, q_white_per_s=qw)

    def at(suffix: str) -> Path:
        return stem.with_name(stem.name + suffix)

    mirrored = None if mirror_plane_x_mm is None else mirror_tree(tree, mirror_plane_x_mm)

    cells = {
        "strahler": m.strahler,
        "ddso": m.ddso.order,
        "mddso": m.mddso.order,
        "territory": terr.segment_label,
    }
    for fmt in formats:
        if fmt == "swc":
            for t, suffix in ((tree, ".swc"), (mirrored, "_mirrored.swc")):
                if t is not None:
                    with naming(at(suffix)):
                        res.paths.append(Path(write_swc(t, at(suffix), comment="SAVO Studio tree")))
        elif fmt == "treecsv":
            for t, suffix in ((tree, ".tree.csv"), (mirrored, "_mirrored.tree.csv")):
                if t is not None:
                    with naming(at(suffix)):
                        res.paths.append(Path(write_tree_csv(t, at(suffix))))
        elif fmt == "vtp":
            with naming(at(".vtp")):
                out = write_vtp(at(".vtp"), m.segments, cells, mirror_plane_x_mm=mirror_plane_x_mm)
                res.paths.append(Path(out))
        elif fmt == "csv":
            with naming(at("_segments.csv")):
                res.paths.append(Path(write_segments_csv(at("_segments.csv"), m.segments, **cells)))
            if mirrored is not None:
                with naming(at("_mirrored_segments.csv")):
                    mcells = dict(cells, territory=mirrored_labels(terr.segment_label, terr.k))
                    path = write_segments_csv(
                        at("_mirrored_segments.csv"), mirrored.segments(radius), **mcells
                    )
                    res.paths.append(Path(path))
            if mri_emulation is None:
                mri_emulation = tree.meta.get("format") != "swc"
            how = ""
            if mri_emulation:
                emu = emulate_mri(tree, r_c_mm, alias_fraction=alias_fraction, rng=seed)
                res.emulated = morphometry(emu, radius=radius, percentiles=percentiles)
                how = f"R_C {r_c_mm:g} mm, alias fraction {alias_fraction:g}, seed {seed}"
            with naming(at("_orders.csv")):
                path = write_orders_csv(
                    at("_orders.csv"),
                    m.table,
                    source=tree.name,
                    emulated=None if res.emulated is None else res.emulated.table,
                    emulation=how,
                )
                res.paths.append(Path(path))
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
                    legend=legend,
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


def _mirror_forest(forest: Forest, plane_x_mm: float) -> Forest:
    inlets = []
    for inl in forest.inlets:
        x, y, z = inl.xyz_mm
        inlets.append(inl.moved((2.0 * plane_x_mm - x, y, z)))
    trees = [mirror_tree(t, plane_x_mm) for t in forest.trees]
    return Forest(inlets, trees, name=f"{forest.name} (mirrored)", meta=dict(forest.meta))


def _node_rgb_by_name(ft: ForestTerritories) -> list:
    """Per tree, each node's colour by the name of its sub-territory (grey trunk)."""
    names = ft.names
    palette = np.array([TRUNK_COLOUR] + [territory_name_colour(n, j) for j, n in enumerate(names)])
    return [palette[ft.node_named_labels(k)] for k in range(ft.forest.n_inlets)]


def _export_forest(
    forest: Forest, stem: Path, formats, *, tissue, q, territories, radius, percentiles,
    mirror_plane_x_mm, radius_scale, colour_by, view, width, height, legend, mri_emulation,
    r_c_mm, alias_fraction, seed, rule, names,
) -> ExportResult:  # fmt: skip
    """:func:`export_tree` of a forest (see the module's notes)."""
    ft = forest_territories(
        forest, tissue, k=territories, radius=radius, q_grey_per_s=q[0], q_white_per_s=q[1],
        naming=rule, names=names,
    )  # fmt: skip
    ms = [morphometry(t, radius=radius, percentiles=percentiles) for t in forest.trees]
    res = ExportResult(forest_territories=ft, tree_morphometry=ms)
    tnames = ft.names
    # each segment's named territory (its label in the named volume; 0 the trunk)
    terr_cells = [ft.segment_named_labels(k) for k in range(forest.n_inlets)]
    cells = {
        "strahler": np.concatenate([m.strahler for m in ms]),
        "ddso": np.concatenate([m.ddso.order for m in ms]),
        "mddso": np.concatenate([m.mddso.order for m in ms]),
        "territory": np.concatenate(terr_cells),
    }
    segs = [m.segments for m in ms]
    plane = mirror_plane_x_mm
    mirrored = None if plane is None else _mirror_forest(forest, plane)
    one = forest.n_inlets == 1

    def at(suffix: str) -> Path:
        return stem.with_name(stem.name + suffix)

    def write(path: Path, fn, *a, **kw):
        with naming(path):
            out = fn(path, *a, **kw)
        res.paths.extend(Path(p) for p in (out if isinstance(out, list) else [out]))

    for fmt in formats:
        if fmt == "swc":
            for f, end in ((forest, ""), (mirrored, "_mirrored")):
                if f is None:
                    continue
                for inl, t in zip(f.inlets, f.trees):
                    suffix = f"{end}.swc" if one else f"_{safe_stem(inl.name)}{end}.swc"
                    comment = f"SAVO Studio tree of inlet {inl.name} of {forest.name}"
                    write(at(suffix), lambda p, t=t, c=comment: write_swc(t, p, comment=c))
        elif fmt == "treecsv":
            for f, suffix in ((forest, ".tree.csv"), (mirrored, "_mirrored.tree.csv")):
                if f is not None:
                    write(at(suffix), write_forest, f)
        elif fmt == "vtp":
            write(
                at(".vtp"), write_vtp, segs, cells, mirror_plane_x_mm=plane,
                inlet_names=forest.names, territory_names=tnames,
            )  # fmt: skip
        elif fmt == "csv":
            write(at("_segments.csv"), write_segments_csv, segs, **cells, inlet_names=forest.names)
            if mirrored is not None:
                mcells = dict(cells, territory=mirrored_labels(cells["territory"], len(tnames)))
                msegs = [t.segments(radius) for t in mirrored.trees]
                write(
                    at("_mirrored_segments.csv"), write_segments_csv, msegs, **mcells,
                    inlet_names=forest.names,
                )  # fmt: skip
            emulate = True if mri_emulation is None else mri_emulation
            how = ""
            rows = []
            for inl, t, m in zip(forest.inlets, forest.trees, ms):
                emu = None
                if emulate:
                    e = emulate_mri(t, r_c_mm, alias_fraction=alias_fraction, rng=seed)
                    emu = morphometry(e, radius=radius, percentiles=percentiles).table
                    how = f"R_C {r_c_mm:g} mm, alias fraction {alias_fraction:g}, seed {seed}"
                rows.append((inl.name, m.table, emu))
            write(at("_orders.csv"), write_forest_orders_csv, rows, source=forest.name,
                  emulation=how)  # fmt: skip
        elif fmt == "pov":
            size = {k: v for k, v in (("width", width), ("height", height)) if v is not None}
            kw = {}
            if colour_by == "territory":
                key = [(n, np.array(territory_name_colour(n, j))) for j, n in enumerate(tnames)]
                kw = {"node_rgb": _node_rgb_by_name(ft), "colour_key": key}
            with naming(at(".pov")):
                res.scene = write_povray_scene(
                    at(".pov"), forest, colour_by=colour_by, radius_scale=radius_scale,
                    mirror_plane_x_mm=plane, view=view, legend=legend, **size, **kw,
                )  # fmt: skip
            res.paths += [Path(res.scene.pov_path), Path(res.scene.ini_path)]
        elif fmt == "nifti":
            if not ft.has_tissue:
                res.skipped["nifti"] = "no tissue (not a run directory with tissue.nii.gz)"
                continue
            for suffix, lab, (lnames, cols) in (
                ("_territories.nii.gz", ft.inlet_labels, inlet_label_table(forest)),
                ("_named_territories.nii.gz", ft.named_labels(), named_label_table(ft)),
            ):
                aff = ft.affine
                if plane is not None:
                    lab, aff = mirror_label_volume(lab, aff, len(lnames), plane)
                    lnames = list(lnames) + [f"{n} (mirror)" for n in lnames]
                    cols = list(cols) + list(cols)
                write(at(suffix), write_labelled_volume, lab, aff, lnames, cols)
    return res
