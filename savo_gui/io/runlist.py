"""What a list of run directories shows: each run's state, size, progress and best terms.

Read from the files every run writes (docs/run-directory.md) by the run directory's own
readers (:func:`~savo_gui.io.rundir.read_run_params`, :func:`~savo_gui.io.rundir.read_status`,
:func:`~savo_gui.io.rundir.last_progress_row`), without reading a volume or a checkpoint:
a summary costs a few small file reads, so a folder of many runs is listed in a moment.

>>> for run in list_runs("~/savo-runs"):
...     print(run.name, run.state, run.step, run.terms and run.terms.uncovered_voxels)
"""

from __future__ import annotations

import datetime as _dt
import json
from dataclasses import dataclass
from pathlib import Path

from .rundir import RunDirError, last_progress_row, read_run_params, read_status

__all__ = ["RunSummary", "BestTerms", "summarise_run", "list_runs", "is_run_dir"]

#: the states from which a run can be continued (Start resumes it from its last checkpoint)
RESUMABLE = ("stopped", "interrupted")


@dataclass(frozen=True)
class BestTerms:
    """The best tree's cost terms, in the units a reader follows.

    From cost.json (the exact terms of the tree written, with the uncovered voxels) when the
    run has stopped or finished, else from the last row of progress.csv (the best tree so
    far while a run goes on; no voxel count there)."""

    #: C_w, the power that pumps the blood through the tree (W)
    pumping_w: float
    #: C_v, the metabolic cost of the blood's volume (W)
    volume_cost_w: float
    #: the tree's blood volume (ml): C_v / m_b
    volume_ml: float
    #: C_s, the supply term (10 per tissue voxel no terminal supplies, (b - 1)^2 for a voxel
    #: b terminals supply)
    supply: int
    #: C_o, the exclusion penalty of vessels wider than R_ex inside tissue (m^6)
    exclusion: float
    total: float
    #: tissue voxels no terminal supplies, and all tissue voxels (cost.json only)
    uncovered_voxels: int | None
    tissue_voxels: int | None
    #: "cost.json" or "progress.csv"
    source: str

    @property
    def uncovered_fraction(self) -> float | None:
        if self.uncovered_voxels is None or not self.tissue_voxels:
            return None
        return self.uncovered_voxels / self.tissue_voxels


@dataclass(frozen=True)
class RunSummary:
    """One run directory as a list shows it; ``problem`` says why it could not be read."""

    path: Path
    state: str  # created, running, stopped, finished, failed, interrupted, unknown
    message: str
    step: int
    steps: int
    n_end: int | None
    tissue_name: str
    created: _dt.datetime | None  # params.toml's created_utc (aware, UTC)
    updated: _dt.datetime | None  # status.json's updated_utc
    terms: BestTerms | None
    problem: str = ""

    @property
    def name(self) -> str:
        return self.path.name

    @property
    def resumable(self) -> bool:
        """Stopped or interrupted: Start continues it from its last checkpoint."""
        return self.state in RESUMABLE

    @property
    def when(self) -> _dt.datetime | None:
        """When the run was made (else last written): for sorting newest first."""
        return self.created or self.updated


def is_run_dir(path) -> bool:
    p = Path(path)
    return p.is_dir() and (p / "params.toml").is_file()


def _time(text) -> _dt.datetime | None:
    try:
        t = _dt.datetime.fromisoformat(str(text))
    except (TypeError, ValueError):
        return None
    return t if t.tzinfo is not None else t.replace(tzinfo=_dt.timezone.utc)


def _count(x) -> int | None:
    return None if x is None else int(x)


def _terms_from_cost(cost: dict, m_b: float) -> BestTerms:
    return BestTerms(
        pumping_w=float(cost["C_w"]),
        volume_cost_w=float(cost["C_v"]),
        volume_ml=float(cost["C_v"]) / m_b * 1e6,
        supply=int(cost["C_s"]),
        exclusion=float(cost["C_o"]),
        total=float(cost["total"]),
        uncovered_voxels=_count(cost.get("uncovered_voxels")),
        tissue_voxels=_count(cost.get("n_tissue_voxels")),
        source="cost.json",
    )


def _terms_from_row(row: dict, m_b: float) -> BestTerms:
    return BestTerms(
        pumping_w=float(row["best_C_w"]),
        volume_cost_w=float(row["best_C_v"]),
        volume_ml=float(row["best_C_v"]) / m_b * 1e6,
        supply=int(float(row["best_C_s"])),
        exclusion=float(row["best_C_o"]),
        total=float(row["best_total"]),
        uncovered_voxels=None,
        tissue_voxels=None,
        source="progress.csv",
    )


def _best_terms(path: Path, state: str, m_b: float) -> BestTerms | None:
    """cost.json unless the run is going on (or was killed while it did: cost.json is then
    from an earlier stop, progress.csv is newer); else the last progress row."""
    cost = None
    try:
        cost = _terms_from_cost(json.loads((path / "cost.json").read_text()), m_b)
    except (OSError, ValueError, KeyError, TypeError):
        pass
    if cost is not None and state not in ("running", "interrupted"):
        return cost
    row = last_progress_row(path)
    if row is not None:
        try:
            return _terms_from_row(row, m_b)
        except (KeyError, TypeError, ValueError):
            pass
    return cost


def summarise_run(path) -> RunSummary:
    """The summary of the run directory ``path``; never raises (an unreadable run is listed
    with its ``problem``)."""
    path = Path(path)
    try:
        params, run, source = read_run_params(path)
    except RunDirError as e:
        st = read_status(path)
        return RunSummary(
            path, st.get("state", "unknown"), str(st.get("message", "")), int(st.get("step", 0)),
            int(st.get("steps", 0)), None, "", None, _time(st.get("updated_utc")), None, str(e),
        )  # fmt: skip
    st = read_status(path, params.steps)
    state = str(st.get("state", "unknown"))
    try:
        step, steps = int(st.get("step", 0)), int(st.get("steps", params.steps))
    except (TypeError, ValueError):
        step, steps = 0, int(params.steps)
    return RunSummary(
        path=path,
        state=state,
        message=str(st.get("message", "")),
        step=step,
        steps=steps,
        n_end=int(params.n_end),
        tissue_name=source.get("tissue_name", ""),
        created=_time(run.get("created_utc")),
        updated=_time(st.get("updated_utc")),
        terms=_best_terms(path, state, float(params.m_b_w_per_m3)),
    )


def list_runs(folder=None, extra=()) -> list[RunSummary]:
    """Every run directory in ``folder`` (its subfolders holding a params.toml) and the run
    directories ``extra`` (recently opened ones elsewhere), each once, newest first."""
    paths: list[Path] = []
    if folder is not None:
        try:
            paths += sorted(p for p in Path(folder).expanduser().iterdir() if is_run_dir(p))
        except OSError:
            pass  # no such folder yet: no runs in it
    paths += [Path(p) for p in extra if is_run_dir(p)]
    seen: set[Path] = set()
    out = []
    for p in paths:
        key = p.resolve()
        if key not in seen:
            seen.add(key)
            out.append(summarise_run(p))
    epoch = _dt.datetime.min.replace(tzinfo=_dt.timezone.utc)
    out.sort(key=lambda r: r.when or epoch, reverse=True)
    return out
