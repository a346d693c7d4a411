"""Tissue in and out: :func:`load_tissue` (what the CLI's ``--tissue`` and the GUI's open
dialog call) and the run directory's label file (:func:`save_labels_nifti`,
:func:`load_labels_nifti`).

    load_tissue("labels.nii.gz")                                  # 0/1/2 or FreeSurfer map
    load_tissue("aseg.mgz", grey_labels=[3, 42], white_labels=[2, 41])
    load_tissue(("c1.nii", "c2.nii"), threshold=0.5)              # probability maps
    load_tissue(("t1.nii.gz", "brainmask.nii.gz"), kind="t1")     # mixture-model segmentation
    load_tissue(..., voxel_mm=2.0, hemisphere="left", crop=True)  # the paper's preparation
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from pathlib import Path

import nibabel as nib
import numpy as np

from savo_gui.core.tissue import GREY, OUTSIDE, WHITE, Tissue

from ..core.atomic import atomic_path
from .errors import HemisphereError, InputError, SegmentationError
from .hemisphere import SIDES, Plane, estimate_midsagittal_plane, split_hemisphere
from .image import Volume, read_volume
from .resample import crop_to_tissue, describe_volume_change, downscale_labels
from .segmentation import tissue_from_labels, tissue_from_probabilities, tissue_from_t1

__all__ = [
    "Volume",
    "read_volume",
    "load_tissue",
    "prepare_tissue",
    "save_labels_nifti",
    "load_labels_nifti",
    "KINDS",
]

log = logging.getLogger(__name__)

KINDS = ("auto", "labels", "probabilities", "t1")


def _paths(path_or_paths) -> list:
    if isinstance(path_or_paths, str | Path | Volume):
        return [path_or_paths]
    if isinstance(path_or_paths, Sequence):
        return list(path_or_paths)
    raise InputError(f"expected a path or a sequence of paths, got {path_or_paths!r}")


def _vol(p) -> Volume:
    return p if isinstance(p, Volume) else read_volume(p)


def load_tissue(
    path_or_paths,
    kind: str = "auto",
    *,
    grey_labels=None,
    white_labels=None,
    threshold: float = 0.5,
    voxel_mm=None,
    hemisphere: str | None = None,
    plane: Plane | float | str | None = None,
    crop: bool = False,
    name: str | None = None,
) -> Tissue:
    """Load grey/white tissue from a label map, a probability pair, or a T1 with a mask.

    Parameters
    ----------
    path_or_paths : path, Volume, or sequence of two
        One label map; or (grey, white) probability maps; or (T1, brain mask) with
        ``kind="t1"``.
    kind : {"auto", "labels", "probabilities", "t1"}
        "auto": one path is a label map, two are probability maps.
    grey_labels, white_labels : ints, optional
        Label values for a label map; every other value is outside. Without them the map must
        fit one convention cleanly, SAVO's 0/1/2 or FreeSurfer's aseg/SynthSeg labels
        (:func:`~savo_gui.io.segmentation.label_convention`); a map fitting neither is refused
        with its values, their volumes and the lists to give here.
    threshold : float
        Probability threshold for probability maps (0.5).
    voxel_mm : float or 3 floats, optional
        Downscale to this voxel size (:func:`~savo_gui.io.resample.downscale_labels`); never
        finer than the input's (:func:`prepare_tissue`).
    hemisphere : {"left", "right"}, optional
        Keep one hemisphere (:func:`~savo_gui.io.hemisphere.split_hemisphere`); applied before
        downscaling, on the finest grid.
    plane : Plane, float, "estimate" or None
        The mid-sagittal plane for ``hemisphere``: None = world x 0 (MNI), a number = x in
        mm, "estimate" = from the volume's left-right symmetry.
    crop : bool
        Crop the result to the tissue with a 2-voxel margin.
    name : str, optional
        Name of the tissue (default: from the file names).

    Returns
    -------
    Tissue
        Its grey/white volumes (ml) are logged at INFO and given by ``Tissue.summary()``.

    Raises
    ------
    InputError
        (or a subclass) for any unusable input; the message names the file.
    """
    if kind not in KINDS:
        raise InputError(f"kind must be one of {', '.join(KINDS)}, got {kind!r}")
    paths = _paths(path_or_paths)
    if kind == "auto":
        kind = {1: "labels", 2: "probabilities"}.get(len(paths), "")
        if not kind:
            raise InputError(
                f"give one label map or two files (grey and white probabilities; or a T1 and "
                f"a brain mask with kind='t1'), not {len(paths)}"
            )
    want = 1 if kind == "labels" else 2
    if len(paths) != want:
        what = {
            "labels": "a label map needs one file",
            "probabilities": "grey/white probability maps need two files: grey, then white",
            "t1": "a T1 with its brain mask needs two files: the T1 and its brain mask",
        }[kind]
        raise InputError(f"{what}; got {len(paths)}")
    if kind == "labels":
        tissue = tissue_from_labels(_vol(paths[0]), grey_labels, white_labels, name=name)
    elif kind == "probabilities":
        tissue = tissue_from_probabilities(_vol(paths[0]), _vol(paths[1]), threshold, name=name)
    else:
        tissue = tissue_from_t1(_vol(paths[0]), _vol(paths[1]), name=name)
    log.info("loaded %s", tissue.summary())
    return prepare_tissue(tissue, voxel_mm=voxel_mm, hemisphere=hemisphere, plane=plane, crop=crop)


def prepare_tissue(
    tissue: Tissue,
    *,
    voxel_mm=None,
    hemisphere: str | None = None,
    plane: Plane | float | str | None = None,
    crop: bool = False,
) -> Tissue:
    """The paper's preparation of a loaded tissue: keep one hemisphere, downscale, crop.

    The hemisphere is cut first, on the finest grid; downscaling is by majority
    (:func:`~savo_gui.io.resample.downscale_labels`) and only ever coarser: a ``voxel_mm``
    finer than the tissue's coarsest voxel axis is refused, one equal to its voxels changes
    nothing. Parameters as :func:`load_tissue`'s.

    Raises
    ------
    InputError
        A voxel size finer than the tissue's; no grey and white matter left on the side kept
        (with what to do: the midline is probably elsewhere).
    """
    if hemisphere is not None:
        if isinstance(plane, str):
            if plane != "estimate":
                raise InputError(f"plane must be a Plane, a number, 'estimate' or None: {plane!r}")
            plane = estimate_midsagittal_plane(tissue)
            log.info("estimated mid-sagittal plane: %s", plane)
        tissue = _one_hemisphere(tissue, hemisphere, plane)
        log.info("kept %s hemisphere: %s", hemisphere, tissue.summary())
    if voxel_mm is not None:
        target = np.broadcast_to(np.asarray(voxel_mm, dtype=np.float64), (3,))
        have = tissue.voxel_size_mm
        if np.any(target < have - 1e-6):

            def mm(v):
                return " x ".join(f"{x:g}" for x in v)

            raise InputError(
                f"its voxels are {mm(have)} mm: {mm(target)} mm voxels would be finer, and "
                f"preparation only makes them coarser; choose {float(have.max()):g} mm or "
                "more, or keep the voxel size",
                tissue.name,
            )
        if np.any(np.abs(target - have) > 1e-6):
            before = tissue
            tissue = downscale_labels(tissue, voxel_mm)
            log.info("downscaled: %s", describe_volume_change(before, tissue))
    if crop:
        tissue = crop_to_tissue(tissue, 2)
    return tissue


def _one_hemisphere(tissue: Tissue, side: str, plane) -> Tissue:
    """:func:`~savo_gui.io.hemisphere.split_hemisphere`, its failure said in plain words."""
    try:
        return split_hemisphere(tissue, side, plane)
    except SegmentationError as err:
        if side not in SIDES:
            raise
        pl = plane if isinstance(plane, Plane) else Plane.at_x(0.0 if plane is None else plane)
        where = (
            f"x = {pl.offset_mm:g} mm"
            if pl.normal == (1.0, 0.0, 0.0)
            else f"the plane tilted {pl.tilt_deg():.1f} degrees at {pl.offset_mm:.1f} mm"
        )
        raise HemisphereError(
            f"keeping the {side} hemisphere leaves no tissue, or only one of grey and white "
            f"matter (the midline was taken at {where}): is the head centred elsewhere in "
            "this image? Estimate the midline from the image's symmetry, give its position, "
            "or keep both hemispheres",
            tissue.name,
        ) from err


def _float32_exact(affine: np.ndarray) -> bool:
    return bool(np.array_equal(affine.astype(np.float32).astype(np.float64), affine))


def save_labels_nifti(tissue: Tissue, path) -> Path:
    """Write the tissue's labels (uint8: 0 outside, 1 grey, 2 white) with its affine.

    The affine goes into the sform (code 1, scanner) and, when it has no shear, the qform.
    NIfTI-1 stores them in float32: when the affine is not exactly representable in float32
    the file is written as NIfTI-2 (float64 header), so :func:`load_labels_nifti` always reads
    back the same labels and the same affine, bit for bit.

    Parameters
    ----------
    tissue : Tissue
    path : path-like
        Ends in ``.nii.gz`` (or ``.nii``).

    Returns
    -------
    Path
    """
    p = Path(path)
    if not (p.name.endswith(".nii.gz") or p.name.endswith(".nii")):
        raise InputError("a label file must end in .nii.gz or .nii", p)
    aff = np.asarray(tissue.affine, dtype=np.float64)
    cls = nib.Nifti1Image if _float32_exact(aff) else nib.Nifti2Image
    img = cls(tissue.labels.astype(np.uint8), aff)
    img.set_sform(aff, code=1)
    rs = aff[:3, :3]
    gram = rs.T @ rs
    if np.allclose(gram, np.diag(np.diag(gram)), atol=1e-9 * float(np.abs(gram).max())):
        img.set_qform(aff, code=1)
    else:
        img.set_qform(None, code=0)
    img.header.set_xyzt_units("mm")
    img.header["descrip"] = b"SAVO tissue: 0 outside, 1 grey, 2 white"
    img.set_data_dtype(np.uint8)
    p.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(p) as tmp:
        nib.save(img, tmp)
    return p


def load_labels_nifti(path, *, name: str | None = None) -> Tissue:
    """Read a 0/1/2 label file (as written by :func:`save_labels_nifti`) into a Tissue.

    Unlike :func:`load_tissue` nothing is guessed: the file must hold only 0, 1 and 2.
    """
    vol = read_volume(path)
    data = vol.data
    if not np.issubdtype(data.dtype, np.integer):
        if not np.all(np.isfinite(data)) or np.any(data != np.round(data)):
            raise SegmentationError("is not a label file: it holds non-integer values", path)
    vals = np.unique(data)
    bad = np.setdiff1d(vals, [OUTSIDE, GREY, WHITE])
    if bad.size:
        raise SegmentationError(
            f"holds label values {bad[:10].tolist()} besides 0/1/2; it is not a SAVO tissue "
            "file (use load_tissue to map other label values)",
            path,
        )
    return tissue_from_labels(vol, name=name or str(path))
