"""Writing the current tree to files, through the same io/analysis functions as ``savo export``.

No Qt here. Each function takes the model tree (:class:`~savo_gui.model.tree.VascularTree`,
as ``Annealer.best_tree()`` and ``RunDirectory.read_tree()`` give it) and returns the paths it
wrote. Territories are k = 3 (:func:`~savo_gui.analysis.territories.split_territories`).
"""

from __future__ import annotations

from pathlib import Path

from savo_gui.io.export import export_tree
from savo_gui.model.tree import VascularTree

from .tree_colours import N_TERRITORIES

__all__ = [
    "export_povray",
    "export_morphometry_csv",
    "export_vtp",
    "export_swc",
    "export_territory_nifti",
]


def _stem(path) -> Path:
    p = Path(path)
    for suf in (".csv", ".pov", ".vtp", ".swc", ".nii.gz", ".nii"):
        if p.name.endswith(suf):
            return p.with_name(p.name[: -len(suf)])
    return p


def _export(vt: VascularTree, path, fmt: str, **kw) -> list[Path]:
    return export_tree(vt, _stem(path), [fmt], territories=N_TERRITORIES, **kw).paths


def export_povray(
    vt: VascularTree,
    path,
    *,
    radius_scale: float = 2.0,
    mirror_plane_x_mm=None,
    colour_by: str = "territory",
    view: str = "inferior",
) -> list[Path]:
    """``<stem>.pov`` and ``<stem>.ini`` (render with ``povray <stem>.ini``)."""
    return _export(
        vt, path, "pov", radius_scale=radius_scale, mirror_plane_x_mm=mirror_plane_x_mm,
        colour_by=colour_by, view=view,
    )  # fmt: skip


def export_morphometry_csv(vt: VascularTree, path) -> list[Path]:
    """``<stem>_segments.csv`` (one row per segment) and ``<stem>_orders.csv`` (per MDDSO)."""
    return _export(vt, path, "csv")


def export_vtp(vt: VascularTree, path, *, mirror_plane_x_mm=None) -> list[Path]:
    return _export(vt, path, "vtp", mirror_plane_x_mm=mirror_plane_x_mm)


def export_swc(vt: VascularTree, path) -> list[Path]:
    return _export(vt, path, "swc")


def export_territory_nifti(vt: VascularTree, tissue, params, path, *, mirror_plane_x_mm=None):
    """Tissue voxels labelled 0 outside, 1..3 by the territory supplying them."""
    p = Path(path)
    if not p.name.endswith((".nii", ".nii.gz")):
        p = p.with_name(p.name + ".nii.gz")
    stem = p.with_name(p.name.removesuffix(".gz").removesuffix(".nii"))
    res = export_tree(
        vt,
        stem.with_name(stem.name + ".tmp-export"),
        ["nifti"],
        tissue=tissue,
        q_grey_per_s=params.q_grey_per_s,
        q_white_per_s=params.q_white_per_s,
        territories=N_TERRITORIES,
        mirror_plane_x_mm=mirror_plane_x_mm,
    )
    res.paths[0].replace(p)  # the file name the user typed
    return [p]
