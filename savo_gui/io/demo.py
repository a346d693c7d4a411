"""The embedded demos, so the whole pipeline runs with no user files and no network:

- ``"left-hemisphere"`` (the default): the left hemisphere of the MNI ICBM152 2009a symmetric
  template at 2 mm, one root at the left ICA terminus;
- ``"whole-brain"``: both hemispheres, cerebellum and brain stem of the same template at
  2 mm, with three inlets located on its angiogram: the left and right ICA termini and the
  basilar tip (:data:`WHOLE_BRAIN_INLET_PRIORS_MM`, :func:`locate_inlet`).

Each comes with a population TOF vessel map as its angiogram. The files live in
``resources/demo/`` of the source tree and are made by ``resources/make_demo.py`` from
nilearn's copy of the templates and the braincharter vessel map (see
``resources/demo/README.md`` for provenance and licences)::

    from savo_gui.io.demo import load_demo
    demo = load_demo()                # or load_demo("whole-brain")
    demo.tissue, demo.root_mm, demo.angiogram, demo.notices, demo.inlets
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy import ndimage

from savo_gui.core.tissue import Tissue

from .errors import InputError
from .hemisphere import split_hemisphere
from .image import Volume, read_volume
from .resample import crop_to_tissue, downscale_labels, refined_grid, resample_to_grid
from .segmentation import tissue_from_probabilities
from .volumes import load_labels_nifti

__all__ = [
    "Demo",
    "load_demo",
    "demo_directory",
    "demo_name_for",
    "DEMO_NAMES",
    "DEMO_ROOT_MM",
    "DEMO_FILES",
    "WHOLE_BRAIN_INLET_PRIORS_MM",
    "INLET_SEARCH_RADIUS_MM",
    "build_demo_tissue",
    "build_demo_angiogram",
    "locate_inlet",
]

#: The demos :func:`load_demo` knows, the default first.
DEMO_NAMES = ("left-hemisphere", "whole-brain")

#: Left ICA terminus / M1 origin in MNI mm, measured on the braincharter TOF vessel map
#: (PROVENANCE.md; the vessel map is saturated, all 41 subjects, there).
DEMO_ROOT_MM = (-14.0, 3.0, -21.0)

DEMO_FILES = {
    "tissue": "tissue_mni152_2009a_sym_left_2mm.nii.gz",
    "angiogram": "angiogram_braincharter_left_1mm.nii.gz",
    "tissue_whole_brain": "tissue_mni152_2009a_sym_whole_2mm.nii.gz",
    "angiogram_whole_brain": "angiogram_braincharter_whole_1mm.nii.gz",
    "metadata": "demo.json",
    "notice_tissue": "LICENSE-MNI.txt",
    "notice_angiogram": "LICENSE-angiogram.txt",
}

#: For each demo: its tissue and angiogram keys in :data:`DEMO_FILES`, the tissue's name, and
#: where its metadata are in ``demo.json`` (None: the top level, as before the whole brain).
_DEMOS = {
    "left-hemisphere": ("tissue", "angiogram", "demo: MNI152 2009a sym, left, 2 mm", None),
    "whole-brain": (
        "tissue_whole_brain",
        "angiogram_whole_brain",
        "demo: MNI152 2009a sym, whole brain, 2 mm",
        "whole-brain",
    ),
}

#: Where :func:`locate_inlet` starts for the whole-brain demo's three inlets (name, MNI mm):
#: the positions measured by eye on the braincharter vessel map (PROVENANCE.md, +-3 mm),
#: the left ICA terminus first (the document's root until the GUI takes several inlets).
WHOLE_BRAIN_INLET_PRIORS_MM = (
    ("ICA-L", (-14.0, 3.0, -21.0)),
    ("ICA-R", (14.0, 4.0, -21.0)),
    ("BA", (0.0, -12.0, -21.0)),
)

#: The ball (mm) around a prior in which :func:`locate_inlet` looks: twice the priors' +-3 mm,
#: so a prior off by that much still finds the same vessel, and under half the 20 mm between
#: an ICA terminus and the basilar tip, so it never reaches the next inlet's vessel.
INLET_SEARCH_RADIUS_MM = 6.0


@dataclass(frozen=True)
class Demo:
    """A demo's data.

    Attributes
    ----------
    tissue : Tissue
        Grey/white labels, 2 mm, MNI: the left hemisphere (world x < 0) or the whole brain.
    root_mm : (3,) array
        The default root, world (MNI) mm: the first of ``inlets``.
    angiogram : Volume
        The vessel map (fraction of 41 subjects with a vessel, 0..1) on the tissue grid
        refined x2 (1 mm voxels, same world box), so a point picked on it is in the tissue's
        world space.
    notices : dict
        Licence texts: ``{"tissue": ..., "angiogram": ...}``; they must travel with the data.
    metadata : dict
        The left hemisphere: the content of ``demo.json``; the whole brain: its section of it
        (``demo.json["whole-brain"]``: sources, rule, volumes, how the inlets were located).
    directory : Path
        Where the files were read from.
    inlets : tuple of (str, (x, y, z))
        The demo's inlets, name and world (MNI) mm: ``(("root", DEMO_ROOT_MM),)`` for the left
        hemisphere; ICA-L, ICA-R and BA for the whole brain.
    name : str
        Which demo (one of :data:`DEMO_NAMES`).
    """

    tissue: Tissue
    root_mm: np.ndarray
    angiogram: Volume
    notices: dict = field(default_factory=dict)
    metadata: dict = field(default_factory=dict)
    directory: Path | None = None
    inlets: tuple = ()
    name: str = DEMO_NAMES[0]


def demo_directory() -> Path:
    """The folder holding the demo files: ``resources/demo`` beside the package, or inside a
    frozen (PyInstaller) application's bundle."""
    candidates = []
    if getattr(sys, "frozen", False) and hasattr(sys, "_MEIPASS"):
        candidates.append(Path(sys._MEIPASS) / "resources" / "demo")
    candidates.append(Path(__file__).resolve().parents[2] / "resources" / "demo")
    for c in candidates:
        if (c / DEMO_FILES["metadata"]).is_file():
            return c
    raise InputError(
        "the demo data are missing (looked in "
        + ", ".join(str(c) for c in candidates)
        + "); regenerate them with `python resources/make_demo.py`"
    )


def _read_metadata(d: Path) -> dict:
    meta_path = d / DEMO_FILES["metadata"]
    try:
        return json.loads(meta_path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as err:
        raise InputError(f"the demo metadata cannot be read ({err})", meta_path) from err


def load_demo(name: str = DEMO_NAMES[0], directory=None) -> Demo:
    """Load an embedded demo (no network, no user files).

    Parameters
    ----------
    name : str
        One of :data:`DEMO_NAMES`: ``"left-hemisphere"`` (default) or ``"whole-brain"``.
    directory : path-like, optional
        Folder with the demo files (default: :func:`demo_directory`).

    Returns
    -------
    Demo
    """
    if name not in _DEMOS:
        raise InputError(f"there is no demo {name!r}; the demos are " + ", ".join(DEMO_NAMES))
    tissue_key, angio_key, tissue_name, section = _DEMOS[name]
    d = Path(directory) if directory is not None else demo_directory()
    meta = _read_metadata(d)
    if section is not None:
        if not isinstance(meta.get(section), dict):
            raise InputError(
                f"the demo metadata hold no {section!r} section; regenerate them with "
                "`python resources/make_demo.py`",
                d / DEMO_FILES["metadata"],
            )
        meta = meta[section]
    tissue = load_labels_nifti(d / DEMO_FILES[tissue_key], name=tissue_name)
    raw = read_volume(d / DEMO_FILES[angio_key], name="demo: braincharter TOF vessel map")
    scale = float(meta.get("angiogram", {}).get("scale", 255))
    angio = Volume(
        raw.data.astype(np.float32) / np.float32(scale),
        raw.affine,
        raw.name,
        meta=dict(raw.meta, scale=scale),
    )
    notices = {}
    for key in ("tissue", "angiogram"):
        p = d / DEMO_FILES[f"notice_{key}"]
        try:
            notices[key] = p.read_text(encoding="utf-8")
        except OSError as err:
            raise InputError(f"the demo's licence notice is missing ({err})", p) from err
    if section is None:
        root = np.asarray(meta.get("root_mm", DEMO_ROOT_MM), dtype=np.float64)
        inlets = (("root", tuple(float(v) for v in root)),)
    else:
        inlets = tuple(
            (str(i["name"]), tuple(float(v) for v in i["xyz_mm"])) for i in meta["inlets"]
        )
        root = np.asarray(inlets[0][1], dtype=np.float64)
    return Demo(tissue, root, angio, notices, meta, d, inlets, name)


def demo_name_for(tissue: Tissue, directory=None) -> str | None:
    """Which demo ``tissue`` is (its grid is the demo's: same shape and world box), from
    ``demo.json`` alone; None if it is none of them. A reopened demo run reads its tissue
    from the run directory, so this is how the window finds the angiogram that goes with it."""
    d = Path(directory) if directory is not None else demo_directory()
    meta = _read_metadata(d)
    for name, (_t, _a, _n, section) in _DEMOS.items():
        info = (meta if section is None else meta.get(section, {})).get("tissue", {})
        if list(tissue.shape) == info.get("shape") and np.allclose(
            tissue.voxel_size_mm, info.get("voxel_mm", ())
        ):
            origin = info.get("origin_mm")
            if origin is None or np.allclose(tissue.voxel_to_world_mm([0, 0, 0]), origin):
                return name
    return None


# --- building (used by resources/make_demo.py) ------------------------------------------


def build_demo_tissue(
    grey_path,
    white_path,
    *,
    threshold: float = 0.5,
    voxel_mm: float = 2.0,
    side: str | None = "left",
    margin_voxels: int = 2,
) -> tuple[Tissue, dict]:
    """The demo tissue from the MNI grey/white probability templates.

    Steps (the rule of the svVascularize peer tissue, shared/data/peers): threshold at 1 mm
    (grey if p_grey >= t and p_grey >= p_white; white if p_white >= t and p_white > p_grey),
    keep one hemisphere (left: world x < 0; ``side=None`` keeps the whole brain), downscale
    to ``voxel_mm`` by the majority rule (:func:`~savo_gui.io.resample.downscale_labels`: for
    2 mm, tissue where at least 4 of the 8 voxels of a 2x2x2 block are tissue, the more
    frequent of grey/white, grey on a tie), and crop to the tissue with a margin.

    Returns
    -------
    (Tissue, dict)
        The tissue and the grey/white volumes (ml) after each step.
    """
    full = tissue_from_probabilities(read_volume(grey_path), read_volume(white_path), threshold)
    part = full if side is None else split_hemisphere(full, side, 0.0)
    small = downscale_labels(part, voxel_mm)
    where = "whole brain" if side is None else side
    out = crop_to_tissue(small, margin_voxels, name=f"MNI152 2009a sym, {where}, {voxel_mm:g} mm")
    steps = [("threshold_1mm", full)]
    if side is not None:
        steps.append(("hemisphere_1mm", part))
    steps.append(("downscaled", out))
    vols = {s: {"grey_ml": round(t.grey_ml, 3), "white_ml": round(t.white_ml, 3)} for s, t in steps}
    return out, vols


def build_demo_angiogram(vessel_path, tissue: Tissue, *, refine: int = 2) -> Volume:
    """The demo angiogram: the vessel map trilinearly resampled onto the tissue grid refined
    by ``refine`` (2 -> 1 mm for 2 mm tissue), as uint8 = round(255 * fraction)."""
    vessels = read_volume(vessel_path)
    shape, affine = refined_grid(tissue.shape, tissue.affine, refine)
    res = resample_to_grid(vessels, shape, affine, order=1)
    data = np.clip(np.round(res.data.astype(np.float64) * 255.0), 0, 255).astype(np.uint8)
    return Volume(data, affine, name="braincharter vessel map (resampled)", meta=res.meta)


def locate_inlet(
    angiogram: Volume, prior_mm, radius_mm: float = INLET_SEARCH_RADIUS_MM
) -> tuple[np.ndarray, float]:
    """An inlet on an angiogram: the vessel voxel at the middle of the brightest vessel near
    an anatomical prior.

    1. Take the angiogram's voxels whose centres lie within ``radius_mm`` of ``prior_mm``.
    2. Keep those at the ball's maximum value (on the braincharter map: saturated, every
       subject has a vessel there) and, of their 26-connected pieces, the one holding the
       such voxel nearest to the prior.
    3. Return the voxel of that piece nearest to its centroid (a voxel of the vessel itself,
       unlike the centroid of a curved piece) and the angiogram's value there.

    Deterministic (ties go to the first voxel in index order), and on the demo it moves by at
    most 1.5 mm when a prior moves by 3 mm along any axis (tests/io/test_demo_whole_brain.py).

    Parameters
    ----------
    angiogram : Volume
        The angiogram (any value range; brighter = more vessel).
    prior_mm : 3 floats
        Where to start, world mm.
    radius_mm : float
        The search ball's radius, mm.

    Returns
    -------
    (xyz_mm, value) : ((3,) array, float)

    Raises
    ------
    InputError
        No voxel centre lies in the ball (the prior is off the angiogram).
    """
    prior = np.asarray(prior_mm, dtype=np.float64).reshape(3)
    c = angiogram.world_mm_to_voxel(prior)
    reach = float(radius_mm) / float(np.min(angiogram.voxel_size_mm))
    shape = np.asarray(angiogram.shape)
    lo = np.clip(np.floor(c - reach).astype(int), 0, shape)
    hi = np.clip(np.ceil(c + reach).astype(int) + 1, 0, shape)
    sub = np.asarray(angiogram.data)[tuple(slice(a, b) for a, b in zip(lo, hi))]
    ijk = np.indices(sub.shape).reshape(3, -1).T + lo
    dist = np.linalg.norm(angiogram.voxel_to_world_mm(ijk) - prior, axis=1).reshape(sub.shape)
    ball = dist <= radius_mm
    if not np.any(ball):
        where = "(" + ", ".join(f"{v:.1f}" for v in prior) + ") mm"
        raise InputError(f"the inlet prior {where} is off the angiogram", angiogram.name)
    brightest = sub[ball].max()
    bright = ball & (sub == brightest)
    pieces, _n = ndimage.label(bright, structure=np.ones((3, 3, 3), dtype=bool))
    seed = np.unravel_index(np.argmin(np.where(bright, dist, np.inf)), sub.shape)
    piece = np.argwhere(pieces == pieces[seed]) + lo
    xyz = angiogram.voxel_to_world_mm(piece)
    best = piece[np.argmin(np.linalg.norm(xyz - xyz.mean(axis=0), axis=1))]
    return angiogram.voxel_to_world_mm(best), float(angiogram.data[tuple(best)])
