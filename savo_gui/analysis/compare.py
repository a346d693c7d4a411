"""Compare a generated tree with reference trees (BraVa), as the paper's Results do.

* :func:`analyse_reference_set` runs the morphometry on every reference tree, applies the
  paper's filter (discard a tree with any zero-radius point or whose MDDSO does not converge)
  and splits the kept trees by their number of MDDSO orders (the paper: mostly 5, some 6,
  analysed separately). Per-order tables pool the segments of all trees of a group.
* :func:`compare` puts a generated tree, raw and MRI-emulated, beside those groups, with the
  bifurcation exponents of all.

The reference trees are given as model trees; the BraVa CNG files (:func:`default_reference_dir`)
are read by :func:`savo_gui.io.trees.read_reference_trees` (analysis reads no files).
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from savo_gui.analysis.morphometry import (
    LogNormalFit,
    Morphometry,
    OrderTable,
    fit_lognormal,
    morphometry,
    pooled_order_table,
)
from savo_gui.analysis.mri_emulation import R_C_MM, emulate_mri
from savo_gui.analysis.realism import Realism, realism_score
from savo_gui.model.tree import VascularTree

__all__ = [
    "ReferenceSet",
    "analyse_reference_set",
    "default_reference_dir",
    "Comparison",
    "compare",
    "BRAVA_ENV",
]

BRAVA_ENV = "SAVO_BRAVA_DIR"
MIN_FIT_VALUES = 10  # fewer bifurcations with a root than this: no log-normal fit


def default_reference_dir() -> Path | None:
    """Where the BraVa CNG trees are: ``$SAVO_BRAVA_DIR``, else ``shared/data/brava/CNG``
    beside a development checkout (searched upwards from this package), else None."""
    env = os.environ.get(BRAVA_ENV)
    if env:
        return Path(env)
    here = Path(__file__).resolve()
    for up in here.parents:
        cand = up.parent / "shared" / "data" / "brava" / "CNG"
        if cand.is_dir():
            return cand
    return None


@dataclass
class ReferenceSet:
    """Morphometry of a set of reference trees, filtered and grouped as the paper does.

    Attributes
    ----------
    analyses : list of Morphometry
        Every tree read, in input order.
    kept : list of Morphometry
        Trees passing the filter (no zero radius, MDDSO converged).
    discarded : list of (str, str)
        Name and reason of every tree left out.
    """

    analyses: list[Morphometry]
    kept: list[Morphometry]
    discarded: list[tuple[str, str]]
    percentiles: tuple[float, float] = (25.0, 75.0)

    @classmethod
    def from_analyses(cls, analyses: Iterable[Morphometry], percentiles=None) -> ReferenceSet:
        """Filter already-analysed trees (no zero radius, MDDSO converged)."""
        analyses = list(analyses)
        kept, discarded = [], []
        for m in analyses:
            ok, why = m.kept_for_comparison
            if ok:
                kept.append(m)
            else:
                discarded.append((m.tree.name, why))
        if percentiles is None:
            percentiles = analyses[0].table.percentiles if analyses else (25.0, 75.0)
        return cls(analyses, kept, discarded, tuple(float(p) for p in percentiles))

    @property
    def n_read(self) -> int:
        return len(self.analyses)

    def group(self, n_orders: int) -> list[Morphometry]:
        """Kept trees with exactly ``n_orders`` MDDSO orders."""
        return [m for m in self.kept if m.n_orders == n_orders]

    @property
    def order_counts(self) -> dict[int, int]:
        out: dict[int, int] = {}
        for m in self.kept:
            out[m.n_orders] = out.get(m.n_orders, 0) + 1
        return dict(sorted(out.items()))

    def table(self, n_orders: int) -> OrderTable:
        """Per-MDDSO-order table pooled over the kept trees with ``n_orders`` orders."""
        grp = self.group(n_orders)
        if not grp:
            raise ValueError(f"no kept reference tree has {n_orders} MDDSO orders")
        return pooled_order_table(
            [(m.segments, m.mddso.order) for m in grp], scheme="mddso", percentiles=self.percentiles
        )

    def gamma(self, which: str = "kept") -> np.ndarray:
        """Bifurcation exponents pooled over the kept (or ``"all"``) trees (NaN: no root)."""
        src = self.kept if which == "kept" else self.analyses
        if not src:
            return np.zeros(0)
        return np.concatenate([m.gamma for m in src])

    def gamma_fit(self, which: str = "kept", method: str = "histogram") -> LogNormalFit:
        return fit_lognormal(self.gamma(which), method=method)

    def summary(self) -> str:
        counts = ", ".join(f"{v} with {k} orders" for k, v in self.order_counts.items())
        lines = [
            f"reference trees: {self.n_read} read, {len(self.kept)} kept ({counts}), "
            f"{len(self.discarded)} discarded"
        ]
        for name, why in self.discarded:
            lines.append(f"  discarded {name}: {why[:120]}")
        return "\n".join(lines)


def analyse_reference_set(
    trees: Iterable[VascularTree],
    *,
    radius: str = "mean",
    percentiles=(25.0, 75.0),
    max_iter: int = 100,
) -> ReferenceSet:
    """Morphometry of each reference tree, filtered as the paper does.

    Parameters
    ----------
    trees : iterable of VascularTree
        The reference trees (all BraVa subjects: :func:`savo_gui.io.trees.read_reference_trees`).
    radius, percentiles, max_iter :
        Passed to :func:`~savo_gui.analysis.morphometry.morphometry`.
    """
    analyses = [
        morphometry(t, radius=radius, percentiles=percentiles, max_iter=max_iter) for t in trees
    ]
    return ReferenceSet.from_analyses(analyses, percentiles)


@dataclass
class Comparison:
    """A generated tree (raw and MRI-emulated) beside reference groups.

    ``tables`` maps a series label to its per-MDDSO-order table, in plotting order;
    ``gammas`` maps a label to its bifurcation exponents; ``reference_fit`` is the log-normal
    fit of the kept reference trees' exponents.
    """

    raw: Morphometry
    emulated: Morphometry | None
    reference: ReferenceSet | None
    r_c_mm: float
    tables: dict[str, OrderTable] = field(default_factory=dict)
    gammas: dict[str, np.ndarray] = field(default_factory=dict)
    reference_fit: LogNormalFit | None = None
    #: the realism score of the emulated tree (of the tree itself without emulation)
    realism: Realism | None = None

    def format(self) -> str:
        out = []
        for label, tab in self.tables.items():
            out.append(tab.format(f"{label} (MDDSO, {tab.n_trees} tree(s))"))
        if self.reference_fit is not None:
            f = self.reference_fit
            out.append(
                f"reference gamma: {f.n} bifurcations with a root ({f.n_excluded} without); "
                f"log-normal fit mean {f.mean:.2f} (median {f.median:.2f}); sample mean "
                f"{f.sample_mean:.2f}, median {f.sample_median:.2f}"
            )
        if self.realism is not None:
            out.append(self.realism.format())
        return "\n\n".join(out)


def compare(
    tree: VascularTree,
    reference: ReferenceSet | None = None,
    *,
    r_c_mm: float = R_C_MM,
    alias_fraction: float = 0.2,
    rng,
    emulate: bool = True,
    groups: Sequence[int] = (5, 6),
    radius: str = "mean",
    percentiles=(25.0, 75.0),
    label: str = "generated",
) -> Comparison:
    """Morphometry of ``tree`` raw and MRI-emulated beside the reference groups.

    Parameters
    ----------
    tree : VascularTree
        The generated tree.
    reference : ReferenceSet or None
        The reference groups (:func:`analyse_reference_set`); None compares with nothing (the
        tables and exponents of the tree alone).
    r_c_mm, alias_fraction, rng :
        MRI emulation (:func:`~savo_gui.analysis.mri_emulation.emulate_mri`); ``rng`` required
        (it is not drawn from when ``emulate`` is False).
    emulate : bool
        Include the MRI-emulated tree (False for a tree that is itself traced from MRI).
    groups : sequence of int
        Reference groups by number of MDDSO orders (paper: 5 and 6); empty groups are skipped.
    label : str
        Series name of the tree in tables and figures.
    """
    raw = morphometry(tree, radius=radius, percentiles=percentiles)
    tables = {label: raw.table}
    gammas = {label: raw.gamma}
    emu = None
    if emulate:
        emu_tree = emulate_mri(tree, r_c_mm, alias_fraction=alias_fraction, rng=rng)
        emu = morphometry(emu_tree, radius=radius, percentiles=percentiles)
        tables[f"{label}, MRI-emulated (R_C {r_c_mm:g} mm)"] = emu.table
        gammas[f"{label}, MRI-emulated"] = emu.gamma
    fit = None
    realism = None
    if reference is not None and reference.kept:
        realism = realism_score(
            emu if emu is not None else raw,
            reference,
            emulated=emu is not None,
            r_c_mm=r_c_mm if emu is not None else None,
            raw=raw if emu is not None else None,
        )
        for n in groups:
            if reference.group(n):
                tables[f"BraVa {n}-order trees"] = reference.table(n)
        g = reference.gamma("kept")
        gammas["BraVa (kept trees)"] = g
        if np.count_nonzero(np.isfinite(g)) >= MIN_FIT_VALUES:
            fit = reference.gamma_fit("kept")
    return Comparison(raw, emu, reference, float(r_c_mm), tables, gammas, fit, realism)
