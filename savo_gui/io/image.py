"""Reading 3-D images with their affine: NIfTI-1/2 and MGH through nibabel, MetaImage and NRRD
through SimpleITK, all returned as a :class:`Volume` whose affine maps voxel indices to world
(scanner RAS) millimetres.

ITK (MetaImage, NRRD) describes the physical space in LPS: a voxel's physical point is
``p_LPS = origin + D @ diag(spacing) @ (i, j, k)``. RAS flips the first two world axes, so
``affine_RAS = diag(-1, -1, 1, 1) @ [[D diag(spacing), origin], [0, 1]]``. SimpleITK returns
its arrays indexed ``[k, j, i]``; they are transposed so that ``data[i, j, k]`` is the voxel at
ITK index ``(i, j, k)``. NRRD files stored in RAS space are turned into LPS by ITK's reader, so
the same formula holds. See docs/io.md.
"""

from __future__ import annotations

import itertools
import warnings
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import nibabel as nib
import numpy as np
import SimpleITK as sitk

from .errors import GeometryError, ImageReadError, InputWarning

__all__ = [
    "Volume",
    "read_volume",
    "voxel_to_world",
    "world_to_voxel",
    "grid_bounds_mm",
    "check_affine",
    "same_grid",
    "LPS_TO_RAS",
    "NIBABEL_SUFFIXES",
    "ITK_SUFFIXES",
]

#: Multiply an LPS affine (or point, homogeneous) on the left to get RAS.
LPS_TO_RAS = np.diag([-1.0, -1.0, 1.0, 1.0])

NIBABEL_SUFFIXES = (".nii", ".nii.gz", ".mgz", ".mgh")
ITK_SUFFIXES = (".mha", ".mhd", ".nrrd", ".nhdr")


def voxel_to_world(affine, ijk) -> np.ndarray:
    """World mm of (continuous) voxel indices ``ijk`` (..., 3) under a 4x4 ``affine``."""
    a = np.asarray(affine, dtype=np.float64)
    return np.asarray(ijk, dtype=np.float64) @ a[:3, :3].T + a[:3, 3]


def world_to_voxel(affine, xyz) -> np.ndarray:
    """Continuous voxel indices of world points ``xyz`` (..., 3) in mm."""
    inv = np.linalg.inv(np.asarray(affine, dtype=np.float64))
    return np.asarray(xyz, dtype=np.float64) @ inv[:3, :3].T + inv[:3, 3]


def grid_bounds_mm(shape, affine, *, corners: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """World axis-aligned box (min, max) of a grid.

    With ``corners=True`` the box holds every voxel whole (index -0.5 .. n-0.5); otherwise
    it is the box of the voxel centres (index 0 .. n-1).
    """
    s = np.asarray(shape[:3], dtype=np.float64)
    lo = np.full(3, -0.5) if corners else np.zeros(3)
    hi = s - 0.5 if corners else s - 1.0
    pts = np.array(list(itertools.product(*zip(lo, hi))))
    w = voxel_to_world(affine, pts)
    return w.min(axis=0), w.max(axis=0)


def check_affine(affine, source) -> np.ndarray:
    """The affine as float64 4x4, or :class:`GeometryError` naming ``source`` if it is unusable."""
    a = np.asarray(affine, dtype=np.float64)
    if a.shape != (4, 4) or not np.all(np.isfinite(a)):
        raise GeometryError("the voxel-to-world affine is not a finite 4x4 matrix", source)
    sizes = np.sqrt((a[:3, :3] ** 2).sum(axis=0))
    if np.any(sizes < 1e-6) or abs(np.linalg.det(a[:3, :3])) < 1e-12:
        vs = ", ".join(f"{v:g}" for v in sizes)
        raise GeometryError(
            f"the header gives a voxel size of zero (voxel sizes {vs} mm; the affine is "
            "singular); fix pixdim / spacing in the header",
            source,
        )
    return a


def same_grid(shape_a, affine_a, shape_b, affine_b, *, atol_mm: float = 1e-3) -> bool:
    """Whether two grids have the same shape and voxel centres (to ``atol_mm``)."""
    if tuple(shape_a[:3]) != tuple(shape_b[:3]):
        return False
    for corner in grid_corner_indices(shape_a):
        if np.any(
            np.abs(voxel_to_world(affine_a, corner) - voxel_to_world(affine_b, corner)) > atol_mm
        ):
            return False
    return True


def grid_corner_indices(shape) -> np.ndarray:
    """The 8 corner voxel indices of a grid, (8, 3)."""
    n = np.asarray(shape[:3], dtype=np.float64) - 1.0
    return np.array(list(itertools.product(*zip(np.zeros(3), n))))


@dataclass(eq=False)
class Volume:
    """A 3-D image with its voxel -> world (scanner RAS, mm) affine.

    Parameters
    ----------
    data : (I, J, K) array
        Voxel values; ``data[i, j, k]`` has its centre at world ``affine @ (i, j, k, 1)``.
    affine : (4, 4) array
        Voxel index -> world RAS millimetres, as in NIfTI.
    name : str
        Where it came from (a file path or a description), used in messages.
    meta : dict
        Free-form facts about how it was made (e.g. ``coverage`` of a resampled volume).
    """

    data: np.ndarray
    affine: np.ndarray
    name: str = "volume"
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        self.data = np.asarray(self.data)
        if self.data.ndim != 3:
            raise ImageReadError(f"a volume must be 3-D, got shape {self.data.shape}", self.name)
        self.affine = check_affine(self.affine, self.name)

    @property
    def shape(self) -> tuple[int, int, int]:
        return tuple(int(s) for s in self.data.shape)

    @property
    def voxel_size_mm(self) -> np.ndarray:
        """Length of each voxel axis in mm (column norms of the affine)."""
        return np.sqrt((self.affine[:3, :3] ** 2).sum(axis=0))

    def voxel_to_world_mm(self, ijk) -> np.ndarray:
        return voxel_to_world(self.affine, ijk)

    def world_mm_to_voxel(self, xyz) -> np.ndarray:
        return world_to_voxel(self.affine, xyz)

    @property
    def bounds_mm(self) -> tuple[np.ndarray, np.ndarray]:
        """World box holding every voxel whole (corners); see :func:`grid_bounds_mm`."""
        return grid_bounds_mm(self.shape, self.affine, corners=True)

    @property
    def centre_bounds_mm(self) -> tuple[np.ndarray, np.ndarray]:
        """World box of the voxel centres."""
        return grid_bounds_mm(self.shape, self.affine, corners=False)

    def value_at_world_mm(self, xyz) -> float:
        """Value of the voxel whose centre is nearest to ``xyz`` (0 outside the grid)."""
        ijk = np.floor(self.world_mm_to_voxel(xyz) + 0.5).astype(int)
        if np.any(ijk < 0) or np.any(ijk >= np.asarray(self.shape)):
            return 0.0
        return float(self.data[tuple(ijk)])

    def summary(self) -> str:
        vs = ", ".join(f"{v:.3g}" for v in self.voxel_size_mm)
        lo, hi = self.bounds_mm
        box = " .. ".join("(" + ", ".join(f"{v:.1f}" for v in p) + ")" for p in (lo, hi))
        return f"{self.name}: {self.shape} voxels of ({vs}) mm, world box {box} mm"


def _suffix(path: Path) -> str:
    name = path.name.lower()
    for s in NIBABEL_SUFFIXES + ITK_SUFFIXES:
        if name.endswith(s):
            return s
    return path.suffix.lower()


def read_volume(path, *, name: str | None = None) -> Volume:
    """Read one 3-D image file into a :class:`Volume` (data + RAS affine).

    Parameters
    ----------
    path : str or path-like
        ``.nii``, ``.nii.gz`` (NIfTI-1 or -2), ``.mgz``/``.mgh`` (FreeSurfer) through nibabel;
        ``.mha``, ``.mhd`` (MetaImage), ``.nrrd``, ``.nhdr`` (NRRD) through SimpleITK.
    name : str, optional
        Name for messages; defaults to the path.

    Returns
    -------
    Volume
        Data indexed ``[i, j, k]`` in the file's own voxel order (not reoriented) and the
        affine to world RAS mm. Trailing axes of length 1 (a 4-D file holding one volume)
        are dropped. NIfTI scaling (``scl_slope``/``scl_inter``) is applied.

    Raises
    ------
    ImageReadError
        Missing file, unknown format, not an image, truncated or corrupt data, not 3-D.
    GeometryError
        A header whose affine is singular (voxel size zero) or not finite.

    Notes
    -----
    NIfTI: nibabel's ``img.affine`` is used (the sform when its code is set, else the qform).
    A NIfTI file with neither code set has no defined orientation: nibabel's fallback
    (Analyze convention) is used and an :class:`InputWarning` says so.
    MetaImage/NRRD: see the module docstring for the LPS -> RAS conversion.
    """
    p = Path(path)
    label = name or str(p)
    if not p.exists():
        raise ImageReadError("no such file", label)
    if p.is_dir():
        raise ImageReadError(
            "is a folder, not an image file (DICOM series: convert to NIfTI first, e.g. with "
            "dcm2niix)",
            label,
        )
    suffix = _suffix(p)
    if suffix in NIBABEL_SUFFIXES:
        data, affine = _read_nibabel(p, label)
    elif suffix in ITK_SUFFIXES:
        data, affine = _read_itk(p, label)
    else:
        supported = ", ".join(NIBABEL_SUFFIXES + ITK_SUFFIXES)
        raise ImageReadError(
            f"unknown image format {suffix or '(no extension)'!r}; supported: {supported}",
            label,
        )
    data = _to_3d(data, label)
    affine = check_affine(affine, label)
    return Volume(data, affine, name=label, meta={"path": str(p)})


def _to_3d(data: np.ndarray, label: str) -> np.ndarray:
    shape = data.shape
    while data.ndim > 3 and data.shape[-1] == 1:
        data = data[..., 0]
    if data.ndim > 3:
        n = int(np.prod(shape[3:]))
        raise ImageReadError(
            f"is {len(shape)}-D (shape {shape}): a series of {n} volumes; SAVO needs one 3-D "
            "volume (extract the one you want first, e.g. fslroi or nibabel's image slicing)",
            label,
        )
    if data.ndim < 3 or min(data.shape) < 2:
        raise ImageReadError(
            f"is 2-D (shape {shape}): a single slice or image; SAVO needs a 3-D volume",
            label,
        )
    return data


_NIBABEL_READ_ERRORS = (
    nib.filebasedimages.ImageFileError,
    OSError,
    EOFError,
    zlib.error,
    ValueError,
    TypeError,
    IndexError,
    MemoryError,
    nib.spatialimages.HeaderDataError,
)


def _read_nibabel(p: Path, label: str) -> tuple[np.ndarray, np.ndarray]:
    try:
        img = nib.load(p)
    except _NIBABEL_READ_ERRORS as err:
        raise ImageReadError(
            f"not a readable NIfTI/MGH image ({_short(err)}); is it really an image file?",
            label,
        ) from err
    hdr = img.header
    if isinstance(img, nib.Nifti1Image | nib.Nifti2Image) and int(hdr["sform_code"]) == 0:
        # the qform (or fallback) affine is built from pixdim, and nibabel silently replaces
        # a zero pixdim by 1 on load: look at the raw header
        zooms = _raw_nifti_pixdim(p, type(hdr))
        if zooms is not None and np.any(zooms == 0):
            vs = ", ".join(f"{v:g}" for v in zooms)
            raise GeometryError(
                f"the header gives a voxel size of zero (pixdim {vs}); fix pixdim in the header",
                label,
            )
    if isinstance(img, nib.Nifti1Image | nib.Nifti2Image):
        if int(hdr["sform_code"]) == 0 and int(hdr["qform_code"]) == 0:
            warnings.warn(
                f"{label}: the NIfTI header sets neither sform nor qform, so its orientation "
                "is undefined; using nibabel's default (Analyze, x flipped). Check left/right.",
                InputWarning,
                stacklevel=3,
            )
    try:
        affine = np.asarray(img.affine, dtype=np.float64)
    except _NIBABEL_READ_ERRORS as err:
        raise GeometryError(f"the header's affine is unusable ({_short(err)})", label) from err
    try:
        data = np.asanyarray(img.dataobj)
    except _NIBABEL_READ_ERRORS as err:
        raise ImageReadError(
            f"the image data cannot be read: the file is truncated or corrupt ({_short(err)})",
            label,
        ) from err
    return np.asarray(data), affine


def _raw_nifti_pixdim(p: Path, header_class) -> np.ndarray | None:
    """pixdim[1:4] as stored in the file (None if the header cannot be re-read)."""
    try:
        with nib.openers.ImageOpener(p) as f:
            raw = header_class.from_fileobj(f, check=False)
        return np.asarray(raw["pixdim"][1:4], dtype=np.float64)
    except _NIBABEL_READ_ERRORS:
        return None


def _read_itk(p: Path, label: str) -> tuple[np.ndarray, np.ndarray]:
    try:
        img = sitk.ReadImage(str(p))
    except RuntimeError as err:
        raise ImageReadError(
            f"not a readable MetaImage/NRRD image ({_itk_reason(err)}); truncated, corrupt, "
            "or not an image file?",
            label,
        ) from err
    if img.GetNumberOfComponentsPerPixel() != 1:
        raise ImageReadError(
            f"has {img.GetNumberOfComponentsPerPixel()} components per voxel (a vector or "
            "colour image); SAVO needs one scalar value per voxel",
            label,
        )
    dim = img.GetDimension()
    arr = sitk.GetArrayFromImage(img)  # [.., k, j, i]
    data = np.ascontiguousarray(arr.transpose(tuple(range(arr.ndim))[::-1]))  # [i, j, k, ..]
    if dim != 3:
        # let _to_3d explain (2-D, or 4-D with more than one volume)
        return data, np.eye(4)
    spacing = np.asarray(img.GetSpacing(), dtype=np.float64)
    direction = np.asarray(img.GetDirection(), dtype=np.float64).reshape(3, 3)
    origin = np.asarray(img.GetOrigin(), dtype=np.float64)
    lps = np.eye(4)
    lps[:3, :3] = direction * spacing[None, :]
    lps[:3, 3] = origin
    return data, LPS_TO_RAS @ lps


def _short(err: BaseException) -> str:
    text = str(err).strip().splitlines()
    msg = text[0] if text else ""
    msg = msg if len(msg) <= 160 else msg[:157] + "..."
    return msg or type(err).__name__  # the library's words; its class name only if none


def _itk_reason(err: RuntimeError) -> str:
    lines = [ln.strip() for ln in str(err).splitlines() if ln.strip()]
    for ln in lines:
        if "description:" in ln.lower():
            return ln.split(":", 1)[1].strip()[:160]
    return (lines[-1] if lines else "ITK could not read it")[:160]
