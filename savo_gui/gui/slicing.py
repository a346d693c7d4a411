"""How a voxel volume is shown in the three orthogonal views (no Qt here).

Each view shows one plane of voxels perpendicular to the voxel axis closest to a world axis
(found from the affine with :func:`nibabel.orientations.io_orientation`) and arranges it in
radiological convention: axial and coronal views show the subject's right on the screen's
left, sagittal views show anterior on the left; up is anterior (axial) or superior (coronal,
sagittal). The orientation labels at the edges are then read back from the affine, so they
say where each edge really points even for flipped or permuted voxel axes.

A displayed image has rows (top to bottom) and columns (left to right); pixel centres sit at
integer (col, row). :class:`SlicePlane` converts between those and continuous voxel indices.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from nibabel.orientations import io_orientation

from savo_gui.io.image import same_grid
from savo_gui.io.resample import refined_grid

__all__ = [
    "VIEWS",
    "SlicePlane",
    "planes_for",
    "auto_window",
    "WINDOW_PRESETS",
    "WindowPreset",
    "preset_window",
    "window_level",
    "level_window",
    "compose_rgb",
    "LABEL_COLOURS",
    "PLANE_COLOURS",
    "direction_letter",
    "DisplayGrid",
    "grid_factor",
]

# view name -> (normal world axis, screen-x world axis and sign, screen-up world axis and sign)
VIEWS: dict[str, tuple[int, tuple[int, int], tuple[int, int]]] = {
    "axial": (2, (0, -1), (1, +1)),
    "coronal": (1, (0, -1), (2, +1)),
    "sagittal": (0, (1, -1), (2, +1)),
}

_LETTERS = {(0, 1): "R", (0, -1): "L", (1, 1): "A", (1, -1): "P", (2, 1): "S", (2, -1): "I"}

#: RGB of the segmentation overlay: 1 grey matter, 2 white matter.
LABEL_COLOURS = np.array([[0, 0, 0], [255, 150, 40], [70, 150, 255]], dtype=np.float32)


#: RGB of each view's frame in the slice views and of its plane's outline in the 3-D view; hues
#: away from the tree's territory colours (yellow, green, purple) so neither is taken for the other
PLANE_COLOURS: dict[str, tuple[int, int, int]] = {
    "axial": (230, 75, 50),
    "coronal": (30, 150, 210),
    "sagittal": (210, 60, 170),
}


def direction_letter(vec) -> str:
    """The anatomical letter (R/L, A/P, S/I) of the world RAS axis closest to ``vec``."""
    vec = np.asarray(vec, dtype=float)
    ax = int(np.argmax(np.abs(vec)))
    return _LETTERS[(ax, 1 if vec[ax] > 0 else -1)]


_letter = direction_letter


@dataclass(frozen=True)
class SlicePlane:
    """One view's mapping between voxel indices and displayed pixels.

    Attributes
    ----------
    name : str
        "axial", "coronal" or "sagittal".
    normal : int
        The voxel axis the view steps through (its slice index).
    col_axis, row_axis : int
        The voxel axes shown left-to-right and top-to-bottom.
    col_flip, row_flip : bool
        Whether the voxel index falls as the column (row) index rises.
    shape : tuple of int
        The volume shape.
    """

    name: str
    normal: int
    col_axis: int
    row_axis: int
    col_flip: bool
    row_flip: bool
    shape: tuple[int, int, int]

    @property
    def n_cols(self) -> int:
        return self.shape[self.col_axis]

    @property
    def n_rows(self) -> int:
        return self.shape[self.row_axis]

    @property
    def n_slices(self) -> int:
        return self.shape[self.normal]

    def image(self, vol: np.ndarray, index: int) -> np.ndarray:
        """The 2-D (rows, cols) array displayed for slice ``index`` of ``vol``."""
        index = int(np.clip(index, 0, self.n_slices - 1))
        sl = np.take(vol, index, axis=self.normal)
        # remaining axes keep their order; put rows first
        rest = [a for a in range(3) if a != self.normal]
        if rest.index(self.row_axis) != 0:
            sl = sl.T
        return self._flip(sl)

    def project(self, vol2d: np.ndarray) -> np.ndarray:
        """Arrange a 2-D array indexed like ``vol`` with ``normal`` removed (e.g. a MIP)."""
        rest = [a for a in range(3) if a != self.normal]
        sl = vol2d if rest.index(self.row_axis) == 0 else vol2d.T
        return self._flip(sl)

    def _flip(self, sl: np.ndarray) -> np.ndarray:
        if self.row_flip:
            sl = sl[::-1, :]
        if self.col_flip:
            sl = sl[:, ::-1]
        return sl

    def voxel_to_pixel(self, ijk) -> tuple[float, float]:
        """(col, row) of continuous voxel index ``ijk`` (its through-plane part dropped)."""
        ijk = np.asarray(ijk, dtype=float)
        c = ijk[self.col_axis]
        r = ijk[self.row_axis]
        if self.col_flip:
            c = self.n_cols - 1 - c
        if self.row_flip:
            r = self.n_rows - 1 - r
        return float(c), float(r)

    def pixel_to_voxel(self, col: float, row: float, index: float) -> np.ndarray:
        """Continuous voxel index of pixel (col, row) on slice ``index``."""
        c = self.n_cols - 1 - col if self.col_flip else col
        r = self.n_rows - 1 - row if self.row_flip else row
        ijk = np.zeros(3)
        ijk[self.col_axis] = c
        ijk[self.row_axis] = r
        ijk[self.normal] = index
        return ijk

    def outline_voxels(self, index: float) -> np.ndarray:
        """(4, 3) continuous voxel indices of the corners of slice ``index``, in order around
        it (the outer faces of the edge voxels)."""
        out = np.zeros((4, 3))
        out[:, self.normal] = index
        c_hi, r_hi = self.n_cols - 0.5, self.n_rows - 0.5
        for i, (c, r) in enumerate(((-0.5, -0.5), (c_hi, -0.5), (c_hi, r_hi), (-0.5, r_hi))):
            out[i, self.col_axis] = c
            out[i, self.row_axis] = r
        return out

    def edge_labels(self, affine: np.ndarray) -> dict[str, str]:
        """Anatomical letters for the "left", "right", "top" and "bottom" screen edges."""
        a = np.asarray(affine, dtype=float)[:3, :3]
        right = a[:, self.col_axis] * (-1.0 if self.col_flip else 1.0)
        down = a[:, self.row_axis] * (-1.0 if self.row_flip else 1.0)
        return {
            "left": _letter(-right),
            "right": _letter(right),
            "top": _letter(-down),
            "bottom": _letter(down),
        }

    def pixel_aspect(self, voxel_size_mm) -> tuple[float, float]:
        """Width and height of one displayed pixel in mm."""
        vs = np.asarray(voxel_size_mm, dtype=float)
        return float(vs[self.col_axis]), float(vs[self.row_axis])


def planes_for(shape, affine) -> dict[str, SlicePlane]:
    """The three views of a volume of ``shape`` with voxel->world ``affine``."""
    ornt = io_orientation(np.asarray(affine, dtype=float))
    # world axis -> (voxel axis, +1 if voxel index grows along the world axis)
    vox_of = {int(w): (v, int(s)) for v, (w, s) in enumerate(ornt)}
    out = {}
    for name, (normal_w, (cw, cs), (uw, us)) in VIEWS.items():
        col_axis, col_sign = vox_of[cw]
        row_axis, row_sign = vox_of[uw]
        out[name] = SlicePlane(
            name=name,
            normal=vox_of[normal_w][0],
            col_axis=col_axis,
            row_axis=row_axis,
            # screen right must move along world cw by cs
            col_flip=col_sign != cs,
            # rows grow downwards, i.e. along world uw by -us
            row_flip=row_sign != -us,
            shape=tuple(int(s) for s in shape),
        )
    return out


def auto_window(vol: np.ndarray, lo_pct: float = 1.0, hi_pct: float = 99.5) -> tuple[float, float]:
    """Display limits (low, high) from percentiles of the non-zero voxels.

    Falls back to the full range when fewer than two distinct values are non-zero, and
    widens a zero-width window so it always maps something to grey.
    """
    v = np.asarray(vol)
    nz = v[v != 0]
    if nz.size < 2:
        nz = v.ravel()
    step = max(1, nz.size // 200_000)
    lo, hi = np.percentile(nz[::step].astype(np.float64), [lo_pct, hi_pct])
    lo, hi = float(lo), float(hi)
    if hi <= lo:
        hi = lo + 1.0
    return lo, hi


@dataclass(frozen=True)
class WindowPreset:
    """A window chosen from percentiles of the values the views show.

    Attributes
    ----------
    label : str
        The name in the window menu.
    lo_pct, hi_pct : float
        The percentiles mapped to black and to white.
    nonzero : bool
        Percentiles of the non-zero values only (outside the head is 0 and would otherwise
        count as most of the volume).
    background : str or None
        The background it is meant for ("angiogram", "angiogram MIP"); None: any.
    why : str
        What it shows, for the tooltip.
    """

    label: str
    lo_pct: float
    hi_pct: float
    nonzero: bool
    background: str | None
    why: str


#: The window presets (docs/gui.md says why these). An angiogram's intensities have no
#: absolute scale (a TOF MRA is not calibrated like CT), so every preset is a pair of
#: percentiles of what is shown rather than fixed numbers.
WINDOW_PRESETS: dict[str, WindowPreset] = {
    "auto": WindowPreset(
        "Auto (1-99.5 %)",
        1.0,
        99.5,
        True,
        None,
        "The 1st to 99.5th percentile of the non-zero values: the whole range of the tissue, "
        "the brightest 0.5 % white",
    ),
    "full": WindowPreset(
        "Full range",
        0.0,
        100.0,
        False,
        None,
        "Lowest to highest value: nothing saturates (the brightest vessel cores stay graded)",
    ),
    "vessels": WindowPreset(
        "Vessels (slice)",
        90.0,
        99.9,
        True,
        "angiogram",
        "On an angiogram slice: black up to the 90th percentile (static tissue, most of the "
        "brain in a TOF MRA), white from the 99.9th: the vessels stand out",
    ),
    "vessels_mip": WindowPreset(
        "Vessels (MIP)",
        50.0,
        99.5,
        True,
        "angiogram MIP",
        "On the maximum-intensity projection: black up to its median (the brightest tissue "
        "along each ray, the MIP's background), white from the 99.5th percentile",
    ),
}


def preset_window(values: np.ndarray, name: str) -> tuple[float, float]:
    """Display limits (low, high) of preset ``name`` for the values shown."""
    p = WINDOW_PRESETS[name]
    v = np.asarray(values)
    if p.nonzero:
        return auto_window(v, p.lo_pct, p.hi_pct)
    lo, hi = float(np.min(v)), float(np.max(v))
    return lo, (hi if hi > lo else lo + 1.0)


def window_level(lo: float, hi: float) -> tuple[float, float]:
    """Display limits -> (window, level): the width of the ramp and its centre."""
    return hi - lo, (hi + lo) / 2.0


def level_window(window: float, level: float) -> tuple[float, float]:
    """(window, level) -> display limits (low, high)."""
    return level - window / 2.0, level + window / 2.0


def compose_rgb(
    background: np.ndarray | None,
    window: tuple[float, float],
    labels: np.ndarray | None,
    opacity: float,
) -> np.ndarray:
    """An (H, W, 3) uint8 image: windowed grey background with the label overlay blended in.

    Parameters
    ----------
    background : (H, W) array or None
        Intensities mapped linearly from ``window[0]`` (black) to ``window[1]`` (white);
        None gives black.
    labels : (H, W) integer array or None
        0 outside, 1 grey, 2 white matter, coloured with :data:`LABEL_COLOURS`.
    opacity : float
        Overlay opacity in [0, 1] (0 shows only the background).
    """
    shape = background.shape if background is not None else labels.shape
    if background is not None:
        lo, hi = window
        g = (np.asarray(background, dtype=np.float32) - lo) * (255.0 / (hi - lo))
        g = np.clip(g, 0.0, 255.0)
        rgb = np.repeat(g[..., None], 3, axis=2)
    else:
        rgb = np.zeros((*shape, 3), np.float32)
    if labels is not None and opacity > 0:
        lab = np.clip(np.asarray(labels, dtype=np.intp), 0, len(LABEL_COLOURS) - 1)
        on = lab > 0
        a = float(np.clip(opacity, 0.0, 1.0))
        rgb[on] = (1.0 - a) * rgb[on] + a * LABEL_COLOURS[lab[on]]
    return np.ascontiguousarray(np.round(rgb).astype(np.uint8))


@dataclass(frozen=True)
class DisplayGrid:
    """The voxel grid the slice views step through: the tissue's, or a refinement of it.

    An angiogram resampled onto the tissue grid refined ``factor`` times (as the demo's, at
    1 mm over 2 mm tissue) is shown at its own resolution; the labels are then repeated
    ``factor`` times along each axis (refined voxel ``u`` lies in tissue voxel ``u // f``).
    """

    shape: tuple[int, int, int]
    affine: np.ndarray
    factor: int
    labels: np.ndarray

    @classmethod
    def for_volumes(cls, tissue, angiogram=None) -> DisplayGrid:
        f = 1 if angiogram is None else grid_factor(tissue, angiogram)
        shape, affine = refined_grid(tissue.shape, tissue.affine, f)
        lab = tissue.labels
        if f > 1:
            lab = np.repeat(np.repeat(np.repeat(lab, f, axis=0), f, axis=1), f, axis=2)
        return cls(tuple(shape), affine, f, lab)

    def voxel_to_world_mm(self, ijk) -> np.ndarray:
        return np.asarray(ijk, dtype=float) @ self.affine[:3, :3].T + self.affine[:3, 3]

    def world_mm_to_voxel(self, xyz) -> np.ndarray:
        inv = np.linalg.inv(self.affine)
        return np.asarray(xyz, dtype=float) @ inv[:3, :3].T + inv[:3, 3]

    @property
    def voxel_size_mm(self) -> np.ndarray:
        return np.sqrt((self.affine[:3, :3] ** 2).sum(axis=0))


def grid_factor(tissue, volume, max_factor: int = 4) -> int:
    """The refinement factor f with ``volume`` on the tissue grid refined f times.

    Raises ValueError (naming the volume) when it is on no such grid: resample it onto the
    tissue first (:func:`savo_gui.io.angiogram.load_angiogram` does).
    """
    for f in range(1, max_factor + 1):
        shape, affine = refined_grid(tissue.shape, tissue.affine, f)
        if same_grid(shape, affine, volume.shape, volume.affine):
            return f
    raise ValueError(
        f"{getattr(volume, 'name', 'the volume')}: its grid {tuple(volume.shape)} is not the "
        f"tissue grid {tissue.shape} (or a refinement of it); resample it onto the tissue"
    )
