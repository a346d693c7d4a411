"""The ensemble's tables, read back from the members' own files.

``summary.csv``: one row per member. ``best.csv``: the best member of each parameter set.
``spread.csv``: min, median, max and relative spread of the final cost terms across the seeds
of each parameter set. Everything comes from the members' ``status.json``, ``cost.json`` and
``progress.csv``, so the tables can be rebuilt at any time (``write_tables``) and always agree
with the run directories.

Costs are never ranked by the float total: with the paper's weights (A_s = 1e30) the total
A_s C_s + A_o C_o + A_wv (C_w + C_v) cannot resolve the small terms beside a non-zero supply
count. :func:`cost_key` is the exact value of the objective (a rational number built from the
float terms), so members are ranked as the cost function ranks them: with the paper's weights
that is the supply count C_s first, then A_o C_o + A_wv (C_w + C_v).
"""

from __future__ import annotations

import csv
import io
import json
import math
import statistics
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path

from ..core.atomic import atomic_write_text
from .spec import EnsembleSpec, Member

__all__ = [
    "MemberRow",
    "read_member",
    "read_members",
    "cost_key",
    "write_tables",
    "SUMMARY_FILE",
    "BEST_FILE",
    "SPREAD_FILE",
    "SPREAD_TERMS",
]

SUMMARY_FILE = "summary.csv"
BEST_FILE = "best.csv"
SPREAD_FILE = "spread.csv"
WV = "A_wv(C_w+C_v)"
WO = "A_o C_o"
WS = "A_s C_s"
#: the cost terms whose spread across seeds ``spread.csv`` gives
SPREAD_TERMS = ("C_s", WV, WO, "total")


@dataclass
class MemberRow:
    """What the files of one member say."""

    member: Member
    state: str
    step: int
    steps: int
    seconds: float
    message: str
    cost: dict | None  # cost.json, None until written

    @property
    def finished(self) -> bool:
        return self.state == "finished" and self.cost is not None


def cost_key(cost: dict) -> Fraction:
    """The exact value of A_wv (C_w + C_v) + A_o C_o + A_s C_s for ``cost.json``'s terms.

    Exact rational arithmetic on the float terms: comparisons never lose the small terms to
    rounding, as a float total does beside A_s C_s.
    """
    F = Fraction
    return (
        F(cost["A_wv"]) * (F(cost["C_w"]) + F(cost["C_v"]))
        + F(cost["A_o"]) * F(cost["C_o"])
        + F(cost["A_s"]) * int(cost["C_s"])
    )


def _progress_seconds(path: Path) -> float:
    try:
        with open(path / "progress.csv", newline="") as fh:
            return float(sum(float(r["seconds"] or 0.0) for r in csv.DictReader(fh)))
    except (OSError, ValueError, KeyError):
        return 0.0


def read_member(out: Path, m: Member) -> MemberRow:
    """The row of member ``m`` of the ensemble in ``out``."""
    if m.params is None:
        return MemberRow(m, "failed", 0, 0, 0.0, m.problem, None)
    path = Path(out) / m.relpath
    try:
        st = json.loads((path / "status.json").read_text())
    except (OSError, ValueError):
        st = {"state": "queued", "step": 0, "steps": m.params.steps, "message": ""}
    try:
        cost = json.loads((path / "cost.json").read_text())
    except (OSError, ValueError):
        cost = None
    return MemberRow(
        member=m,
        state=str(st.get("state", "unknown")),
        step=int(st.get("step", 0)),
        steps=int(st.get("steps", m.params.steps)),
        seconds=_progress_seconds(path),
        message=str(st.get("message", "")),
        cost=cost,
    )


def read_members(spec: EnsembleSpec, out) -> list[MemberRow]:
    return [read_member(Path(out), m) for m in spec.members()]


def _fmt(x) -> str:
    if x is None:
        return ""
    if isinstance(x, float):
        return repr(x) if math.isfinite(x) else str(x)
    return str(x)


def _cost_cells(cost: dict | None) -> list:
    if cost is None:
        return [None] * 10
    w = cost.get("weighted", {})
    return [
        int(cost["C_s"]),
        cost.get("uncovered_voxels"),
        w.get(WV),
        w.get(WO),
        w.get(WS),
        cost["total"],
        cost["C_w"],
        cost["C_v"],
        cost["C_o"],
        cost.get("step"),
    ]


def _csv(header: list[str], rows: list[list]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    for r in rows:
        w.writerow([_fmt(x) for x in r])
    return buf.getvalue()


def _write(path: Path, text: str):
    atomic_write_text(path, text)


def summary_table(spec: EnsembleSpec, rows: list[MemberRow]) -> tuple[list[str], list[list]]:
    names = list(spec.sweep)
    header = (
        ["member", "set", "seed", *names, "state", "step", "steps", "seconds"]
        + ["C_s", "uncovered_voxels", WV, WO, WS, "total", "C_w", "C_v", "C_o", "best_step"]
        + ["message"]
    )
    body = []
    for r in rows:
        m = r.member
        body.append(
            [m.relpath, m.set_index, m.seed, *(m.overrides[n] for n in names)]
            + [r.state, r.step, r.steps, round(r.seconds, 3)]
            + _cost_cells(r.cost)
            + [r.message]
        )
    return header, body


def best_table(spec: EnsembleSpec, rows: list[MemberRow]) -> tuple[list[str], list[list]]:
    names = list(spec.sweep)
    header = ["set", *names, "members", "finished", "best_member", "best_seed"]
    header += ["C_s", WV, WO, "total", "tree"]
    body = []
    for k, (label, over) in enumerate(spec.parameter_sets()):
        mine = [r for r in rows if r.member.set_index == k]
        done = [r for r in mine if r.finished]
        row = [label, *(over[n] for n in names), len(mine), len(done)]
        if done:
            b = min(done, key=lambda r: (cost_key(r.cost), r.member.seed))
            w = b.cost.get("weighted", {})
            row += [b.member.relpath, b.member.seed, int(b.cost["C_s"]), w.get(WV), w.get(WO)]
            row += [b.cost["total"], f"{b.member.relpath}/tree.csv"]
        else:
            row += [None] * 7
        body.append(row)
    return header, body


def _term(cost: dict, term: str) -> float:
    if term in ("C_s", "total"):
        return float(cost[term])
    return float(cost["weighted"][term])


def spread_table(spec: EnsembleSpec, rows: list[MemberRow]) -> tuple[list[str], list[list]]:
    names = list(spec.sweep)
    header = ["set", *names, "term", "n", "min", "median", "max", "relative_spread"]
    body = []
    for k, (label, over) in enumerate(spec.parameter_sets()):
        done = [r for r in rows if r.member.set_index == k and r.finished]
        for term in SPREAD_TERMS:
            vals = [_term(r.cost, term) for r in done]
            if vals:
                lo, med, hi = min(vals), statistics.median(vals), max(vals)
                if hi == lo:
                    rel = 0.0
                elif med != 0:
                    rel = (hi - lo) / abs(med)
                else:
                    rel = math.inf
                stats = [lo, med, hi, rel]
            else:
                stats = [None] * 4
            if term == "C_s" and vals:
                stats[0], stats[2] = int(stats[0]), int(stats[2])
            body.append([label, *(over[n] for n in names), term, len(vals), *stats])
    return header, body


def write_tables(spec: EnsembleSpec, out) -> list[MemberRow]:
    """(Re)write summary.csv, best.csv and spread.csv of the ensemble in ``out``."""
    out = Path(out)
    rows = read_members(spec, out)
    for fname, table in (
        (SUMMARY_FILE, summary_table),
        (BEST_FILE, best_table),
        (SPREAD_FILE, spread_table),
    ):
        header, body = table(spec, rows)
        _write(out / fname, _csv(header, body))
    return rows
