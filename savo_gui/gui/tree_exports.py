"""Writing the current tree to files, through the same io/analysis functions as ``savo export``.

No Qt here. Each function takes the model tree (:class:`~savo_gui.model.tree.VascularTree`,
as ``Annealer.best_tree()`` and ``RunDirectory.read_tree()`` give it) and returns the paths it
wrote. Territories are k = 3 (:func:`~savo_gui.analysis.territories.split_territories`).
"""

from __future__ import annotations

from pathlib import Path

from savo_gui.analysis.morphometry import morphometry
from savo_gui.analysis.territories import label_tissue, split_territories
from savo_gui.io.morphometry_csv import write_orders_csv, write_segments_csv
from savo_gui.io.povray import write_povray_scene
from savo_gui.io.swc import write_swc
from savo_gui.io.trees import write_label_nifti
from savo_gui.io.vtp import write_vtp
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
    terr = split_territories(vt.segments(), k=N_TERRITORIES)
    scene = write_povray_scene(
        _stem(path).with_suffix(".pov"),
        vt,
        node_label=terr.node_label,
        k=N_TERRITORIES,
        colour_by=colour_by,
        radius_scale=radius_scale,
        mirror_plane_x_mm=mirror_plane_x_mm,
        view=view,
    )
    return [scene.pov_path, scene.ini_path]


def export_morphometry_csv(vt: VascularTree, path) -> list[Path]:
    """``<stem>_segments.csv`` (one row per segment) and ``<stem>_orders.csv`` (per MDDSO)."""
    m = morphometry(vt)
    terr = split_territories(m.segments, k=N_TERRITORIES)
    stem = _stem(path)
    seg_path = write_segments_csv(
        stem.with_name(stem.name + "_segments.csv"),
        m.segments,
        strahler=m.strahler,
        mddso=m.mddso.order,
        ddso=m.ddso.order,
        territory=terr.segment_label,
    )
    ord_path = write_orders_csv(stem.with_name(stem.name + "_orders.csv"), m.table, source=vt.name)
    return [seg_path, ord_path]


def export_vtp(vt: VascularTree, path, *, mirror_plane_x_mm=None) -> list[Path]:
    m = morphometry(vt)
    terr = split_territories(m.segments, k=N_TERRITORIES)
    cells = {"strahler": m.strahler, "mddso": m.mddso.order, "territory": terr.segment_label}
    out = write_vtp(
        _stem(path).with_suffix(".vtp"), m.segments, cells, mirror_plane_x_mm=mirror_plane_x_mm
    )
    return [Path(out)]


def export_swc(vt: VascularTree, path) -> list[Path]:
    return [Path(write_swc(vt, _stem(path).with_suffix(".swc"), comment="SAVO Studio tree"))]


def export_territory_nifti(vt: VascularTree, tissue, params, path) -> list[Path]:
    """Tissue voxels labelled 0 outside, 1..3 by the territory supplying them."""
    terr = split_territories(vt.segments(), k=N_TERRITORIES)
    tmap = label_tissue(
        terr, tissue, q_grey_per_s=params.q_grey_per_s, q_white_per_s=params.q_white_per_s
    )
    p = Path(path)
    if not p.name.endswith((".nii", ".nii.gz")):
        p = p.with_name(p.name + ".nii.gz")
    return [Path(write_label_nifti(p, tmap.labels, tissue.affine))]
