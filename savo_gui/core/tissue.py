"""The tissue a tree grows in: a 3-D label volume (0 outside, 1 grey, 2 white) with its affine.

World coordinates are scanner RAS in millimetres at the edges (files, UI) and metres inside
the engine. Voxel index (i, j, k) has its centre at world ``affine @ (i, j, k, 1)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

__all__ = ["Tissue", "TissueError", "OUTSIDE", "GREY", "WHITE", "ellipsoid_hemisphere"]

OUTSIDE, GREY, WHITE = 0, 1, 2


class TissueError(ValueError):
    """The label volume cannot be used as tissue; the message says why and what to do."""


@dataclass(eq=False)
class Tissue:
    """Grey/white tissue on a voxel grid.

    Parameters
    ----------
    labels : (I, J, K) integer array
        0 outside, 1 grey matter, 2 white matter.
    affine : (4, 4) array
        Voxel index -> world (scanner RAS) millimetres, as in NIfTI.
    name : str
        Where the tissue came from (for messages and run metadata).

    Notes
    -----
    The distance map ``D`` is the Euclidean distance from each tissue voxel centre to the
    nearest non-tissue voxel centre (``scipy.ndimage.distance_transform_edt`` with the voxel
    spacing), in metres, and 0 outside tissue. Space beyond the array counts as non-tissue
    (the volume is padded by one empty voxel first), so tissue touching the array's edge is
    surface. For an oblique affine the spacing is the length of each voxel axis; shear is
    ignored.
    """

    labels: np.ndarray
    affine: np.ndarray
    name: str = "tissue"
    _dist_m: np.ndarray | None = field(default=None, repr=False)

    def __post_init__(self):
        lab = np.asarray(self.labels)
        if lab.ndim != 3:
            raise TissueError(
                f"{self.name}: tissue must be a 3-D label volume, got {lab.ndim}-D shape "
                f"{lab.shape}; pass one 3-D volume (take one volume of a 4-D series)"
            )
        if not np.issubdtype(lab.dtype, np.integer):
            if not np.all(np.isfinite(lab)) or np.any(lab != np.round(lab)):
                raise TissueError(f"{self.name}: labels must be whole numbers 0, 1, 2")
        lab = lab.astype(np.int8)
        bad = np.setdiff1d(np.unique(lab), [OUTSIDE, GREY, WHITE])
        if bad.size:
            raise TissueError(
                f"{self.name}: labels must be 0 (outside), 1 (grey), 2 (white); found "
                f"{bad.tolist()}; map your label values to these first"
            )
        if not np.any(lab > 0):
            raise TissueError(f"{self.name}: the label volume holds no tissue (all zero)")
        aff = np.asarray(self.affine, dtype=np.float64)
        if aff.shape != (4, 4) or not np.all(np.isfinite(aff)):
            raise TissueError(f"{self.name}: affine must be a finite 4x4 matrix")
        if abs(np.linalg.det(aff[:3, :3])) < 1e-12:
            raise TissueError(
                f"{self.name}: the affine is singular (a voxel size of zero in the header?); "
                "fix the header's pixdim/qform"
            )
        self.labels = np.ascontiguousarray(lab)
        self.affine = aff

    # --- geometry ---
    @property
    def shape(self) -> tuple[int, int, int]:
        return tuple(int(s) for s in self.labels.shape)

    @property
    def voxel_size_mm(self) -> np.ndarray:
        return np.sqrt((self.affine[:3, :3] ** 2).sum(axis=0))

    @property
    def voxel_volume_ml(self) -> float:
        return abs(float(np.linalg.det(self.affine[:3, :3]))) * 1e-3

    @property
    def voxel_volume_m3(self) -> float:
        return self.voxel_volume_ml * 1e-6

    def voxel_to_world_mm(self, ijk) -> np.ndarray:
        ijk = np.asarray(ijk, dtype=np.float64)
        return ijk @ self.affine[:3, :3].T + self.affine[:3, 3]

    def world_mm_to_voxel(self, xyz) -> np.ndarray:
        xyz = np.asarray(xyz, dtype=np.float64)
        inv = np.linalg.inv(self.affine)
        return xyz @ inv[:3, :3].T + inv[:3, 3]

    def contains_index(self, ijk) -> bool:
        """Whether continuous voxel coordinates lie inside the grid's box."""
        ijk = np.asarray(ijk, dtype=np.float64)
        return bool(np.all(ijk >= -0.5) and np.all(ijk <= np.asarray(self.shape) - 0.5))

    def label_at_world_mm(self, xyz) -> int:
        ijk = np.floor(self.world_mm_to_voxel(xyz) + 0.5).astype(int)
        if np.any(ijk < 0) or np.any(ijk >= np.asarray(self.shape)):
            return OUTSIDE
        return int(self.labels[tuple(ijk)])

    @property
    def bounds_mm(self) -> tuple[np.ndarray, np.ndarray]:
        """World-space axis-aligned box holding every voxel (corners, not centres)."""
        s = np.asarray(self.shape, dtype=float)
        corners = np.array(
            [
                [a, b, c]
                for a in (-0.5, s[0] - 0.5)
                for b in (-0.5, s[1] - 0.5)
                for c in (-0.5, s[2] - 0.5)
            ]
        )
        w = self.voxel_to_world_mm(corners)
        return w.min(axis=0), w.max(axis=0)

    # --- masks and volumes ---
    @property
    def mask(self) -> np.ndarray:
        return self.labels > 0

    @property
    def n_tissue_voxels(self) -> int:
        return int(np.count_nonzero(self.labels))

    @property
    def grey_ml(self) -> float:
        return float(np.count_nonzero(self.labels == GREY)) * self.voxel_volume_ml

    @property
    def white_ml(self) -> float:
        return float(np.count_nonzero(self.labels == WHITE)) * self.voxel_volume_ml

    @property
    def surface(self) -> np.ndarray:
        """Tissue voxels with at least one non-tissue 6-neighbour (outside the array counts)."""
        m = np.pad(self.mask, 1)
        interior = ndimage.binary_erosion(m, structure=ndimage.generate_binary_structure(3, 1))
        return (m & ~interior)[1:-1, 1:-1, 1:-1]

    @property
    def distance_m(self) -> np.ndarray:
        """Distance map D in metres (0 outside tissue); see class notes."""
        if self._dist_m is None:
            m = np.pad(self.mask, 1)
            d = ndimage.distance_transform_edt(m, sampling=self.voxel_size_mm)
            self._dist_m = np.ascontiguousarray(d[1:-1, 1:-1, 1:-1] * 1e-3)
        return self._dist_m

    def root_flow_m3_per_s(self, q_grey_per_s: float, q_white_per_s: float) -> float:
        """f_root = q_grey V_grey + q_white V_white (paper, Table of parameters)."""
        return (q_grey_per_s * self.grey_ml + q_white_per_s * self.white_ml) * 1e-6

    def summary(self) -> str:
        vs = ", ".join(f"{v:g}" for v in self.voxel_size_mm)
        return (
            f"{self.name}: {self.shape} voxels of ({vs}) mm, grey {self.grey_ml:.1f} ml, "
            f"white {self.white_ml:.1f} ml"
        )


def ellipsoid_hemisphere(
    voxel_mm: float = 2.0,
    semi_axes_mm=(55.0, 75.0, 61.0),
    shell_mm: float = 3.0,
    name: str = "ellipsoidal hemisphere",
) -> Tissue:
    """An analytic test tissue: the x < 0 half of an ellipsoid, grey shell over white core.

    With the defaults the hemisphere holds about 530 ml (as the engine issue's benchmark
    asks: a realistic hemisphere at 2 mm with a 3 mm grey shell). World origin at the
    ellipsoid's centre; the grid spans x in [-a, 0], so the mid-sagittal cut face is surface.
    The root of a tree sits naturally near (-a/4, 0, -c/3) mm.
    """
    a, b, c = (float(s) for s in semi_axes_mm)
    h = float(voxel_mm)
    nx = int(np.ceil(a / h)) + 2
    ny = int(np.ceil(2 * b / h)) + 3
    nz = int(np.ceil(2 * c / h)) + 3
    x0 = -(nx - 1) * h
    y0 = -(ny - 1) * h / 2
    z0 = -(nz - 1) * h / 2
    x = x0 + h * np.arange(nx)
    y = y0 + h * np.arange(ny)
    z = z0 + h * np.arange(nz)
    X, Y, Z = np.meshgrid(x, y, z, indexing="ij")
    rho = np.sqrt((X / a) ** 2 + (Y / b) ** 2 + (Z / c) ** 2)
    inside = (rho <= 1.0) & (X <= 0)
    inner = (
        np.sqrt((X / (a - shell_mm)) ** 2 + (Y / (b - shell_mm)) ** 2 + (Z / (c - shell_mm)) ** 2)
        <= 1.0
    )
    labels = np.zeros(X.shape, np.int8)
    labels[inside] = GREY
    labels[inside & inner] = WHITE
    aff = np.diag([h, h, h, 1.0])
    aff[:3, 3] = (x0, y0, z0)
    return Tissue(labels, aff, name=name)
