"""What the Inspect tab shows for a tree, computed by the analysis layer (no Qt here).

:func:`inspect_tree` runs in a worker thread: the morphometry beside BraVa
(:func:`savo_gui.analysis.compare.compare`, MRI emulation included, as the paper compares),
the paper's figures (:func:`savo_gui.analysis.figures.comparison_figures`) and the territory
volumes and flows (:func:`savo_gui.analysis.territories.label_tissue`). The BraVa reference
analysis takes seconds, so :class:`ReferenceCache` keeps it once made.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field

import numpy as np

from savo_gui.analysis.compare import Comparison, analyse_reference_set, compare
from savo_gui.analysis.figures import comparison_figures
from savo_gui.analysis.territories import TerritoryMap, label_tissue, split_territories
from savo_gui.io.trees import read_reference_trees
from savo_gui.model.tree import VascularTree

from .tree_colours import N_TERRITORIES

__all__ = ["Inspection", "inspect_tree", "ReferenceCache"]


class ReferenceCache:
    """The BraVa reference set, analysed on first use (thread-safe); None if unavailable."""

    def __init__(self):
        self._lock = threading.Lock()
        self._ref = None
        self._error: str | None = None
        self._done = False

    def get(self):
        with self._lock:
            if not self._done:
                try:
                    self._ref = analyse_reference_set(read_reference_trees())
                except (OSError, ValueError) as e:
                    self._error = f"BraVa reference trees unavailable ({e})"
                self._done = True
            return self._ref, self._error


@dataclass
class Inspection:
    comparison: Comparison | None
    territories: TerritoryMap | None
    figures: dict = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    summary: str = ""


def inspect_tree(
    vt: VascularTree, tissue, params, cache: ReferenceCache, seed: int = 0
) -> Inspection:
    """Everything the Inspect tab shows for the tree ``vt`` (the model tree) in ``tissue``."""
    notes: list[str] = []
    ref, err = cache.get()
    if err:
        notes.append(err)
    comp = compare(vt, ref, rng=np.random.default_rng(seed))
    notes += comp.raw.notes
    figs = comparison_figures(comp)
    tmap = None
    if tissue is not None:
        terr = split_territories(vt.segments(), k=N_TERRITORIES)
        tmap = label_tissue(
            terr, tissue, q_grey_per_s=params.q_grey_per_s, q_white_per_s=params.q_white_per_s
        )
    return Inspection(comp, tmap, figs, notes, vt.summary())
