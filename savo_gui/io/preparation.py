"""How a tissue is prepared from a user's files: one recipe the command line's flags and the
desktop application's dialog both fill in, that loads the tissue and says, in a run
directory's params.toml ``[source]`` table, how it was made.

    prep = TissuePreparation("labels", ("aseg.nii.gz",), voxel_mm=2.0, hemisphere="left")
    tissue = prep.load()           # io.volumes.load_tissue with the paper's preparation
    prep.describe()                # "aseg.nii.gz, left hemisphere, 2 mm voxels"
    prep.as_source()               # {"tissue_kind": "labels", "tissue_files": [...], ...}
"""

from __future__ import annotations

import math
import re
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from savo_gui.core.tissue import Tissue

from .errors import InputError
from .image import ITK_SUFFIXES, NIBABEL_SUFFIXES
from .volumes import load_tissue

__all__ = [
    "TissuePreparation",
    "HEMISPHERES",
    "KIND_FILES",
    "PREPARATION_SOURCE_KEYS",
    "tissue_facts",
    "file_voxel_mm",
]

#: which hemisphere to keep: both (no cut), or the subject's left or right of the midline
HEMISPHERES = ("both", "left", "right")
#: the files each kind of tissue is made from, in order, in plain words
KIND_FILES = {
    "labels": ("label map",),
    "probabilities": ("grey matter probability map", "white matter probability map"),
    "t1": ("T1 image", "brain mask"),
}
#: the keys :meth:`TissuePreparation.as_source` may write into params.toml's ``[source]``
PREPARATION_SOURCE_KEYS = (
    "tissue_kind",
    "tissue_files",
    "grey_labels",
    "white_labels",
    "threshold",
    "voxel_mm",
    "hemisphere",
    "midline",
)
_IMAGE_ENDING = re.compile(r"\.(nii\.gz|nii|mgz|mgh|mha|mhd|nrrd|nhdr)$", re.IGNORECASE)


def _stem(path: str) -> str:
    return _IMAGE_ENDING.sub("", Path(path).name)


def _mm(v: float) -> str:
    return f"{v:g} mm"


@dataclass(frozen=True)
class TissuePreparation:
    """A tissue's files and how they are prepared.

    Parameters
    ----------
    kind : {"labels", "probabilities", "t1"}
        A label map (one file); grey and white probability maps (two files, grey first); a
        T1 image and its brain mask (two files, T1 first).
    paths : sequence of str
        The files (:data:`KIND_FILES` says which).
    grey_labels, white_labels : ints, optional
        A label map's values that are grey and white matter (both or neither).
    threshold : float
        Probability maps: a voxel is grey (white) where its grey (white) probability is at
        least this and the larger of the two (0.5).
    voxel_mm : float, optional
        Downscale to voxels of this size by majority, as the paper does (2 mm); None keeps
        the file's. Never finer than the file's voxels.
    hemisphere : {"both", "left", "right"}
        Keep one hemisphere, cut at the midline, before downscaling.
    midline : float or "estimate"
        Where the midline is: world x in mm (0: MNI space), or "estimate" (the plane of the
        image's best left-right symmetry).

    A prepared tissue (one hemisphere, or downscaled) is cropped to its tissue with a
    two-voxel margin, as the embedded demo was.
    """

    kind: str
    paths: tuple[str, ...]
    grey_labels: tuple[int, ...] | None = None
    white_labels: tuple[int, ...] | None = None
    threshold: float = 0.5
    voxel_mm: float | None = None
    hemisphere: str = "both"
    midline: float | str = 0.0

    def __post_init__(self):
        set_ = object.__setattr__
        set_(self, "paths", tuple(str(p) for p in self.paths))
        if self.kind not in KIND_FILES:
            raise InputError(
                f"a tissue is a label map, probability maps or a T1 with a mask, not {self.kind!r}"
            )
        want = KIND_FILES[self.kind]
        if len(self.paths) != len(want):
            raise InputError(
                f"{' and '.join(want)}: {len(want)} file{'s' * (len(want) > 1)} needed, "
                f"{len(self.paths)} given"
            )
        for name in ("grey_labels", "white_labels"):
            v = getattr(self, name)
            if v is not None:
                set_(self, name, tuple(int(x) for x in v))
        if (self.grey_labels is None) != (self.white_labels is None):
            raise InputError("give the label values of both grey and white matter, or neither")
        if self.grey_labels is not None and self.kind != "labels":
            raise InputError("label values belong to a label map, not to a " + want[0])
        t = float(self.threshold)
        if not (0.0 < t <= 1.0):
            raise InputError(f"the probability threshold must be above 0 and at most 1, got {t:g}")
        set_(self, "threshold", t)
        if self.voxel_mm is not None:
            v = float(self.voxel_mm)
            if not math.isfinite(v) or v <= 0:
                raise InputError(f"the voxel size must be a positive number of mm, got {v:g}")
            set_(self, "voxel_mm", v)
        if self.hemisphere not in HEMISPHERES:
            raise InputError(f"hemisphere must be both, left or right, not {self.hemisphere!r}")
        if self.midline != "estimate":
            try:
                m = float(self.midline)
            except (TypeError, ValueError):
                m = math.nan
            if not math.isfinite(m):
                raise InputError(
                    f"the midline is an x position in mm or 'estimate', not {self.midline!r}"
                )
            set_(self, "midline", m)

    @property
    def prepared(self) -> bool:
        """Whether anything is done beyond reading: one hemisphere kept, or downscaled."""
        return self.hemisphere != "both" or self.voxel_mm is not None

    def name(self) -> str:
        """The tissue's name: the file's (a plain load: its path, as before), or, prepared,
        the file's name without its ending and what was done, "aseg (left, 2 mm)"."""
        if not self.prepared:
            return self.paths[0]
        base = (
            " + ".join(_stem(p) for p in self.paths)
            if self.kind == "probabilities"
            else (_stem(self.paths[0]))
        )
        done = [self.hemisphere] if self.hemisphere != "both" else []
        if self.voxel_mm is not None:
            done.append(_mm(self.voxel_mm))
        return f"{base} ({', '.join(done)})"

    def describe(self) -> str:
        """What is opened and how, in plain words: "aseg.nii.gz, left hemisphere (midline at
        x = 0 mm), 2 mm voxels"."""
        files = " + ".join(Path(p).name for p in self.paths)
        parts = [files]
        if self.kind == "probabilities" and self.threshold != 0.5:
            parts.append(f"probability threshold {self.threshold:g}")
        if self.hemisphere != "both":
            at = (
                "estimated from its symmetry"
                if self.midline == "estimate"
                else f"at x = {_mm(self.midline)}"
            )
            parts.append(f"{self.hemisphere} hemisphere (midline {at})")
        parts.append(
            "voxels as in the file" if self.voxel_mm is None else _mm(self.voxel_mm) + " voxels"
        )
        return ", ".join(parts)

    def load(self) -> Tissue:
        """Read and prepare the tissue (:func:`~savo_gui.io.volumes.load_tissue`).

        Raises
        ------
        InputError
            Any unusable file or choice; the message names the file and what to do.
        """
        src = self.paths if len(self.paths) > 1 else self.paths[0]
        tissue = load_tissue(
            src,
            kind=self.kind,
            grey_labels=self.grey_labels,
            white_labels=self.white_labels,
            threshold=self.threshold,
            voxel_mm=self.voxel_mm,
            hemisphere=None if self.hemisphere == "both" else self.hemisphere,
            plane=self.midline,
            crop=self.prepared,
        )
        if self.prepared:
            tissue.name = self.name()
        return tissue

    # --- records: params.toml's [source], sessions ---
    def as_source(self) -> dict:
        """params.toml ``[source]`` keys (:data:`PREPARATION_SOURCE_KEYS`): the files
        (absolute paths) and every choice that shaped the tissue."""
        out: dict = {
            "tissue_kind": self.kind,
            "tissue_files": [str(Path(p).expanduser().resolve()) for p in self.paths],
        }
        if self.grey_labels is not None:
            out["grey_labels"] = list(self.grey_labels)
            out["white_labels"] = list(self.white_labels)
        if self.kind == "probabilities":
            out["threshold"] = self.threshold
        out["voxel_mm"] = "keep" if self.voxel_mm is None else self.voxel_mm
        out["hemisphere"] = self.hemisphere
        if self.hemisphere != "both":
            out["midline"] = self.midline
        return out

    def as_dict(self) -> dict:
        """A JSON-able record (a session's ``tissue``: ``kind`` and ``paths`` first)."""
        d = asdict(self)
        d["paths"] = list(self.paths)
        for k in ("grey_labels", "white_labels"):
            if d[k] is not None:
                d[k] = list(d[k])
        return d

    @classmethod
    def from_dict(cls, d: dict) -> TissuePreparation:
        """Back from :meth:`as_dict` (a session's ``tissue``; missing choices: defaults)."""
        keys = ("grey_labels", "white_labels", "threshold", "voxel_mm", "hemisphere", "midline")
        return cls(d["kind"], tuple(d.get("paths", ())), **{k: d[k] for k in keys if k in d})


def tissue_facts(tissue: Tissue, lines: bool = False) -> str:
    """The prepared tissue as a clinician reads it: "2 mm voxels, grey matter 251.3 ml,
    white matter 210.8 ml, 57,960 tissue voxels"; with ``lines``, the voxels on one line and
    the volumes on the next."""
    vs = tissue.voxel_size_mm
    size = (
        _mm(float(vs[0])) if max(vs) - min(vs) < 1e-6 else " x ".join(f"{v:g}" for v in vs) + " mm"
    )
    voxels = f"{size} voxels, {tissue.n_tissue_voxels:,} tissue voxels"
    volumes = f"grey matter {tissue.grey_ml:.1f} ml, white matter {tissue.white_ml:.1f} ml"
    return (
        f"{voxels}\n{volumes}"
        if lines
        else f"{size} voxels, {volumes}, {tissue.n_tissue_voxels:,} tissue voxels"
    )


def file_voxel_mm(path) -> tuple[float, float, float] | None:
    """The voxel size (mm) an image file's header gives, without reading its data (a dialog
    asks it while the user types); None when the file cannot tell (missing, not an image)."""
    p = Path(path)
    name = p.name.lower()
    try:
        if not p.is_file():
            return None
        if name.endswith(NIBABEL_SUFFIXES):
            import nibabel as nib

            aff = np.asarray(nib.load(str(p)).affine, dtype=np.float64)
            size = np.sqrt((aff[:3, :3] ** 2).sum(axis=0))
        elif name.endswith(ITK_SUFFIXES):
            import SimpleITK as sitk

            reader = sitk.ImageFileReader()
            reader.SetFileName(str(p))
            reader.ReadImageInformation()
            size = np.asarray(reader.GetSpacing()[:3], dtype=np.float64)
        else:
            return None
    except Exception:  # any unreadable header means "cannot tell"
        return None
    if size.shape != (3,) or not np.all(np.isfinite(size)) or np.any(size <= 0):
        return None
    return tuple(float(v) for v in size)
