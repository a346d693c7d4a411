"""Run directories as the GUI uses them: new, resumed, reopened (see docs/run-directory.md).

All the reading and writing is :class:`savo_gui.io.rundir.RunDirectory`'s, the same code the
command line uses; this module only names new runs and gathers what the window shows when
a run directory is opened.
"""

from __future__ import annotations

import re
import time
from dataclasses import dataclass
from pathlib import Path

from savo_gui.core.annealer import CheckpointError
from savo_gui.io.lock import read_lock
from savo_gui.io.rundir import RunDirectory, RunDirError, open_annealer

__all__ = ["new_run_path", "create_run", "resume_run", "open_run", "RunInfo", "is_run_dir"]


def new_run_path(folder, tissue_name: str) -> Path:
    """``<folder>/<YYYYmmdd-HHMMSS>-<tissue>``, with a suffix if that exists already."""
    slug = re.sub(r"[^A-Za-z0-9]+", "-", tissue_name).strip("-").lower()[:40] or "run"
    base = Path(folder) / f"{time.strftime('%Y%m%d-%H%M%S')}-{slug}"
    out, n = base, 1
    while out.exists():
        n += 1
        out = base.with_name(f"{base.name}-{n}")
    return out


def is_run_dir(path) -> bool:
    p = Path(path)
    return p.is_dir() and (p / "params.toml").is_file()


def create_run(out, tissue, root_mm, params, seed) -> RunDirectory:
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    return RunDirectory.create(out, tissue, root_mm, params, seed)


def resume_run(path):
    """(annealer, run directory) continuing where the run stopped."""
    rd = RunDirectory.open(path)
    holder = read_lock(rd.path)
    if holder is not None and holder.alive() is not False:
        raise RunDirError(
            f"{rd.path} is in use by {holder.describe()}: wait for it to finish or stop it, "
            "then resume here"
        )
    try:
        ann = open_annealer(rd)  # as savo run does: progress rows past the checkpoint dropped
    except CheckpointError as e:
        rd.write_status("failed", int(rd.status().get("step", 0)), str(e))
        raise
    return ann, rd


@dataclass
class RunInfo:
    path: Path
    tissue: object
    root_mm: object
    params: object
    seed: int
    state: str
    step: int
    steps: int
    tree: object | None  # the best tree (model VascularTree), if one was written


def open_run(path) -> RunInfo:
    rd = RunDirectory.open(path)
    status = rd.status()
    tree = rd.read_tree() if (rd.path / "tree.csv").is_file() else None
    return RunInfo(
        path=Path(path),
        tissue=rd.tissue,
        root_mm=rd.root_mm,
        params=rd.params,
        seed=int(rd.seed),
        state=str(status.get("state", "unknown")),
        step=int(status.get("step", 0)),
        steps=int(status.get("steps", rd.params.steps)),
        tree=tree,
    )
