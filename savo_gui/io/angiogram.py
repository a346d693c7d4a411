"""The angiogram (TOF MRA) in the tissue's world: resampled onto the tissue grid through the
two affines, and maximum-intensity projections for picking the root.

A point picked on a projection is lifted back to 3-D at the depth of the brightest voxel
along the projection ray, and returned in world RAS mm, the same space as the tissue.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from savo_gui.core.tissue import Tissue

from .errors import InputError
from .image import Volume, read_volume
from .resample import refined_grid, resample_to_grid

__all__ = ["load_angiogram", "angiogram_on_tissue", "Projection", "maximum_intensity_projection"]


def _check_finite(volume: Volume) -> None:
    d = volume.data
    if np.issubdtype(d.dtype, np.floating):
        bad = ~np.isfinite(d)
        if np.any(bad):
            raise InputError(
                f"{int(bad.sum())} intensities are NaN or infinite; replace them (e.g. with 0) "
                "before loading",
                volume.name,
            )


def angiogram_on_tissue(
    angiogram: Volume, tissue: Tissue, *, refine: int = 1, name: str | None = None
) -> Volume:
    """Resample an angiogram onto the tissue's grid (optionally refined) by trilinear sampling.

    Parameters
    ----------
    angiogram : Volume
        TOF intensities (or a vessel map), any grid and orientation.
    tissue : Tissue
        The tissue whose world space and grid are the target.
    refine : int
        Split each tissue voxel into ``refine**3`` (e.g. 2 for a 1 mm view of 2 mm tissue);
        the box and world space stay the tissue's.
    name : str, optional
        Name of the result.

    Returns
    -------
    Volume
        float32 intensities on the tissue grid; ``meta["coverage"]`` is the fraction of that
        grid the angiogram covers, ``meta["tissue_coverage"]`` the fraction of tissue voxels.

    Raises
    ------
    GeometryError
        The angiogram does not overlap the tissue's grid at all.
    InputError
        NaN or infinite intensities.
    """
    _check_finite(angiogram)
    shape, affine = refined_grid(tissue.shape, tissue.affine, refine)
    out = resample_to_grid(angiogram, shape, affine, order=1, name=name or angiogram.name)
    # fraction of tissue voxels whose centre the angiogram covers
    cover = resample_to_grid(
        Volume(np.ones(angiogram.shape, np.uint8), angiogram.affine, name=angiogram.name),
        tissue.shape,
        tissue.affine,
        order=0,
        require_overlap=False,
    )
    out.meta["tissue_coverage"] = float(cover.data[tissue.mask].mean())
    return out


def load_angiogram(
    path_or_volume, tissue: Tissue, *, refine: int = 1, name: str | None = None
) -> Volume:
    """Read an angiogram file (any format of :func:`~savo_gui.io.image.read_volume`) and
    resample it onto the tissue grid; see :func:`angiogram_on_tissue`."""
    vol = path_or_volume if isinstance(path_or_volume, Volume) else read_volume(path_or_volume)
    return angiogram_on_tissue(vol, tissue, refine=refine, name=name)


@dataclass(frozen=True)
class Projection:
    """A maximum-intensity projection of a volume along one voxel axis.

    Attributes
    ----------
    image : 2-D array
        ``image[u, v]`` = max over the projected axis; (u, v) are the two remaining voxel
        axes in their original order (for axis 2 of an RAS grid: u = x, v = y).
    depth : 2-D int array
        Index along the projected axis where the maximum is (the first, on ties).
    axis : int
        The projected voxel axis (0, 1 or 2).
    affine : (4, 4) array
        The volume's voxel -> world affine.
    """

    image: np.ndarray
    depth: np.ndarray
    axis: int
    affine: np.ndarray

    def voxel_of(self, u, v) -> np.ndarray:
        """Voxel index (3,) of the brightest voxel behind projection pixel (u, v)."""
        u, v = int(round(u)), int(round(v))
        if not (0 <= u < self.image.shape[0] and 0 <= v < self.image.shape[1]):
            raise InputError(
                f"pixel ({u}, {v}) lies outside the projection of shape {self.image.shape}"
            )
        ijk = [u, v]
        ijk.insert(self.axis, int(self.depth[u, v]))
        return np.array(ijk)

    def world_mm(self, u, v) -> np.ndarray:
        """World RAS mm (3,) of the brightest voxel behind projection pixel (u, v)."""
        ijk = self.voxel_of(u, v).astype(np.float64)
        return ijk @ self.affine[:3, :3].T + self.affine[:3, 3]


def maximum_intensity_projection(volume: Volume, axis: int) -> Projection:
    """The maximum-intensity projection of ``volume`` along voxel ``axis`` (0, 1 or 2).

    For a volume on an RAS-aligned grid (such as an angiogram resampled to the demo tissue),
    axis 0 gives the sagittal view, 1 the coronal, 2 the axial.
    """
    if axis not in (0, 1, 2):
        raise InputError(f"the projection axis must be 0, 1 or 2, got {axis!r}")
    data = np.asarray(volume.data)
    return Projection(
        image=data.max(axis=axis),
        depth=data.argmax(axis=axis),
        axis=axis,
        affine=volume.affine.copy(),
    )
