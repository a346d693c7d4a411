"""Run directories as the GUI uses them: new, resumed, reopened (see docs/run-directory.md).

All the reading and writing is :class:`savo_gui.io.rundir.RunDirectory`'s, the same code the
command line uses; this module only names new runs, says what a new run was made from, picks
the run to offer at launch and gathers what the window shows when a run directory is opened.
"""

from __future__ import annotations

import re
import time
from dataclasses import dataclass, field
from pathlib import Path

from savo_gui.core.annealer import CheckpointError
from savo_gui.io.lock import read_lock
from savo_gui.io.preparation import KIND_FILES, PREPARATION_SOURCE_KEYS, TissuePreparation
from savo_gui.io.rundir import RunDirectory, RunDirError, open_annealer
from savo_gui.io.runlist import RunSummary, is_run_dir

__all__ = [
    "new_run_path",
    "short_name",
    "run_source",
    "create_run",
    "NewRun",
    "resume_run",
    "open_run",
    "RunInfo",
    "is_run_dir",
    "resume_candidate",
    "DEMO_ANGIOGRAM",
]

#: params.toml's ``[source] angiogram`` for the embedded demo's vessel map (not a file)
DEMO_ANGIOGRAM = "demo"
#: image endings dropped from a tissue's file name in a run's folder name
_IMAGE_ENDINGS = re.compile(r"\.(nii\.gz|nii|mgz|mgh|mha|mhd|nrrd|nhdr|gz)$", re.IGNORECASE)
_SHORT = 20
#: at most this many rows of a reopened run's progress.csv are replayed into the live plots,
#: evenly spread, the first and last kept (the desktop application writes ten rows a second;
#: each report appended costs the plots a pass over all before it)
HISTORY_ROWS = 400


def thin_history(reports: list, n: int = HISTORY_ROWS) -> list:
    """At most ``n`` of ``reports``, evenly spread over them, the first and the last kept."""
    if len(reports) <= n:
        return list(reports)
    keep = sorted({round(i * (len(reports) - 1) / (n - 1)) for i in range(n)})
    return [reports[i] for i in keep]


def short_name(tissue_name: str) -> str:
    """A few readable characters for a tissue, for folder names: the last part of a path,
    without its image ending, up to the first colon ("demo: MNI152 ..." -> "demo"), in
    lower-case letters, digits and dashes, at most 20 characters (cut at a dash)."""
    base = re.split(r"[/\\]", tissue_name.strip())[-1]
    base = _IMAGE_ENDINGS.sub("", base).split(":")[0]
    slug = re.sub(r"[^A-Za-z0-9]+", "-", base).strip("-").lower()
    if len(slug) > _SHORT:
        cut = slug[:_SHORT]
        slug = cut.rsplit("-", 1)[0] if "-" in cut[4:] else cut
    return slug or "run"


def new_run_path(folder, tissue_name: str, n_end: int | None = None) -> Path:
    """``<folder>/<YYYYmmdd-HHMM>-<short tissue name>[-<N_end>]``, e.g.
    ``20261217-0912-demo-256``; ``-2``, ``-3``... when that folder exists already."""
    size = "" if n_end is None else f"-{int(n_end)}"
    base = Path(folder) / f"{time.strftime('%Y%m%d-%H%M')}-{short_name(tissue_name)}{size}"
    out, n = base, 1
    while out.exists():
        n += 1
        out = base.with_name(f"{base.name}-{n}")
    return out


def run_source(tissue, angiogram, angiogram_path, tissue_source: dict | None = None) -> dict:
    """params.toml's ``[source]`` for a run of the window's document: the tissue's name, its
    files and how they were prepared (``tissue_source``, the document's), and the angiogram
    shown, its file's absolute path, or :data:`DEMO_ANGIOGRAM` for the one angiogram the
    window shows without a file (the demo's, also when a demo run is reopened)."""
    source = {"tissue_name": tissue.name}
    kind = (tissue_source or {}).get("kind")
    if kind in KIND_FILES:
        source.update(TissuePreparation.from_dict(tissue_source).as_source())
    elif kind == "demo":
        source["tissue_kind"] = "demo"
    elif kind == "run":  # a run started from a reopened one: its tissue was made so
        made = tissue_source.get("source") or {}
        source.update({k: made[k] for k in PREPARATION_SOURCE_KEYS if k in made})
    if angiogram_path:
        source["angiogram"] = str(Path(angiogram_path).expanduser().resolve())
    elif angiogram is not None:
        source["angiogram"] = DEMO_ANGIOGRAM
    return source


def create_run(out, tissue, params, seed, source: dict | None = None, *, inlets) -> RunDirectory:
    """A new run directory for ``inlets`` (a sequence of Inlet; one named "root" is the run of
    a single root, bit for bit)."""
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    return RunDirectory.create(out, tissue, None, params, seed, source=source, inlets=inlets)


class NewRun:
    """Creates the run directory and its annealer (called in the anneal's worker thread)."""

    def __init__(self, out, tissue, inlets, params, seed, source=None):
        self.out, self.tissue, self.inlets = Path(out), tissue, tuple(inlets)
        self.params, self.seed, self.source = params, int(seed), source

    def __call__(self):
        rd = create_run(
            self.out, self.tissue, self.params, self.seed, self.source, inlets=self.inlets
        )
        return rd.new_annealer(), rd


def resume_candidate(
    runs: list[RunSummary], last_run=None, dismissed: str = ""
) -> RunSummary | None:
    """The run to offer to resume at launch: the last run of the previous session if it is
    stopped or interrupted, else the newest such run of ``runs`` (newest first); never the
    one the user declined (``dismissed``: :func:`offer_key` of it) unless it changed since."""
    usable = [r for r in runs if r.resumable and offer_key(r) != dismissed]
    if last_run:
        last = Path(last_run).resolve()
        for r in usable:
            if r.path.resolve() == last:
                return r
    return usable[0] if usable else None


def offer_key(run: RunSummary) -> str:
    """What identifies an offer: the run and when its status was last written."""
    return f"{run.path.resolve()}|{run.updated.isoformat() if run.updated else ''}"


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
    #: its inlets (tuple of Inlet): one named "root" for a run of one root
    inlets: tuple
    params: object
    seed: int
    state: str
    step: int
    steps: int
    tree: object | None  # the best tree (model VascularTree, or Forest), if one was written
    #: progress.csv as chunk reports, up to the step the run resumes from (for the plots)
    history: list
    #: the angiogram shown when the run was made: a file, :data:`DEMO_ANGIOGRAM` or None
    angiogram: str | None
    #: params.toml's ``[source]``: the tissue's files and preparation among others
    source: dict = field(default_factory=dict)


def open_run(path) -> RunInfo:
    rd = RunDirectory.open(path)
    status = rd.status()
    step = int(status.get("step", 0))
    inlets = tuple(rd.inlets)
    tree = None
    if (rd.path / "tree.csv").is_file():
        tree = rd.read_forest() if len(inlets) > 1 else rd.read_tree()
    return RunInfo(
        path=Path(path),
        tissue=rd.tissue,
        inlets=inlets,
        params=rd.params,
        seed=int(rd.seed),
        state=str(status.get("state", "unknown")),
        step=step,
        steps=int(status.get("steps", rd.params.steps)),
        tree=tree,
        # status.json's step is the last checkpoint's (or the final one): rows past it would
        # be dropped on resume, and so are left out of the plots now
        history=thin_history(rd.read_progress(upto_step=step)),
        angiogram=rd.source.get("angiogram"),
        source=dict(rd.source),
    )
