"""How much a tree measures like the BraVa arteries: the realism score of ``savo analyse``.

The paper validates SAVO by comparing the MRI-emulated tree with BraVa per MDDSO order (radius,
length, r_p/r_d>, r_p/r_d<) and by the distribution of bifurcation exponents. The score makes
that comparison a number:

* a **cell** is one MDDSO order and one of the four quantities; it is *in band* when the tree's
  mean lies inside BraVa's 25-75 % band (pooled over the reference group's trees, as the paper's
  bars) for that order and quantity. Cells where BraVa has no band (no branch points of that
  order) are not counted; a cell the tree cannot fill (it lacks that order, or branch points
  there) counts as out of band;
* ``fraction_in_band`` = cells in band / cells counted (1 for a tree that measures like
  BraVa's middle half everywhere);
* the **gamma distance** is the two-sample Kolmogorov-Smirnov statistic between the tree's
  bifurcation exponents and BraVa's (the largest difference of their cumulative distributions:
  0 identical, 1 disjoint), with its p-value.

The reference group is the BraVa trees with as many MDDSO orders as the scored tree, if any
kept tree has that many, else the 5-order group (the paper's majority); the score says which
and whether the number of orders matches. See docs/analysis.md.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from scipy.stats import ks_2samp

from savo_gui.analysis.morphometry import Morphometry, OrderTable

if TYPE_CHECKING:
    from savo_gui.analysis.compare import ReferenceSet

__all__ = ["REALISM_QUANTITIES", "RealismCell", "Realism", "realism_score", "gamma_distance"]

#: quantity -> (column of the mean, of the 25th and of the 75th percentile, name in words)
REALISM_QUANTITIES = {
    "radius": ("radius_mean_mm", "radius_p25_mm", "radius_p75_mm", "radius mm"),
    "length": ("length_mean_mm", "length_p25_mm", "length_p75_mm", "length mm"),
    "ratio_large": ("ratio_large_mean", "ratio_large_p25", "ratio_large_p75", "r_p/r_d>"),
    "ratio_small": ("ratio_small_mean", "ratio_small_p25", "ratio_small_p75", "r_p/r_d<"),
}
DEFAULT_GROUP = 5


@dataclass
class RealismCell:
    """One MDDSO order and quantity: the tree's mean and BraVa's 25-75 % band."""

    order: int
    quantity: str
    value: float
    p25: float
    p75: float

    @property
    def inside(self) -> bool:
        return bool(np.isfinite(self.value) and self.p25 <= self.value <= self.p75)


@dataclass
class Realism:
    """The realism score of one tree (see the module docstring)."""

    cells: list[RealismCell]
    reference_orders: int
    n_reference_trees: int
    tree_orders: int
    emulated: bool
    r_c_mm: float | None
    gamma_ks: float
    gamma_ks_pvalue: float
    n_gamma: int
    n_gamma_reference: int
    gamma_ks_raw: float | None = None
    notes: list[str] = field(default_factory=list)

    @property
    def n_in_band(self) -> int:
        return sum(c.inside for c in self.cells)

    @property
    def fraction_in_band(self) -> float:
        return self.n_in_band / len(self.cells) if self.cells else float("nan")

    @property
    def orders_match(self) -> bool:
        return self.tree_orders == self.reference_orders

    def cell(self, order: int, quantity: str) -> RealismCell | None:
        for c in self.cells:
            if c.order == order and c.quantity == quantity:
                return c
        return None

    def what(self) -> str:
        tree = f"MRI-emulated tree (R_C {self.r_c_mm:g} mm)" if self.emulated else "tree as read"
        return (
            f"{tree}, {self.tree_orders} MDDSO orders, against the BraVa "
            f"{self.reference_orders}-order trees ({self.n_reference_trees})"
        )

    def summary(self) -> str:
        """One sentence in words (the GUI's Inspect row)."""
        ks = "-" if not np.isfinite(self.gamma_ks) else f"{self.gamma_ks:.2f}"
        return (
            f"{self.n_in_band} of {len(self.cells)} per-order means inside BraVa's 25-75 % band "
            f"({100 * self.fraction_in_band:.0f} %); bifurcation exponents differ from BraVa's "
            f"by {ks} (Kolmogorov-Smirnov distance: 0 same, 1 disjoint)"
        )

    def format(self) -> str:
        """The table printed by ``savo analyse``: per order, each quantity's mean, in or out,
        and BraVa's band."""
        lines = [f"realism: {self.what()}"]
        head = f"{'order':>5}" + "".join(
            f"  {REALISM_QUANTITIES[q][3]:>26}" for q in REALISM_QUANTITIES
        )
        lines.append(head)
        for o in sorted({c.order for c in self.cells}):
            row = f"{o:>5}"
            for q in REALISM_QUANTITIES:
                c = self.cell(o, q)
                if c is None:
                    row += f"  {'(no BraVa band)':>26}"
                    continue
                p = 2 if q == "length" else 3
                v = "-" if not np.isfinite(c.value) else f"{c.value:.{p}f}"
                flag = "in " if c.inside else "OUT"
                row += f"  {v:>7} {flag} [{c.p25:.{p}f}, {c.p75:.{p}f}]".rjust(28)
            lines.append(row)
        lines.append(
            f"in band: {self.n_in_band} of {len(self.cells)} cells "
            f"(fraction_in_band {self.fraction_in_band:.2f})"
        )
        g = (
            f"gamma: Kolmogorov-Smirnov distance {self.gamma_ks:.3f} "
            f"(p {self.gamma_ks_pvalue:.2g}; {self.n_gamma} branch points against "
            f"{self.n_gamma_reference})"
        )
        if self.gamma_ks_raw is not None:
            g += f"; the tree before emulation {self.gamma_ks_raw:.3f}"
        lines.append(g)
        lines += self.notes
        return "\n".join(lines)

    def to_dict(self) -> dict:
        """The ``realism`` block of summary.json."""
        return {
            "fraction_in_band": self.fraction_in_band,
            "n_in_band": self.n_in_band,
            "n_cells": len(self.cells),
            "compared": self.what(),
            "emulated": self.emulated,
            "r_c_mm": self.r_c_mm,
            "tree_orders": self.tree_orders,
            "reference_orders": self.reference_orders,
            "orders_match": self.orders_match,
            "cells": [
                {
                    "order": c.order,
                    "quantity": c.quantity,
                    "mean": c.value,
                    "brava_p25": c.p25,
                    "brava_p75": c.p75,
                    "in_band": c.inside,
                }
                for c in self.cells
            ],
            "gamma_ks": {
                "statistic": self.gamma_ks,
                "pvalue": self.gamma_ks_pvalue,
                "n": self.n_gamma,
                "n_reference": self.n_gamma_reference,
                "statistic_before_emulation": self.gamma_ks_raw,
            },
            "notes": list(self.notes),
        }


def gamma_distance(g, g_ref) -> tuple[float, float, int, int]:
    """Two-sample Kolmogorov-Smirnov statistic and p-value between the finite values of two
    sets of bifurcation exponents, and how many of each; NaN with fewer than two of either."""
    a = np.asarray(g, dtype=float)
    b = np.asarray(g_ref, dtype=float)
    a, b = a[np.isfinite(a)], b[np.isfinite(b)]
    if a.size < 2 or b.size < 2:
        return float("nan"), float("nan"), int(a.size), int(b.size)
    res = ks_2samp(a, b)
    return float(res.statistic), float(res.pvalue), int(a.size), int(b.size)


def _cells(table: OrderTable, ref: OrderTable) -> list[RealismCell]:
    cells = []
    for k, o in enumerate(ref.orders):
        rows = np.flatnonzero(table.orders == o)
        for q, (mean, lo, hi, _name) in REALISM_QUANTITIES.items():
            p25, p75 = float(ref[lo][k]), float(ref[hi][k])
            if not (np.isfinite(p25) and np.isfinite(p75)):
                continue  # BraVa has no band here
            v = float(table[mean][rows[0]]) if rows.size else float("nan")
            cells.append(RealismCell(int(o), q, v, p25, p75))
    return cells


def realism_score(
    scored: Morphometry,
    reference: ReferenceSet,
    *,
    emulated: bool = True,
    r_c_mm: float | None = None,
    raw: Morphometry | None = None,
    group: int | None = None,
) -> Realism:
    """Score ``scored`` (the MRI-emulated tree's morphometry, or a traced tree's) against the
    BraVa groups of ``reference``.

    Parameters
    ----------
    scored : Morphometry
        What is compared (the paper compares the MRI-emulated generated tree).
    reference : ReferenceSet
        The kept reference trees (:func:`~savo_gui.analysis.compare.analyse_reference_set`).
    emulated, r_c_mm :
        Whether ``scored`` is MRI-emulated, and with which R_C (for the report).
    raw : Morphometry, optional
        The tree before emulation: its gamma distance is reported too.
    group : int, optional
        The reference group by number of MDDSO orders; default the scored tree's number of
        orders if some kept tree has it, else 5.

    Raises
    ------
    ValueError
        No kept reference tree (or none in ``group``).
    """
    counts = reference.order_counts
    if not counts:
        raise ValueError("no kept reference tree to score against")
    n_tree = scored.n_orders
    if group is None:
        group = n_tree if n_tree in counts else DEFAULT_GROUP
        if group not in counts:
            group = max(counts, key=counts.get)
    if group not in counts:
        raise ValueError(f"no kept reference tree has {group} MDDSO orders")
    ref_table = reference.table(group)
    cells = _cells(scored.table, ref_table)
    ks, p, n, n_ref = gamma_distance(scored.gamma, reference.gamma("kept"))
    ks_raw = None if raw is None else gamma_distance(raw.gamma, reference.gamma("kept"))[0]
    notes = []
    if n_tree != group:
        notes.append(
            f"the tree has {n_tree} MDDSO orders and BraVa's group {group}: orders are compared "
            "by number, from the terminals (order 1) up"
        )
    return Realism(
        cells=cells,
        reference_orders=int(group),
        n_reference_trees=int(counts[group]),
        tree_orders=int(n_tree),
        emulated=bool(emulated),
        r_c_mm=None if r_c_mm is None else float(r_c_mm),
        gamma_ks=ks,
        gamma_ks_pvalue=p,
        n_gamma=n,
        n_gamma_reference=n_ref,
        gamma_ks_raw=ks_raw,
        notes=notes,
    )
