"""Territory names from anatomy: where a sub-territory lies, not how much flow it takes.

:func:`anatomical_name` names a sub-territory from the centroid of its tissue in MNI RAS
coordinates (mm: x right, y anterior, z superior), first rule that matches
(``docs/analysis.md``, "Territory names"):

1. ``z < -25`` and ``y < -40``: ``cerebellar`` (SCA/AICA/PICA, the vertebrobasilar system);
2. ``y < -40``: ``PCA`` (occipital lobe, posterior and inferior temporal lobe);
3. ``z < -15`` and ``|x| < 12``: ``brainstem`` (basilar perforators);
4. ``|x| < 25``: ``ACA`` (medial frontal and parietal);
5. otherwise ``MCA`` (the lateral convexity).

Then ``-L`` (x < -2 mm) or ``-R`` (x > 2 mm) for the side. The thresholds follow the
arterial territory atlases in MNI space: the ACA's territory lies within ~20 mm of the midline
(centroid ~10 mm), the MCA's centroid ~40 mm out, the PCA behind the parieto-occipital sulcus
near y = -40 mm, the cerebellum below the tentorium. So the rule means something only when
the tissue is in MNI space: :func:`looks_like_mni` checks that the tissue's extent is a
brain's (or a hemisphere's) in MNI coordinates, and when it is not, callers name territories
by inlet and flow rank instead (``"ICA-L 1"``).

The colours go by name (the paper's palette: MCA yellow, ACA green, PCA purple; their
right-hand twins blue, cyan, red), so a territory keeps its colour whatever its flow rank.
This module also holds that palette (io.povray and the GUI take it from here).
"""

from __future__ import annotations

import numpy as np

from savo_gui.core.tissue import Tissue

__all__ = [
    "ANATOMICAL_NAMES",
    "TERRITORY_COLOURS",
    "MIRROR_COLOURS",
    "TRUNK_COLOUR",
    "MNI_BRAIN_BOX_MM",
    "anatomical_name",
    "looks_like_mni",
    "territory_name_colour",
]

#: the base names the rule gives, in the order of the palette
ANATOMICAL_NAMES = ("MCA", "ACA", "PCA", "cerebellar", "brainstem")

#: the paper's territory colours (RGB 0..1): MCA yellow, ACA green, PCA purple, then orange,
#: brown, pink; the mirror (right-hand) palette blue, cyan, red, olive, slate, teal
TERRITORY_COLOURS = np.array(
    [
        [1.00, 0.85, 0.00],  # 1: yellow
        [0.00, 0.70, 0.00],  # 2: green
        [0.55, 0.00, 0.80],  # 3: purple
        [1.00, 0.45, 0.00],  # 4: orange
        [0.60, 0.30, 0.10],  # 5: brown
        [1.00, 0.40, 0.70],  # 6: pink
    ]
)
MIRROR_COLOURS = np.array(
    [
        [0.00, 0.25, 1.00],  # 1: blue
        [0.00, 0.85, 0.85],  # 2: cyan
        [0.90, 0.00, 0.00],  # 3: red
        [0.45, 0.45, 0.00],  # 4: olive
        [0.30, 0.30, 0.60],  # 5: slate
        [0.00, 0.45, 0.35],  # 6: teal
    ]
)
TRUNK_COLOUR = np.array([0.55, 0.55, 0.55])

#: the ICBM152 brain's extent in MNI space (mm): x, y, z from .. to
MNI_BRAIN_BOX_MM = np.array([[-75.0, 75.0], [-110.0, 75.0], [-70.0, 85.0]])

_SIDE_MM = 2.0  # a centroid within this of the midline gets no side


#: inlet names of the posterior circulation: their sub-territories are never ACA or MCA
POSTERIOR_INLET_PREFIXES = ("BA", "VA", "basilar", "vertebr")


def is_posterior_inlet(name: str | None) -> bool:
    """Whether an inlet's name says it is the basilar or a vertebral artery."""
    return bool(name) and str(name).lower().startswith(
        tuple(p.lower() for p in POSTERIOR_INLET_PREFIXES)
    )


def anatomical_name(centroid_mm, inlet: str | None = None) -> str:
    """The territory name of a sub-territory whose tissue has this centroid (MNI RAS mm).

    A sub-territory of a posterior inlet (:func:`is_posterior_inlet`: BA, VA-L, ...) is
    cerebellar, brainstem or PCA, never ACA or MCA: the basilar feeds neither."""
    x, y, z = (float(v) for v in np.asarray(centroid_mm, dtype=float).reshape(3))
    posterior = is_posterior_inlet(inlet)
    if z < -25.0 and y < -40.0:
        base = "cerebellar"
    elif y < -40.0:
        base = "PCA"
    elif z < -15.0 and abs(x) < 12.0:
        base = "brainstem"
    elif posterior:
        base = "brainstem" if z < -15.0 else "PCA"
    elif abs(x) < 25.0:
        base = "ACA"
    else:
        base = "MCA"
    side = "-L" if x < -_SIDE_MM else ("-R" if x > _SIDE_MM else "")
    return base + side


def looks_like_mni(tissue: Tissue, margin_mm: float = 15.0) -> tuple[bool, str]:
    """Whether the tissue lies where a brain (or hemisphere) lies in MNI space, and why not.

    True when every tissue voxel centre is inside :data:`MNI_BRAIN_BOX_MM` grown by
    ``margin_mm`` and the tissue spans at least 100 mm front to back and 70 mm top to bottom
    (a brain, not a slab or a phantom). A subject's native-space scan usually fails (its
    origin is the scanner's); register it to MNI first, or name the territories yourself.
    """
    ijk = np.argwhere(tissue.mask)
    if ijk.size == 0:
        return False, "the tissue is empty"
    w = tissue.voxel_to_world_mm(ijk)
    lo, hi = w.min(axis=0), w.max(axis=0)
    box = MNI_BRAIN_BOX_MM
    outside = (lo < box[:, 0] - margin_mm) | (hi > box[:, 1] + margin_mm)
    if np.any(outside):
        a = int(np.flatnonzero(outside)[0])
        return False, (
            f"the tissue reaches {'xyz'[a]} = {lo[a]:.0f}..{hi[a]:.0f} mm, outside a brain in "
            "MNI space"
        )
    span = hi - lo
    if span[1] < 100.0 or span[2] < 70.0:
        return False, (
            f"the tissue spans {span[1]:.0f} mm front to back and {span[2]:.0f} mm top to "
            "bottom, less than a brain in MNI space"
        )
    return True, ""


def territory_name_colour(name: str, index: int = 0) -> tuple[float, float, float]:
    """The colour of a named territory: by its anatomical base name (MCA yellow, ACA green,
    PCA purple, cerebellar orange, brainstem brown; ``-R`` the mirror palette), any other name
    by ``index`` through the palette."""
    base, _, side = name.partition("-")
    palette = MIRROR_COLOURS if side == "R" else TERRITORY_COLOURS
    if base in ANATOMICAL_NAMES:
        k = ANATOMICAL_NAMES.index(base)
    else:
        k = index
    return tuple(float(v) for v in palette[k % len(palette)])
