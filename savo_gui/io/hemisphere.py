"""One hemisphere: split the tissue by a mid-sagittal plane and keep the left or right side.

The plane is ``n . x = d`` in world RAS mm with unit normal ``n`` pointing to the subject's
right (``n_x > 0``). Left is where ``n . x - d < 0`` (strictly), right where it is ``> 0``;
voxels whose centre lies exactly on the plane belong to neither, so the two halves of a
volume symmetric about the plane are mirror images. Default plane: world x = 0, the
mid-sagittal plane of MNI-space data; otherwise one given by the user or estimated from the
volume's left-right symmetry (:func:`estimate_midsagittal_plane`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage, optimize

from savo_gui.core.tissue import Tissue

from .errors import InputError, SegmentationError
from .image import Volume, grid_bounds_mm
from .resample import resample_to_grid
from .segmentation import make_tissue

__all__ = ["Plane", "split_hemisphere", "estimate_midsagittal_plane", "SIDES"]

SIDES = ("left", "right")


@dataclass(frozen=True)
class Plane:
    """A plane ``normal . x = offset_mm`` in world RAS mm; ``normal`` is a unit vector with a
    positive x component (pointing to the subject's right)."""

    normal: tuple[float, float, float] = (1.0, 0.0, 0.0)
    offset_mm: float = 0.0

    def __post_init__(self):
        n = np.asarray(self.normal, dtype=np.float64)
        d = float(self.offset_mm)
        if n.shape != (3,) or not np.all(np.isfinite(n)) or np.linalg.norm(n) < 1e-9:
            raise InputError(
                f"a plane's normal must be 3 finite numbers, not all 0: {self.normal!r}"
            )
        if not np.isfinite(d):
            raise InputError(f"a plane's offset must be finite, got {self.offset_mm!r}")
        norm = np.linalg.norm(n)
        n, d = n / norm, d / norm
        if n[0] < 0:
            n, d = -n, -d
        if n[0] == 0:
            raise InputError(
                f"the plane with normal {tuple(n)} is not a left-right split (normal has no "
                "x component)"
            )
        object.__setattr__(self, "normal", tuple(float(v) for v in n))
        object.__setattr__(self, "offset_mm", float(d))

    @classmethod
    def at_x(cls, x_mm: float = 0.0) -> Plane:
        """The sagittal plane world x = ``x_mm``."""
        return cls((1.0, 0.0, 0.0), float(x_mm))

    def signed_distance_mm(self, xyz) -> np.ndarray:
        """Distance of world points to the plane, negative on the left."""
        return np.asarray(xyz, dtype=np.float64) @ np.asarray(self.normal) - self.offset_mm

    def reflection(self) -> np.ndarray:
        """4x4 world -> world mirror through the plane: x' = x - 2 (n . x - d) n."""
        n = np.asarray(self.normal)
        m = np.eye(4)
        m[:3, :3] -= 2.0 * np.outer(n, n)
        m[:3, 3] = 2.0 * self.offset_mm * n
        return m

    def tilt_deg(self) -> float:
        """Angle between the normal and the world x axis, in degrees."""
        return float(np.degrees(np.arccos(np.clip(self.normal[0], -1.0, 1.0))))


def _as_plane(plane) -> Plane:
    if plane is None:
        return Plane.at_x(0.0)
    if isinstance(plane, Plane):
        return plane
    if isinstance(plane, int | float | np.floating | np.integer):
        return Plane.at_x(float(plane))
    raise InputError(f"a plane is a Plane, an x value in mm, or None (x = 0); got {plane!r}")


def split_hemisphere(
    tissue: Tissue,
    side: str = "left",
    plane: Plane | float | None = None,
    *,
    name: str | None = None,
) -> Tissue:
    """Keep one hemisphere of ``tissue``; the other side's voxels become outside.

    Parameters
    ----------
    tissue : Tissue
        Whole-brain tissue.
    side : {"left", "right"}
        Which hemisphere to keep (subject's left = world x < 0 in RAS/MNI).
    plane : Plane, float or None
        The mid-sagittal plane; a number means the plane world x = that value (mm); None
        means x = 0 (MNI space). Use :func:`estimate_midsagittal_plane` for native-space data.
    name : str, optional
        Name of the result.

    Returns
    -------
    Tissue
        On the same grid (crop it with :func:`~savo_gui.io.resample.crop_to_tissue`). The
        cut face is surface: its distance map is small, as in the paper.
    """
    if side not in SIDES:
        raise InputError(f"side must be 'left' or 'right', got {side!r}")
    pl = _as_plane(plane)
    # n . (A ijk + t) - d is affine in the index: sum the three axes' terms by broadcasting
    coef = np.asarray(pl.normal) @ tissue.affine[:3, :3]
    const = float(np.asarray(pl.normal) @ tissue.affine[:3, 3]) - pl.offset_mm
    i, j, k = (np.arange(n, dtype=np.float64) for n in tissue.shape)
    sd = (
        coef[0] * i[:, None, None] + coef[1] * j[None, :, None] + coef[2] * k[None, None, :] + const
    )
    keep = sd < 0 if side == "left" else sd > 0
    labels = np.where(keep, tissue.labels, 0).astype(np.int8)
    where = (
        f"x = {pl.offset_mm:g} mm"
        if pl.normal == (1.0, 0.0, 0.0)
        else f"plane n=({', '.join(f'{v:.3f}' for v in pl.normal)}), d={pl.offset_mm:.2f} mm"
    )
    out_name = name or f"{tissue.name}, {side} of {where}"
    if not np.any(labels):
        raise SegmentationError(
            f"no tissue lies on the {side} of {where}; is the volume in a space where the "
            "mid-sagittal plane is elsewhere? Estimate it (estimate_midsagittal_plane) or give it",
            tissue.name,
        )
    return make_tissue(labels, tissue.affine, out_name)


def estimate_midsagittal_plane(
    image: Tissue | Volume,
    *,
    step_mm: float = 4.0,
    max_tilt_deg: float = 20.0,
) -> Plane:
    """Estimate the mid-sagittal plane as the mirror plane that best maps the image onto itself.

    Parameters
    ----------
    image : Tissue or Volume
        A tissue (its labels are used as intensities) or any image of the head (T1, mask).
    step_mm : float
        Voxel size of the RAS-aligned working grid the search runs on.
    max_tilt_deg : float
        Largest angle between the plane's normal and world x that is searched.

    Returns
    -------
    Plane

    Notes
    -----
    The image is resampled (trilinear) onto an axis-aligned world grid of ``step_mm`` and
    smoothed with a Gaussian of one voxel, so the objective is smooth. The plane is
    parametrised by its offset ``d`` and two angles: yaw ``a`` (about world z) and roll ``b``
    (about world y), ``n = (cos a cos b, sin a cos b, sin b)``. The objective is the
    correlation between the image and its mirror image through the plane, maximised with
    Powell's method from the plane x = (intensity-weighted centroid x). A rotation about the
    normal does not change a plane, so three parameters are all there is.
    """
    if isinstance(image, Tissue):
        vol = Volume(image.labels.astype(np.float32), image.affine, name=image.name)
    else:
        vol = image
    data = np.nan_to_num(np.asarray(vol.data, dtype=np.float32))
    if not np.any(data):
        raise SegmentationError("is empty: no plane of symmetry can be estimated", vol.name)
    lo, hi = grid_bounds_mm(vol.shape, vol.affine)
    h = float(step_mm)
    shape = tuple(int(v) for v in np.ceil((hi - lo) / h) + 1)
    aff = np.diag([h, h, h, 1.0])
    aff[:3, 3] = lo
    work = resample_to_grid(Volume(data, vol.affine, name=vol.name), shape, aff, order=1)
    img = ndimage.gaussian_filter(work.data.astype(np.float64), 1.0)
    img -= img.mean()
    denom = float(np.sqrt((img**2).sum()))
    inv = np.linalg.inv(aff)
    lim = np.radians(max_tilt_deg)

    def plane_of(p):
        a, b = np.clip(p[1], -lim, lim), np.clip(p[2], -lim, lim)
        n = np.array([np.cos(a) * np.cos(b), np.sin(a) * np.cos(b), np.sin(b)])
        return Plane(tuple(n), float(p[0]))

    def cost(p):
        m = inv @ plane_of(p).reflection() @ aff
        mir = ndimage.affine_transform(
            img,
            m[:3, :3],
            offset=m[:3, 3],
            order=1,
            mode="constant",
            cval=float(img.min()),
            prefilter=False,
        )
        mir = mir - mir.mean()
        return -float((img * mir).sum() / (denom * np.sqrt((mir**2).sum()) + 1e-300))

    w = np.clip(work.data, 0, None).astype(np.float64)
    ijk = np.indices(shape).reshape(3, -1).T
    cx = float(np.average(ijk[:, 0], weights=w.ravel() + 1e-12) * h + lo[0])
    res = optimize.minimize(
        cost, x0=np.array([cx, 0.0, 0.0]), method="Powell", options={"xtol": 1e-3, "ftol": 1e-7}
    )
    return plane_of(res.x)
