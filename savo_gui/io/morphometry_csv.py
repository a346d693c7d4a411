"""CSV exports of the morphometry: one row per segment, and one row per order.

Both files start with a ``#`` line giving units and provenance, then a header row. Unknown
values (flow of an SWC tree, a ratio for an order without bifurcations) are empty fields.
Read them with ``pandas.read_csv(path, comment="#")`` or ``csv`` skipping the first line.

A forest's segments are one file with a last column ``inlet`` (the inlet's name; segments
numbered across the trees), its orders one file with a first column ``inlet`` (each tree's
table, :func:`write_forest_orders_csv`).
"""

from __future__ import annotations

import csv
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from savo_gui.analysis.morphometry import ORDER_TABLE_COLUMNS, OrderTable
from savo_gui.model.tree import Segments

from ..core.atomic import atomic_open

__all__ = [
    "SEGMENT_COLUMNS",
    "write_segments_csv",
    "write_orders_csv",
    "write_forest_orders_csv",
    "read_csv_table",
]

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
    segs: Segments | Sequence[Segments],
    *,
    strahler: np.ndarray,
    mddso: np.ndarray,
    ddso: np.ndarray | None = None,
    territory: np.ndarray | None = None,
    inlet_names: Sequence[str] | None = None,
) -> Path:
    """One row per segment: id, parent (-1 at the root), start and end point (mm), length
    along the chain (mm), radius (mm), flow (ml/min), downstream terminals, compartments
    merged, Strahler, DDSO, MDDSO and territory (0 trunk, -1 when not computed).

    ``segs`` may be one :class:`Segments` per tree of a forest with ``inlet_names`` (one per
    tree): segments are numbered across the trees (parents too), the order arrays run over all
    of them, and a last column ``inlet`` names each segment's inlet."""
    path = Path(path)
    many = not isinstance(segs, Segments)
    seg_list = list(segs) if many else [segs]
    if inlet_names is not None and len(inlet_names) != len(seg_list):
        raise ValueError("one inlet name per tree")
    m = sum(sg.n for sg in seg_list)
    terr = np.full(m, -1) if territory is None else np.asarray(territory)
    dd = np.full(m, -1) if ddso is None else np.asarray(ddso)
    cols = SEGMENT_COLUMNS + (("inlet",) if inlet_names is not None else ())
    name = seg_list[0].tree.name if not many else ", ".join(sg.tree.name for sg in seg_list)
    with atomic_open(path, newline="") as fh:
        fh.write(
            f"# segments of {name}: coordinates, length and radius in mm, flow in "
            f"ml/min (empty if unknown), orders dimensionless (1 = terminal), territory 0 = "
            f"trunk, -1 = not computed; radius = {seg_list[0].radius_method} of the chain's "
            "non-zero compartment radii"
            + ("; inlet = the inlet whose tree holds the segment" if inlet_names else "")
            + "\n"
        )
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(cols)
        s0 = 0
        for t, sg in enumerate(seg_list):
            a, b = sg.start_mm, sg.end_mm
            for s in range(sg.n):
                g = s0 + s
                par = int(sg.parent[s])
                row = [
                    _fmt(v)
                    for v in (
                        g,
                        par + s0 if par >= 0 else -1,
                        *a[s],
                        *b[s],
                        sg.length_mm[s],
                        sg.radius_mm[s],
                        sg.flow_ml_per_min[s],
                        int(sg.n_terminals[s]),
                        int(sg.n_compartments[s]),
                        int(strahler[g]),
                        int(dd[g]),
                        int(mddso[g]),
                        int(terr[g]),
                    )
                ]
                if inlet_names is not None:
                    row.append(str(inlet_names[t]))
                w.writerow(row)
            s0 += sg.n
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


def write_forest_orders_csv(
    path: str | os.PathLike,
    tables: Sequence[tuple[str, OrderTable, OrderTable | None]],
    *,
    source: str = "",
    emulation: str = "",
) -> Path:
    """A forest's per-order tables, one per tree: ``inlet``, ``mri_emulated``, then
    ``ORDER_TABLE_COLUMNS`` as :func:`write_orders_csv`; ``tables`` holds (inlet name, the
    tree's table, the MRI-emulated tree's table or None)."""
    path = Path(path)
    with atomic_open(path, newline="") as fh:
        fh.write(
            f"# per-order morphometry of each tree{' of ' + source if source else ''}, one "
            "table per inlet: radius and length in mm; p25/p75 = percentiles; ratio_large = "
            "r_p/r_d>, ratio_small = r_p/r_d< (dimensionless); mri_emulated 1 = the tree after "
            f"MRI-resolution emulation ({emulation or 'none here'})\n"
        )
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(("inlet", "mri_emulated", *ORDER_TABLE_COLUMNS))
        for inlet, table, emulated in tables:
            for flag, tab in ((0, table), (1, emulated)):
                if tab is None:
                    continue
                for k in range(tab.orders.size):
                    w.writerow(
                        [inlet, flag] + [_fmt(tab.columns[c][k]) for c in ORDER_TABLE_COLUMNS]
                    )
    return path


def read_csv_table(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """Read one of these files back: column name -> float array (empty fields NaN); a column
    of names (``inlet``) is an array of strings."""
    with open(path, newline="", encoding="utf-8") as fh:
        rows = [r for r in csv.reader(fh) if r and not r[0].startswith("#")]
    head, body = rows[0], rows[1:]
    out = {}
    for i, h in enumerate(head):
        col = [r[i] for r in body]
        try:
            out[h] = np.array([float(v) if v != "" else np.nan for v in col])
        except ValueError:
            out[h] = np.array(col, dtype=str)
    return out
