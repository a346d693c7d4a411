"""Checking a tree's root position against the tissue it is to feed."""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from savo_gui.core.tissue import GREY, WHITE, Tissue

from .errors import GeometryError, InputError, InputWarning

__all__ = ["RootCheck", "check_root", "nearest_tissue_mm", "DEEP_MM", "MAX_GAP_MM"]

#: A root deeper than this inside tissue (distance to the tissue surface) draws a warning.
DEEP_MM = 5.0
#: A root farther than this from every tissue voxel has no tissue within reach: an error.
MAX_GAP_MM = 20.0


@dataclass(frozen=True)
class RootCheck:
    """Where a root sits relative to the tissue.

    Attributes
    ----------
    root_mm : (3,) array
        The root, world RAS mm.
    label : str
        "outside", "grey" or "white": the voxel the root falls in.
    distance_mm : float
        Distance from the root to the nearest tissue voxel centre (0 inside tissue).
    depth_mm : float
        Inside tissue, the distance map value of the root's voxel (distance to the nearest
        non-tissue voxel centre, as ``Tissue.distance_m``); 0 outside.
    nearest_tissue_mm : (3,) array
        The nearest tissue voxel centre.
    warning : str or None
        The warning issued, if any (the root is deep inside tissue).
    """

    root_mm: np.ndarray
    label: str
    distance_mm: float
    depth_mm: float
    nearest_tissue_mm: np.ndarray
    warning: str | None = None


def check_root(
    tissue: Tissue,
    root_mm,
    *,
    deep_mm: float = DEEP_MM,
    max_gap_mm: float = MAX_GAP_MM,
    warn: bool = True,
) -> RootCheck:
    """Check that a root lies where it can feed the tissue, and say how far the tissue is.

    Parameters
    ----------
    tissue : Tissue
        The tissue the tree will supply.
    root_mm : 3 floats
        Root position in world RAS mm (the space of the tissue's affine).
    deep_mm : float
        Warn (:class:`InputWarning`) if the root is more than this deep inside tissue: an
        inlet artery runs on the surface (the paper's roots are at the ICA terminus, in CSF).
    max_gap_mm : float
        Refuse a root with no tissue voxel within this distance: no tissue is within reach.
    warn : bool
        Issue the deep-root warning through :mod:`warnings` (the message is always in
        ``RootCheck.warning``; a GUI may pass False and show it itself).

    Returns
    -------
    RootCheck

    Raises
    ------
    InputError
        The root is not 3 finite numbers.
    GeometryError
        The root lies outside the tissue volume's box, or no tissue is within ``max_gap_mm``.
    """
    r = np.asarray(root_mm, dtype=np.float64).ravel() if _is_numeric(root_mm) else None
    if r is None or r.shape != (3,) or not np.all(np.isfinite(r)):
        raise InputError(f"the root must be 3 finite numbers (x, y, z in mm), got {root_mm!r}")
    where = "(" + ", ".join(f"{v:.1f}" for v in r) + ") mm"
    ijk = tissue.world_mm_to_voxel(r)
    if not tissue.contains_index(ijk):
        lo, hi = tissue.bounds_mm
        box = " .. ".join("(" + ", ".join(f"{v:.1f}" for v in p) + ")" for p in (lo, hi))
        raise GeometryError(
            f"the root {where} lies outside the tissue volume, whose world box is {box} mm; "
            "give it in world (scanner RAS / MNI) mm, not voxel indices",
            tissue.name,
        )
    lab = tissue.label_at_world_mm(r)
    if lab in (GREY, WHITE):
        dist, nearest = 0.0, r.copy()
    else:
        dist, nearest = nearest_tissue_mm(tissue, r)
    if dist > max_gap_mm:
        raise GeometryError(
            f"no tissue is within reach of the root {where}: the nearest tissue voxel is "
            f"{dist:.1f} mm away (more than {max_gap_mm:g} mm); put the root by the tissue it "
            "feeds (e.g. at the ICA terminus)",
            tissue.name,
        )
    depth = 0.0
    msg = None
    if lab in (GREY, WHITE):
        vox = tuple(np.floor(ijk + 0.5).astype(int))
        depth = float(tissue.distance_m[vox] * 1e3)
        if depth > deep_mm:
            msg = (
                f"{tissue.name}: the root {where} lies {depth:.1f} mm deep inside "
                f"{'grey' if lab == GREY else 'white'} matter; inlet arteries run on the "
                "surface (e.g. the ICA terminus, in CSF). Is this the root you meant?"
            )
            if warn:
                warnings.warn(msg, InputWarning, stacklevel=2)
    label = {GREY: "grey", WHITE: "white"}.get(lab, "outside")
    return RootCheck(r, label, dist, depth, nearest, msg)


def nearest_tissue_mm(tissue: Tissue, xyz_mm) -> tuple[float, np.ndarray]:
    """The tissue voxel centre nearest to the world point ``xyz_mm`` and its distance (mm).

    Searches a box of voxels around the point that doubles until it holds a tissue voxel no
    farther than the box's reach, so a point by the tissue costs a few thousand voxels, not
    the whole volume (every click in the GUI checks the root). The box's half-width in
    voxels is the reach over the affine's smallest singular value, so it holds the whole
    ball of that reach for any affine, oblique or sheared.

    Returns ``(inf, [nan, nan, nan])`` for a tissue without tissue voxels.
    """
    p = np.asarray(xyz_mm, dtype=np.float64).reshape(3)
    lin = np.asarray(tissue.affine, dtype=np.float64)[:3, :3]
    sigma = float(np.linalg.svd(lin, compute_uv=False).min())  # mm per voxel, at least
    shape = np.asarray(tissue.shape)
    centre = np.floor(tissue.world_mm_to_voxel(p) + 0.5).astype(int)
    reach = 2.0 * float(np.abs(lin).sum(axis=0).max())  # mm: a couple of voxels to start
    mask = tissue.mask
    while True:
        n = int(np.ceil(reach / sigma)) + 1
        lo, hi = np.maximum(centre - n, 0), np.minimum(centre + n + 1, shape)
        whole = bool(np.all(lo == 0) and np.all(hi == shape))
        if np.all(hi > lo):
            idx = np.argwhere(mask[lo[0] : hi[0], lo[1] : hi[1], lo[2] : hi[2]]) + lo
            if idx.size:
                world = tissue.voxel_to_world_mm(idx)
                d2 = ((world - p) ** 2).sum(axis=1)
                k = int(np.argmin(d2))
                d = float(np.sqrt(d2[k]))
                if d <= reach or whole:
                    return d, world[k]
        if whole:
            return float("inf"), np.full(3, np.nan)
        reach *= 2.0


def _is_numeric(x) -> bool:
    try:
        np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError):
        return False
    return True
