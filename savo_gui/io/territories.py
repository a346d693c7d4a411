"""Territory volumes with the label tables that ITK-SNAP, FSLeyes and 3D Slicer read.

:func:`write_territories` is what a run directory (and ``savo analyse``) writes:
``territories.nii.gz``, each tissue voxel labelled by the inlet feeding it (label k + 1 =
``forest.inlets[k]``, 0 outside tissue), and beside it the names and colours of its labels
(the inlets' colours, :func:`~savo_gui.model.forest.inlet_colour`) in three formats:

* ``territories_itksnap.txt``: ITK-SNAP's label description file (Segmentation > Import
  Label Descriptions): ``IDX R G B A VIS MSH "LABEL"``, colours 0..255, alpha 0..1;
* ``territories.lut``: an FSLeyes lookup table (the lookup table panel's Load): ``label r g b
  name``, colours 0..1, labels ascending, no 0;
* ``territories.ctbl``: a 3D Slicer color table (drag it in with the volume, then choose it
  as the label map's colour node): ``# Color table file`` header, ``index name R G B A``,
  0..255, spaces in names as underscores (Slicer's rule).

:func:`write_labelled_volume` writes any label volume with its tables (the named territories
of ``savo analyse`` and ``savo export`` use it too). Every file is written atomically
(``core.atomic``), the tables first and the volume last, so a reader that finds the volume
finds its tables.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

from ..analysis.territories import Q_GREY_PER_S, Q_WHITE_PER_S
from ..analysis.territories_anatomy import territory_name_colour
from ..analysis.territories_forest import ForestTerritories, forest_territories
from ..core.atomic import atomic_write_text
from ..core.tissue import Tissue
from ..model.forest import Forest, inlet_colours
from .trees import write_label_nifti

__all__ = [
    "LABEL_TABLE_FORMATS",
    "TERRITORIES_FILE",
    "TerritoryFiles",
    "label_table_paths",
    "write_label_tables",
    "write_labelled_volume",
    "inlet_label_table",
    "named_label_table",
    "write_territories",
    "write_forest_territories",
]

#: the run directory's territory volume
TERRITORIES_FILE = "territories.nii.gz"
#: label table format -> what replaces ``.nii.gz`` in the volume's name
LABEL_TABLE_FORMATS = {"itksnap": "_itksnap.txt", "fsleyes": ".lut", "slicer": ".ctbl"}


def label_table_paths(volume_path) -> dict[str, Path]:
    """The label tables beside a ``.nii.gz`` (or ``.nii``) volume, by format."""
    p = Path(volume_path)
    base = p.name.removesuffix(".gz").removesuffix(".nii")
    return {fmt: p.with_name(base + end) for fmt, end in LABEL_TABLE_FORMATS.items()}


def _rgb255(c) -> tuple[int, int, int]:
    return tuple(int(round(255 * float(v))) for v in c)


def _itksnap(names, colours) -> str:
    lines = [
        "################################################",
        "# ITK-SnAP Label Description File",
        "# written by SAVO Studio: perfusion territories",
        "# File format: ",
        "# IDX   -R-  -G-  -B-  -A--  VIS MSH  LABEL",
        "# Fields: ",
        "#    IDX:   Zero-based index ",
        "#    -R-:   Red color component (0..255)",
        "#    -G-:   Green color component (0..255)",
        "#    -B-:   Blue color component (0..255)",
        "#    -A-:   Label transparency (0.00 .. 1.00)",
        "#    VIS:   Label visibility (0 or 1)",
        "#    MSH:   Label mesh visibility (0 or 1)",
        "#  LABEL:   Label description ",
        "################################################",
        '    0     0    0    0        0  0  0    "Clear Label"',
    ]
    for v, (name, c) in enumerate(zip(names, colours), start=1):
        r, g, b = _rgb255(c)
        lines.append(f'{v:>5} {r:>5} {g:>4} {b:>4}        1  1  1    "{name}"')
    return "\n".join(lines) + "\n"


def _fsleyes(names, colours) -> str:
    return "".join(
        f"{v} {c[0]:.6f} {c[1]:.6f} {c[2]:.6f} {name}\n"
        for v, (name, c) in enumerate(zip(names, colours), start=1)
    )


def _slicer(names, colours, path: Path) -> str:
    lines = [f"# Color table file {path.name}", f"# {len(names) + 1} values"]
    lines.append("0 Background 0 0 0 0")
    for v, (name, c) in enumerate(zip(names, colours), start=1):
        r, g, b = _rgb255(c)
        lines.append(f"{v} {'_'.join(name.split())} {r} {g} {b} 255")
    return "\n".join(lines) + "\n"


def write_label_tables(volume_path, names, colours) -> list[Path]:
    """Write the three label tables of a volume whose label v (1..n) is ``names[v - 1]`` in
    ``colours[v - 1]`` (RGB 0..1); label 0 is the background. Returns their paths."""
    names = [str(n) for n in names]
    colours = [tuple(float(x) for x in c) for c in colours]
    if len(names) != len(colours):
        raise ValueError(f"{len(names)} names but {len(colours)} colours")
    for n in names:
        if '"' in n or "\n" in n or not n.strip():
            raise ValueError(f"label name {n!r} cannot be written (empty, or a quote/line break)")
    paths = label_table_paths(volume_path)
    atomic_write_text(paths["itksnap"], _itksnap(names, colours))
    atomic_write_text(paths["fsleyes"], _fsleyes(names, colours))
    atomic_write_text(paths["slicer"], _slicer(names, colours, paths["slicer"]))
    return [paths[f] for f in LABEL_TABLE_FORMATS]


def write_labelled_volume(path, labels, affine, names, colours) -> list[Path]:
    """The label tables, then the volume (NIfTI, the affine as qform and sform): the volume's
    path first in the returned list."""
    tables = write_label_tables(path, names, colours)
    return [Path(write_label_nifti(path, labels, affine)), *tables]


def inlet_label_table(forest: Forest) -> tuple[list[str], list[tuple]]:
    """Names and colours of the inlet labels 1..K (the inlets' own colours)."""
    return list(forest.names), inlet_colours(forest.names)


def named_label_table(ft: ForestTerritories) -> tuple[list[str], list[tuple]]:
    """Names and colours of the named-territory labels 1..M (colour by anatomical name)."""
    names = ft.names
    return names, [territory_name_colour(n, j) for j, n in enumerate(names)]


@dataclass
class TerritoryFiles:
    """What :func:`write_territories` wrote, and the territories it computed."""

    paths: list[Path]
    territories: ForestTerritories
    extra: dict = field(default_factory=dict)


def write_forest_territories(path, ft: ForestTerritories, *, named: bool = False) -> list[Path]:
    """Write ``ft``'s inlet labels (or, ``named``, its named territories) as ``path`` with the
    three label tables."""
    if not ft.has_tissue:
        raise ValueError("no tissue: the territories have no voxels to write")
    if named:
        names, colours = named_label_table(ft)
        return write_labelled_volume(path, ft.named_labels(), ft.affine, names, colours)
    names, colours = inlet_label_table(ft.forest)
    return write_labelled_volume(path, ft.inlet_labels, ft.affine, names, colours)


def write_territories(
    directory: str | os.PathLike,
    tissue: Tissue,
    forest: Forest,
    *,
    q_grey_per_s: float = Q_GREY_PER_S,
    q_white_per_s: float = Q_WHITE_PER_S,
) -> TerritoryFiles:
    """Write a run directory's ``territories.nii.gz`` (voxels labelled by inlet) and its three
    label tables into ``directory``.

    Parameters
    ----------
    directory : path-like
        The run directory (it must exist).
    tissue : Tissue
        The tissue annealed (its affine is the volume's).
    forest : Forest
        The forest (e.g. ``Annealer.best_forest()``, or ``Forest.single(tree)``).
    q_grey_per_s, q_white_per_s : float
        The run's perfusion (``Params``), for the supply spheres.

    Returns
    -------
    TerritoryFiles
        The paths (the volume first) and the :class:`ForestTerritories` computed.

    Raises
    ------
    OSError
        A file could not be written (each file is replaced atomically: the old one stays).
    """
    d = Path(directory)
    ft = forest_territories(forest, tissue, q_grey_per_s=q_grey_per_s, q_white_per_s=q_white_per_s)
    return TerritoryFiles(write_forest_territories(d / TERRITORIES_FILE, ft), ft)
