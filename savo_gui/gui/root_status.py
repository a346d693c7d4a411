"""What the line under the slice views says about an inlet, and whether Start may use them.

The judgement is io's :func:`~savo_gui.io.root.check_root`, the command line's too: a root it
refuses (outside the tissue volume, or no tissue within :data:`~savo_gui.io.root.MAX_GAP_MM`)
is an error and blocks Start; a root it warns about (deeper than
:data:`~savo_gui.io.root.DEEP_MM` inside tissue) is a warning and does not. This module only
words it, and adds what the angiogram shows around the root. No Qt here.

With several inlets the line is about the selected one (:func:`root_status` with its name),
and :func:`start_refusal` says which inlet, if any, keeps Start from using them all: one
outside the volume or far from tissue, or two sharing a name. A single inlet named
:data:`~savo_gui.model.forest.ROOT_NAME` is worded as the root, as before inlets had names.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from savo_gui.core.tissue import WHITE, Tissue
from savo_gui.io.errors import InputError
from savo_gui.io.image import Volume
from savo_gui.io.root import check_root
from savo_gui.model.forest import ROOT_NAME, InletError, check_inlets

__all__ = [
    "RootStatus",
    "root_status",
    "start_refusal",
    "inlet_words",
    "VESSEL_SEARCH_MM",
    "LEVELS",
]

#: the levels of a status, in rising order of harm ("none": no tissue or no root yet)
LEVELS = ("none", "ok", "warning", "error")
#: the angiogram is searched this far around the root for its brightest voxel
VESSEL_SEARCH_MM = 5.0


@dataclass(frozen=True)
class RootStatus:
    """The root's state for display.

    Attributes
    ----------
    level : str
        One of :data:`LEVELS`.
    text : str
        One line (it may wrap) for beside the views: where the root is and what is near it.
    reason : str
        Why Start cannot use the root ("" unless ``level == "error"``).
    """

    level: str
    text: str
    reason: str = ""

    @property
    def blocks_start(self) -> bool:
        return self.level == "error"


def _xyz(p) -> str:
    return "(" + ", ".join(f"{v:.1f}" for v in p) + ") mm"


def inlet_words(name: str = ROOT_NAME) -> tuple[str, str]:
    """(how a line starts, how a sentence names it) for inlet ``name``: ("Root", "the root")
    for :data:`~savo_gui.model.forest.ROOT_NAME`, else ("Inlet ICA-L", "inlet ICA-L")."""
    if name == ROOT_NAME:
        return "Root", "the root"
    if name.lower().startswith("inlet"):  # "inlet 2", not "inlet inlet 2"
        return name[0].upper() + name[1:], name
    return f"Inlet {name}", f"inlet {name}"


def root_status(
    tissue: Tissue | None, root_mm, angiogram: Volume | None = None, name: str = ROOT_NAME
) -> RootStatus:
    """Where inlet ``name`` at ``root_mm`` (world mm) sits in ``tissue``, worded for the line
    under the views.

    ``angiogram`` is the document's angiogram on the tissue grid (or a refinement of it);
    when given, the line adds its value at the root and the brightest value within
    :data:`VESSEL_SEARCH_MM`, and how far away that is.
    """
    head, it = inlet_words(name)
    the_it = it.replace("inlet ", "the inlet ")
    if tissue is None:
        return RootStatus("none", "Root: open a tissue or the demo first (File menu).")
    if root_mm is None:
        return RootStatus("none", "Root: not set. Click in a slice view to set it.")
    where = _xyz(root_mm)
    try:
        check = check_root(tissue, root_mm, warn=False)
    except InputError as e:
        return RootStatus(
            "error",
            f"{head} cannot be used: {e.reason.replace('the root', it)}. Start is disabled "
            "until it is moved.",
            f"move {it} nearer the tissue (see the line under the slice views)",
        )
    if check.label == "outside":
        near = tissue.label_at_world_mm(check.nearest_tissue_mm)
        matter = "white" if near == WHITE else "grey"
        text = (
            f"{head} {where}: outside grey and white matter, {check.distance_mm:.1f} mm from "
            f"the nearest {matter} matter"
        )
    else:
        text = f"{head} {where}: {check.depth_mm:.1f} mm deep inside {check.label} matter"
    off_vessel = False
    if angiogram is not None:
        note, off_vessel = _vessel_note(angiogram, np.asarray(root_mm, dtype=float))
        text += "; " + note
    if off_vessel and not check.warning:
        return RootStatus(
            "warning",
            f"{text}. {it[0].upper() + it[1:]} is not on a bright vessel of the angiogram: an "
            f"inlet is where an artery enters (is this {the_it} "
            "you meant? Start is allowed.)",
        )
    if check.warning:
        return RootStatus(
            "warning",
            f"{text}. Inlet arteries run on the surface (e.g. the ICA terminus, in CSF): "
            f"is this {the_it} you meant? (Start is allowed.)",
        )
    return RootStatus("ok", text + ".")


def start_refusal(tissue: Tissue | None, inlets) -> str:
    """Why Start cannot use ``inlets`` (a sequence of :class:`~savo_gui.model.forest.Inlet`)
    in ``tissue``, naming the inlet; "" when it can. Two inlets sharing a name, or one that
    io's :func:`~savo_gui.io.root.check_root` refuses (outside the tissue volume, or no tissue
    within reach), refuse Start; a deep inlet only warns (on its line)."""
    if tissue is None or not inlets:
        return ""
    try:
        check_inlets(inlets)
    except InletError as e:
        return str(e)
    for inlet in inlets:
        try:
            check_root(tissue, inlet.xyz_mm, warn=False)
        except InputError as e:
            _head, it = inlet_words(inlet.name)
            return (
                f"{it} cannot be used: {e.reason.replace('the root', it)}; move {it} nearer "
                "the tissue (see the line under the slice views)"
            )
    return ""


#: a root whose angiogram value is below this fraction of the brightest within
#: VESSEL_SEARCH_MM is "not on a bright vessel" (an amber line, never a refusal)
OFF_VESSEL_FRACTION = 0.5


def _vessel_note(angiogram: Volume, root_mm: np.ndarray) -> tuple[str, bool]:
    """The angiogram's value at the root and its brightest voxel within VESSEL_SEARCH_MM, and
    whether the root is off the vessel (:data:`OFF_VESSEL_FRACTION`)."""
    data = angiogram.data
    aff = np.asarray(angiogram.affine, dtype=float)
    ijk = np.linalg.solve(aff[:3, :3], root_mm - aff[:3, 3])
    shape = np.asarray(data.shape)
    at = np.floor(ijk + 0.5).astype(int)
    if np.any(at < 0) or np.any(at >= shape):
        return "the angiogram does not reach the root", False
    here = float(data[tuple(at)])
    step = np.abs(aff[:3, :3]).max(axis=0)  # voxel size along each index axis, mm
    reach = np.ceil(VESSEL_SEARCH_MM / np.maximum(step, 1e-9)).astype(int)
    lo, hi = np.maximum(at - reach, 0), np.minimum(at + reach + 1, shape)
    box = data[lo[0] : hi[0], lo[1] : hi[1], lo[2] : hi[2]]
    idx = np.stack(np.meshgrid(*(np.arange(a, b) for a, b in zip(lo, hi)), indexing="ij"), -1)
    world = idx @ aff[:3, :3].T + aff[:3, 3]
    dist = np.linalg.norm(world - root_mm, axis=-1)
    inside = dist <= VESSEL_SEARCH_MM
    vals = np.where(inside, box, -np.inf)
    k = np.unravel_index(int(np.argmax(vals)), vals.shape)
    best, d = float(vals[k]), float(dist[k])
    note = f"angiogram {here:.2f} here"
    if np.isfinite(best) and best > here:
        note += f", brightest within {VESSEL_SEARCH_MM:g} mm {best:.2f} at {d:.1f} mm"
    off = bool(np.isfinite(best) and best > 0 and here < OFF_VESSEL_FRACTION * best)
    return note, off
