"""CSV exports of the morphometry: one row per segment, and one row per order.

Both files start with a ``#`` line giving units and provenance, then a header row. Unknown
values (flow of an SWC tree, a ratio for an order without bifurcations) are empty fields.
Read them with ``pandas.read_csv(path, comment="#")`` or ``csv`` skipping the first line.
"""

from __future__ import annotations

import csv
import os
from pathlib import Path

import numpy as np

from savo_gui.analysis.morphometry import ORDER_TABLE_COLUMNS, OrderTable
from savo_gui.model.tree import Segments

from ..core.atomic import atomic_open

__all__ = ["SEGMENT_COLUMNS", "write_segments_csv", "write_orders_csv", "read_csv_table"]

SEGMENT_COLUMNS = (
    "segment",
    "parent",
    "x0_mm",
    "y0_mm",
    "z0_mm",
    "x1_mm",
    "y1_mm",
    "z1_mm",
    "length_mm",
    "radius_mm",
    "flow_ml_per_min",
    "n_terminals",
    "n_compartments",
    "strahler",
    "ddso",
    "mddso",
    "territory",
)


def _fmt(v) -> str:
    if isinstance(v, int | np.integer):
        return str(int(v))
    v = float(v)
    return "" if not np.isfinite(v) else f"{v:.10g}"


def write_segments_csv(
    path: str | os.PathLike,
    segs: Segments,
    *,
    strahler: np.ndarray,
    mddso: np.ndarray,
    ddso: np.ndarray | None = None,
    territory: np.ndarray | None = None,
) -> Path:
    """One row per segment: id, parent (-1 at the root), start and end point (mm), length
    along the chain (mm), radius (mm), flow (ml/min), downstream terminals, compartments
    merged, Strahler, DDSO, MDDSO and territory (0 trunk, -1 when not computed)."""
    path = Path(path)
    m = segs.n
    terr = np.full(m, -1) if territory is None else np.asarray(territory)
    dd = np.full(m, -1) if ddso is None else np.asarray(ddso)
    a, b = segs.start_mm, segs.end_mm
    with atomic_open(path, newline="") as fh:
        fh.write(
            f"# segments of {segs.tree.name}: coordinates, length and radius in mm, flow in "
            f"ml/min (empty if unknown), orders dimensionless (1 = terminal), territory 0 = "
            f"trunk, -1 = not computed; radius = {segs.radius_method} of the chain's non-zero "
            "compartment radii\n"
        )
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(SEGMENT_COLUMNS)
        for s in range(m):
            w.writerow(
                [
                    _fmt(v)
                    for v in (
                        s,
                        int(segs.parent[s]),
                        *a[s],
                        *b[s],
                        segs.length_mm[s],
                        segs.radius_mm[s],
                        segs.flow_ml_per_min[s],
                        int(segs.n_terminals[s]),
                        int(segs.n_compartments[s]),
                        int(strahler[s]),
                        int(dd[s]),
                        int(mddso[s]),
                        int(terr[s]),
                    )
                ]
            )
    return path


def write_orders_csv(
    path: str | os.PathLike,
    table: OrderTable,
    *,
    source: str = "",
    emulated: OrderTable | None = None,
    emulation: str = "",
) -> Path:
    """One row per order: ``mri_emulated`` (0: the tree as it is, 1: after MRI-resolution
    emulation) then ``ORDER_TABLE_COLUMNS`` (count, radius and length mean and percentiles in
    mm, asymmetry ratios r_p/r_d> and r_p/r_d< over the branch points whose parent has that
    order). ``emulated`` adds the MRI-emulated tree's rows (``emulation`` describes it: R_C,
    aliasing, seed), as the paper compares generated trees with BraVa."""
    path = Path(path)
    lo, hi = table.percentiles
    with atomic_open(path, newline="") as fh:
        fh.write(
            f"# per-{table.scheme.upper()}-order morphometry{' of ' + source if source else ''}"
            f" ({table.n_trees} tree(s), segments pooled): radius and length in mm; "
            f"p25/p75 = {lo:g}th/{hi:g}th percentiles; ratio_large = r_p/r_d>, ratio_small = "
            "r_p/r_d< (dimensionless), grouped by the parent's order; mri_emulated 1 = "
            + (f"the tree after MRI-resolution emulation ({emulation})" if emulated is not None
               else "after MRI-resolution emulation (none here)")
            + "\n"
        )  # fmt: skip
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(("mri_emulated", *ORDER_TABLE_COLUMNS))
        for flag, tab in ((0, table), (1, emulated)):
            if tab is None:
                continue
            for k in range(tab.orders.size):
                w.writerow([flag] + [_fmt(tab.columns[c][k]) for c in ORDER_TABLE_COLUMNS])
    return path


def read_csv_table(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """Read one of these files back: column name -> float array (empty fields NaN)."""
    with open(path, newline="", encoding="utf-8") as fh:
        rows = [r for r in csv.reader(fh) if r and not r[0].startswith("#")]
    head, body = rows[0], rows[1:]
    return {
        h: np.array([float(r[i]) if r[i] != "" else np.nan for r in body])
        for i, h in enumerate(head)
    }
