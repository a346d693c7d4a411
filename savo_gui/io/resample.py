"""Moving volumes between grids: resampling through two affines, grid refinement,
label-preserving downscaling, and cropping to the tissue.

All grids are described by a shape and a voxel -> world (RAS mm) affine; world coordinates are
what is kept, never voxel indices.
"""

from __future__ import annotations

import logging

import numpy as np
from scipy import ndimage, sparse

from savo_gui.core.tissue import GREY, WHITE, Tissue

from .errors import GeometryError, InputError
from .image import Volume, check_affine, grid_bounds_mm

__all__ = [
    "resample_to_grid",
    "refined_grid",
    "downscaled_grid",
    "downscale_labels",
    "label_fractions",
    "crop_to_tissue",
    "describe_volume_change",
]

log = logging.getLogger(__name__)


def resample_to_grid(
    volume: Volume,
    shape,
    affine,
    *,
    order: int = 1,
    cval: float = 0.0,
    name: str | None = None,
    require_overlap: bool = True,
) -> Volume:
    """Sample ``volume`` on another grid through the two affines.

    Target voxel ``t`` takes the value of ``volume`` at world point ``affine @ t``, i.e. at
    source index ``inv(volume.affine) @ affine @ t`` (``scipy.ndimage.affine_transform``).
    The source covers its voxels' boxes (index -0.5 .. n-0.5; ``mode="grid-constant"``):
    beyond its outermost voxel centres it is interpolated towards ``cval``, and a target
    centre on the source grid's edge is not lost to rounding.

    Parameters
    ----------
    volume : Volume
        Source image.
    shape : tuple of 3 int
        Target grid shape.
    affine : (4, 4) array
        Target voxel -> world RAS mm.
    order : int
        Interpolation order: 0 nearest (labels), 1 trilinear (intensities, default).
    cval : float
        Value outside the source grid.
    name : str, optional
        Name of the result (default: the source name).
    require_overlap : bool
        Raise :class:`GeometryError` when no target voxel centre lies inside the source grid.

    Returns
    -------
    Volume
        On the target grid, float32 for ``order >= 1`` (the source dtype for ``order=0``).
        ``meta["coverage"]`` is the fraction of target voxel centres that fell inside the
        source grid.
    """
    shape = tuple(int(s) for s in shape)
    affine = check_affine(affine, name or "target grid")
    m = np.linalg.inv(volume.affine) @ affine
    src = volume.data
    if order >= 1:
        src = src.astype(np.float32, copy=False)
    out = ndimage.affine_transform(
        src,
        m[:3, :3],
        offset=m[:3, 3],
        output_shape=shape,
        order=order,
        mode="grid-constant",
        cval=cval,
        prefilter=False,
    )
    inside = ndimage.affine_transform(
        np.ones(volume.shape, np.uint8),
        m[:3, :3],
        offset=m[:3, 3],
        output_shape=shape,
        order=0,
        mode="grid-constant",
        cval=0,
        prefilter=False,
    )
    coverage = float(inside.mean())
    if require_overlap and coverage == 0.0:
        lo, hi = volume.bounds_mm
        tlo, thi = grid_bounds_mm(shape, affine)
        raise GeometryError(
            f"does not overlap the target grid: its world box is {_box(lo, hi)} mm, the "
            f"target's is {_box(tlo, thi)} mm (different space, or a wrong header?)",
            volume.name,
        )
    meta = dict(volume.meta, coverage=coverage, resampled_from=volume.name)
    return Volume(out, affine, name=name or volume.name, meta=meta)


def _box(lo, hi) -> str:
    return " .. ".join("(" + ", ".join(f"{v:.1f}" for v in p) + ")" for p in (lo, hi))


def refined_grid(shape, affine, factor: int) -> tuple[tuple[int, int, int], np.ndarray]:
    """The grid that splits every voxel of (shape, affine) into ``factor**3`` sub-voxels.

    The refined grid covers exactly the same world box; refined index ``u`` sits at
    coarse continuous index ``(u + 0.5) / factor - 0.5``.
    """
    f = int(factor)
    if f < 1 or f != factor:
        raise InputError(f"the refinement factor must be a whole number >= 1, got {factor!r}")
    step = np.eye(4)
    step[:3, :3] *= 1.0 / f
    step[:3, 3] = (1.0 - f) / (2.0 * f)
    new_shape = tuple(int(s) * f for s in shape[:3])
    return new_shape, np.asarray(affine, dtype=np.float64) @ step


def _voxel_mm_triplet(voxel_mm, source) -> np.ndarray:
    v = np.broadcast_to(np.asarray(voxel_mm, dtype=np.float64), (3,)).copy()
    if not np.all(np.isfinite(v)) or np.any(v <= 0):
        raise InputError(f"the target voxel size must be positive, got {voxel_mm!r} mm", source)
    return v


def downscaled_grid(shape, affine, voxel_mm) -> tuple[tuple[int, int, int], np.ndarray]:
    """The grid of voxel size ``voxel_mm`` (scalar or 3) with the same orientation and corner.

    Each new voxel spans ``s = voxel_mm / old_voxel_mm`` old voxels along each axis; new voxel
    0 starts at the first old voxel's outer corner, and there are ``ceil(n / s)`` new voxels
    along an axis of ``n`` (the last may stick out past the old grid).
    """
    affine = np.asarray(affine, dtype=np.float64)
    old = np.sqrt((affine[:3, :3] ** 2).sum(axis=0))
    s = _voxel_mm_triplet(voxel_mm, "downscale") / old
    n = np.ceil(np.asarray(shape[:3], dtype=np.float64) / s - 1e-9).astype(int)
    step = np.eye(4)
    step[:3, :3] = np.diag(s)
    step[:3, 3] = (s - 1.0) / 2.0
    return tuple(int(v) for v in n), affine @ step


def _overlap_matrix(n_new: int, n_old: int, s: float) -> sparse.csr_matrix:
    """W[a, i] = fraction of new voxel a (length s old voxels) covered by old voxel i."""
    rows, cols, vals = [], [], []
    for a in range(n_new):
        lo, hi = a * s - 0.5, (a + 1) * s - 0.5
        i0 = max(int(np.floor(lo + 0.5)), 0)
        i1 = min(int(np.ceil(hi - 0.5)), n_old - 1)
        for i in range(i0, i1 + 1):
            ov = min(hi, i + 0.5) - max(lo, i - 0.5)
            if ov > 1e-12:
                rows.append(a)
                cols.append(i)
                vals.append(ov / s)
    return sparse.csr_matrix((vals, (rows, cols)), shape=(n_new, n_old))


def _apply_along(w: sparse.csr_matrix, x: np.ndarray, axis: int) -> np.ndarray:
    x = np.moveaxis(x, axis, 0)
    rest = x.shape[1:]
    y = w @ x.reshape(x.shape[0], -1)
    return np.moveaxis(np.asarray(y).reshape((w.shape[0], *rest)), 0, axis)


def label_fractions(tissue: Tissue, voxel_mm) -> tuple[np.ndarray, np.ndarray, tuple, np.ndarray]:
    """Partial-volume fractions of grey and white in each voxel of the downscaled grid.

    Returns ``(f_grey, f_white, shape, affine)``: the fraction of each new voxel's volume that
    is grey (white) in the old labels, computed exactly from the overlap of old and new voxel
    boxes along each axis (the grids share orientation, so the 3-D overlap is the product of
    the 1-D overlaps). Space outside the old grid counts as non-tissue.
    """
    shape, affine = downscaled_grid(tissue.shape, tissue.affine, voxel_mm)
    s = np.sqrt((affine[:3, :3] ** 2).sum(axis=0)) / tissue.voxel_size_mm
    ws = [_overlap_matrix(shape[ax], tissue.shape[ax], float(s[ax])) for ax in range(3)]
    out = []
    for lab in (GREY, WHITE):
        f = (tissue.labels == lab).astype(np.float64)
        for ax in range(3):
            f = _apply_along(ws[ax], f, ax)
        out.append(f)
    return out[0], out[1], shape, affine


def downscale_labels(tissue: Tissue, voxel_mm, *, name: str | None = None) -> Tissue:
    """Resample grey/white labels to a coarser (or finer) voxel size, preserving labels.

    The rule (majority / partial volume): a new voxel is tissue when at least half of its
    volume is tissue (``f_grey + f_white >= 0.5``), and then grey when ``f_grey >= f_white``,
    white otherwise. For a whole-number factor (1 mm -> 2 mm) this is exactly "tissue where at
    least 4 of the 8 voxels of each 2x2x2 block are tissue, the more frequent of grey/white,
    grey on a tie"; for other factors the fractions are exact box overlaps.

    Parameters
    ----------
    tissue : Tissue
        Labels to downscale.
    voxel_mm : float or 3 floats
        Target voxel size in mm (e.g. 2.0, as the paper downscales before annealing).
    name : str, optional
        Name of the result.

    Returns
    -------
    Tissue
        On :func:`downscaled_grid`; the grey/white volumes before and after are logged at
        INFO (see :func:`describe_volume_change`).
    """
    fg, fw, shape, affine = label_fractions(tissue, voxel_mm)
    eps = 1e-9
    labels = np.zeros(shape, np.int8)
    is_tissue = (fg + fw) >= 0.5 - eps
    labels[is_tissue & (fg >= fw - eps)] = GREY
    labels[is_tissue & (fg < fw - eps)] = WHITE
    vs = ", ".join(f"{v:g}" for v in _voxel_mm_triplet(voxel_mm, tissue.name))
    if not np.any(labels):
        raise InputError(
            f"no tissue survives downscaling to ({vs}) mm voxels (every voxel is less than half "
            "tissue); choose a smaller voxel size",
            tissue.name,
        )
    out = Tissue(labels, affine, name=name or f"{tissue.name}, at ({vs}) mm")
    log.info(describe_volume_change(tissue, out))
    return out


def describe_volume_change(before: Tissue, after: Tissue) -> str:
    """One line giving grey and white volumes before and after a resampling step."""

    def pct(a, b):
        return f"{100.0 * (b - a) / a:+.1f} %" if a > 0 else "n/a"

    return (
        f"grey {before.grey_ml:.1f} -> {after.grey_ml:.1f} ml "
        f"({pct(before.grey_ml, after.grey_ml)}), white {before.white_ml:.1f} -> "
        f"{after.white_ml:.1f} ml ({pct(before.white_ml, after.white_ml)})"
    )


def crop_to_tissue(tissue: Tissue, margin_voxels: int = 2, *, name: str | None = None) -> Tissue:
    """The smallest sub-grid holding all tissue plus ``margin_voxels`` of empty border.

    World coordinates are unchanged (the affine's origin moves with the crop); the margin is
    clipped at the original grid's edges.
    """
    m = int(margin_voxels)
    if m < 0:
        raise InputError(f"the crop margin must be >= 0 voxels, got {margin_voxels!r}")
    idx = np.argwhere(tissue.mask)
    lo = np.maximum(idx.min(axis=0) - m, 0)
    hi = np.minimum(idx.max(axis=0) + m + 1, np.asarray(tissue.shape))
    sl = tuple(slice(int(a), int(b)) for a, b in zip(lo, hi))
    affine = tissue.affine.copy()
    affine[:3, 3] = tissue.voxel_to_world_mm(lo)
    return Tissue(tissue.labels[sl].copy(), affine, name=name or tissue.name)
