"""The embedded demo: the left hemisphere of the MNI ICBM152 2009a symmetric template at 2 mm,
a root at the left ICA terminus, and a population TOF vessel map as its angiogram, so the
whole pipeline runs with no user files and no network.

The files live in ``resources/demo/`` of the source tree and are made by
``resources/make_demo.py`` from nilearn's copy of the templates and the braincharter vessel
map (see ``resources/demo/README.md`` for provenance and licences)::

    from savo_gui.io.demo import load_demo
    demo = load_demo()
    demo.tissue, demo.root_mm, demo.angiogram, demo.notices
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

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
    "DEMO_ROOT_MM",
    "DEMO_FILES",
    "build_demo_tissue",
    "build_demo_angiogram",
]

#: Left ICA terminus / M1 origin in MNI mm, measured on the braincharter TOF vessel map
#: (PROVENANCE.md; the vessel map is saturated, all 41 subjects, there).
DEMO_ROOT_MM = (-14.0, 3.0, -21.0)

DEMO_FILES = {
    "tissue": "tissue_mni152_2009a_sym_left_2mm.nii.gz",
    "angiogram": "angiogram_braincharter_left_1mm.nii.gz",
    "metadata": "demo.json",
    "notice_tissue": "LICENSE-MNI.txt",
    "notice_angiogram": "LICENSE-angiogram.txt",
}


@dataclass(frozen=True)
class Demo:
    """The demo's data.

    Attributes
    ----------
    tissue : Tissue
        Left hemisphere grey/white labels, 2 mm, MNI (world x < 0).
    root_mm : (3,) array
        The default root, world (MNI) mm.
    angiogram : Volume
        The vessel map (fraction of 41 subjects with a vessel, 0..1) on the tissue grid
        refined x2 (1 mm voxels, same world box), so a point picked on it is in the tissue's
        world space.
    notices : dict
        Licence texts: ``{"tissue": ..., "angiogram": ...}``; they must travel with the data.
    metadata : dict
        The content of ``demo.json`` (sources, rule, volumes).
    directory : Path
        Where the files were read from.
    """

    tissue: Tissue
    root_mm: np.ndarray
    angiogram: Volume
    notices: dict = field(default_factory=dict)
    metadata: dict = field(default_factory=dict)
    directory: Path | None = None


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


def load_demo(directory=None) -> Demo:
    """Load the embedded demo (no network, no user files).

    Parameters
    ----------
    directory : path-like, optional
        Folder with the demo files (default: :func:`demo_directory`).

    Returns
    -------
    Demo
    """
    d = Path(directory) if directory is not None else demo_directory()
    meta_path = d / DEMO_FILES["metadata"]
    try:
        meta = json.loads(meta_path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as err:
        raise InputError(f"the demo metadata cannot be read ({err})", meta_path) from err
    tissue = load_labels_nifti(d / DEMO_FILES["tissue"], name="demo: MNI152 2009a sym, left, 2 mm")
    raw = read_volume(d / DEMO_FILES["angiogram"], name="demo: braincharter TOF vessel map")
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
    root = np.asarray(meta.get("root_mm", DEMO_ROOT_MM), dtype=np.float64)
    return Demo(tissue, root, angio, notices, meta, d)


# --- building (used by resources/make_demo.py) ------------------------------------------


def build_demo_tissue(
    grey_path,
    white_path,
    *,
    threshold: float = 0.5,
    voxel_mm: float = 2.0,
    side: str = "left",
    margin_voxels: int = 2,
) -> tuple[Tissue, dict]:
    """The demo tissue from the MNI grey/white probability templates.

    Steps (the rule of the svVascularize peer tissue, shared/data/peers): threshold at 1 mm
    (grey if p_grey >= t and p_grey >= p_white; white if p_white >= t and p_white > p_grey),
    keep one hemisphere (left: world x < 0), downscale to ``voxel_mm`` by the majority rule
    (:func:`~savo_gui.io.resample.downscale_labels`: for 2 mm, tissue where at least 4 of the
    8 voxels of a 2x2x2 block are tissue, the more frequent of grey/white, grey on a tie), and
    crop to the tissue with a margin.

    Returns
    -------
    (Tissue, dict)
        The tissue and the grey/white volumes (ml) after each step.
    """
    full = tissue_from_probabilities(read_volume(grey_path), read_volume(white_path), threshold)
    half = split_hemisphere(full, side, 0.0)
    small = downscale_labels(half, voxel_mm)
    out = crop_to_tissue(small, margin_voxels, name=f"MNI152 2009a sym, {side}, {voxel_mm:g} mm")
    vols = {
        step: {"grey_ml": round(t.grey_ml, 3), "white_ml": round(t.white_ml, 3)}
        for step, t in (("threshold_1mm", full), ("hemisphere_1mm", half), ("downscaled", out))
    }
    return out, vols


def build_demo_angiogram(vessel_path, tissue: Tissue, *, refine: int = 2) -> Volume:
    """The demo angiogram: the vessel map trilinearly resampled onto the tissue grid refined
    by ``refine`` (2 -> 1 mm for 2 mm tissue), as uint8 = round(255 * fraction)."""
    vessels = read_volume(vessel_path)
    shape, affine = refined_grid(tissue.shape, tissue.affine, refine)
    res = resample_to_grid(vessels, shape, affine, order=1)
    data = np.clip(np.round(res.data.astype(np.float64) * 255.0), 0, 255).astype(np.uint8)
    return Volume(data, affine, name="braincharter vessel map (resampled)", meta=res.meta)
