"""Run directories: the files every run writes (see docs/run-directory.md, the contract).

>>> rd = RunDirectory.create(out, tissue, root_mm, params, seed)
>>> ann = rd.new_annealer()            # or rd.resume() after a stop
>>> for report in ...: rd.record(report)
>>> rd.checkpoint(ann); rd.finish(ann)
"""

from __future__ import annotations

import csv
import datetime as _dt
import errno
import io
import json
import math
import os
import re
import shutil
import signal
import socket
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import tomli_w
import tomllib

from .. import __version__
from ..core.annealer import Annealer, CheckpointError, ChunkReport, Costs, Supply
from ..core.atomic import atomic_write_text
from ..core.params import Params
from ..core.reference import full_cost
from ..core.registry import MOVE_NAMES, MOVES
from ..core.tissue import Tissue
from ..model.forest import ROOT_NAME, Forest, Inlet, InletError, check_inlets
from ..model.tree import VascularTree
from .lock import DirectoryLock, LockHeld, LockOwner, read_lock
from .preparation import PREPARATION_SOURCE_KEYS
from .territories import write_territories
from .treecsv import read_forest, read_tree_csv, write_forest
from .volumes import load_labels_nifti, save_labels_nifti

__all__ = [
    "RunDirectory",
    "RunDirError",
    "score_tree",
    "score_forest",
    "read_run_inlets",
    "PROGRESS_HEADER",
    "read_run_params",
    "read_status",
    "read_progress",
    "last_progress_row",
    "RecordedReport",
    "SOURCE_KEYS",
]

#: progress.csv's columns; the current tree's supply (``uncovered_voxels``, ``overlap_voxels``:
#: tissue voxels in no supply sphere, in two or more); one acceptance column per move kind of
#: the registry (savo_gui.core.registry.MOVES), empty where the chunk proposed none of that kind
PROGRESS_HEADER = [
    "step",
    "temperature",
    "cost_total",
    "best_total",
    "C_w",
    "C_v",
    "C_o",
    "C_s",
    "best_C_w",
    "best_C_v",
    "best_C_o",
    "best_C_s",
    "uncovered_voxels",
    "overlap_voxels",
    *(f"acc_{name}" for name in MOVE_NAMES),
    "seconds",
]


#: every state status.json can hold; ``interrupted`` is only ever read (see RunDirectory.status)
STATES = ("created", "running", "stopped", "finished", "failed")

#: what params.toml's optional ``[source]`` table may say about the inputs a run was made
#: from (docs/run-directory.md): the tissue's name, and the angiogram shown beside it (a
#: file's absolute path, or "demo" for the embedded demo's vessel map), and how the tissue was
#: prepared from which files (io.preparation.TissuePreparation.as_source); a what-if
#: occlusion (io.occlusion.prepare) adds the run it was made from, the inlet and what was done
OCCLUSION_SOURCE_KEYS = ("occluded_from", "occluded_inlet", "occlusion")
SOURCE_KEYS = ("tissue_name", "angiogram", *PREPARATION_SOURCE_KEYS, *OCCLUSION_SOURCE_KEYS)


class RunDirError(RuntimeError):
    """A run directory cannot be created, read or resumed; the message says why."""


def _size(n: int) -> str:
    """A byte count as a person reads it (kB, MB, GB; powers of 1000)."""
    for unit, scale in (("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= scale:
            return f"{n / scale:.1f} {unit}"
    return f"{int(n)} bytes"


def disk_error(e: OSError, path, need_bytes: int | None = None) -> RunDirError:
    """One clear message for a failed write: which file, why, and what to do."""
    path = Path(path)
    if e.errno == errno.ENOSPC:
        try:
            have = f" ({_size(shutil.disk_usage(path.parent).free)} free there)"
        except OSError:
            have = ""
        need = f"; it needs about {_size(need_bytes)}" if need_bytes else ""
        return RunDirError(
            f"the disk is full writing {path}{have}{need}: free some space there and rerun "
            "the command (a run resumes from its last checkpoint)"
        )
    if e.errno in (errno.EACCES, errno.EPERM, errno.EROFS):
        return RunDirError(f"cannot write {path} ({e.strerror}): choose a folder you can write to")
    return RunDirError(f"cannot write {path} ({e.strerror or e})")


def score_forest(
    forest: Forest, tissue: Tissue, params: Params, inlet_labels: np.ndarray | None = None
) -> dict:
    """:func:`score_tree` of a forest (every tree together, in the engine's node numbering),
    plus ``per_inlet``: each inlet's name, terminals, flow (ml/min), inlet radius (mm), its
    segments' C_w, C_v, C_o and, with ``inlet_labels`` (the territories: label k + 1 where
    inlet k feeds the voxel), the C_s of the voxels of its territory and their count, with the
    weighted forms. The per-inlet terms add up to the totals (C_s exactly)."""
    nodes, _ = forest.node_table()
    rc = full_cost(nodes.parent, nodes.xyz_mm * 1e-3, tissue, params)
    out = _cost_dict(rc, tissue, params)
    penalty = None if inlet_labels is None else rc.supply_penalty(tissue.labels)
    per = []
    for k, (inlet, tree, ic) in enumerate(zip(forest.inlets, forest.trees, rc.per_inlet)):
        mine = None if penalty is None else inlet_labels == k + 1
        top = tree.children(0)
        per.append(
            {
                "name": inlet.name,
                "xyz_mm": list(inlet.xyz_mm),
                "flow_mode": inlet.flow_mode,
                "prescribed_flow_ml_per_min": inlet.flow_ml_per_min,
                "n_terminals": ic.n_terminals,
                "flow_ml_per_min": float(tree.root_flow_ml_per_min),
                "inlet_radius_mm": float(tree.radius_mm[top[0]]) if top.size else 0.0,
                "C_w": ic.c_w,
                "C_v": ic.c_v,
                "C_o": ic.c_o,
                "C_s": None if mine is None else int(penalty[mine].sum()),
                "territory_voxels": None if mine is None else int(np.count_nonzero(mine)),
                "uncovered_voxels": None
                if mine is None
                else int(np.count_nonzero(mine & (rc.supply_count == 0))),
                "weighted": {
                    "A_wv(C_w+C_v)": params.a_wv * (ic.c_w + ic.c_v),
                    "A_o C_o": params.a_o * ic.c_o,
                },
            }
        )
    out["per_inlet"] = per
    return out


def _cost_dict(rc, tissue: Tissue, params: Params) -> dict:
    c = Costs(rc.c_w, rc.c_v, rc.c_o, rc.c_s, params.a_wv, params.a_o, params.a_s)
    out = c.as_dict()
    out.update(
        uncovered_voxels=rc.uncovered_voxels,
        overlap_voxels=rc.overlap_voxels,
        n_tissue_voxels=tissue.n_tissue_voxels,
        blood_volume_ml=rc.blood_volume_m3 * 1e6,
        terminals_outside_tissue=rc.terminals_outside_tissue,
        weighted={k: v for k, v in c.weighted().items()},
    )
    return out


def score_tree(tree: VascularTree, tissue: Tissue, params: Params) -> dict:
    """Every cost term of a tree by the full (reference) cost code, as written to cost.json.

    The tree is scored in its node numbering (:meth:`VascularTree.node_table`: the engine's
    for a tree from the annealer or a tree.csv), the order the reference sums run in."""
    nodes = tree.node_table()
    rc = full_cost(nodes.parent, nodes.xyz_mm * 1e-3, tissue, params)
    return _cost_dict(rc, tissue, params)


def _fmt(x):
    if x is None:
        return ""
    if isinstance(x, float):
        return f"{x:.10g}" if math.isfinite(x) else str(x)
    return str(x)


#: the date-time stamp that starts the folder names the desktop application gives new runs
_STAMP = re.compile(r"^\d{8}-\d{4,6}-")


def _clean_source(source: dict | None) -> dict:
    """The ``[source]`` keys that are set (TOML has no null): numbers and lists as they are,
    anything else as a string."""

    def value(v):
        return v if isinstance(v, int | float | list) and not isinstance(v, bool) else str(v)

    return {k: value(source[k]) for k in SOURCE_KEYS if source and source.get(k) not in (None, "")}


def read_run_params(path) -> tuple[Params, dict, dict]:
    """params.toml of the run directory ``path``: ``(params, [run] table, [source] table)``.

    Cheap (no volume is read): what a list of runs needs. Raises :class:`RunDirError` when
    there is no params.toml or it cannot be read."""
    pfile = Path(path) / "params.toml"
    if not pfile.exists():
        raise RunDirError(f"{path} is not a run directory (no params.toml)")
    try:
        doc = tomllib.loads(pfile.read_text())
        params = Params.from_dict(doc["params"])
        run = dict(doc["run"])
    except (OSError, UnicodeDecodeError, KeyError, TypeError, ValueError) as e:
        # (TOMLDecodeError and ParamError are ValueErrors)
        raise RunDirError(f"{pfile}: unreadable run parameters ({e})") from e
    source = doc.get("source")
    return params, run, _clean_source(source if isinstance(source, dict) else None)


def read_run_inlets(path, run: dict | None = None) -> tuple[Inlet, ...]:
    """The inlets of the run directory ``path`` (params.toml's ``[[inlets]]``; a run written
    before inlets had names has one, "root", at ``[run] root_mm``)."""
    pfile = Path(path) / "params.toml"
    try:
        doc = tomllib.loads(pfile.read_text())
    except (OSError, UnicodeDecodeError, ValueError) as e:
        raise RunDirError(f"{pfile}: unreadable run parameters ({e})") from e
    run = run if run is not None else doc.get("run", {})
    try:
        if "inlets" in doc:
            return check_inlets(Inlet.from_dict(d) for d in doc["inlets"])
        return (Inlet(ROOT_NAME, run["root_mm"]),)
    except (InletError, KeyError, TypeError) as e:
        raise RunDirError(f"{pfile}: unreadable inlets ({e})") from e


def _inlets_or_root(inlets, root_mm) -> tuple[Inlet, ...]:
    if inlets is not None:
        return check_inlets(inlets)
    if root_mm is None:
        raise RunDirError("a run needs a root or at least one inlet")
    return (Inlet(ROOT_NAME, np.asarray(root_mm, dtype=np.float64).reshape(3)),)


def _same_inlets(a, b) -> bool:
    return len(a) == len(b) and all(
        x.name == y.name
        and x.flow_mode == y.flow_mode
        and x.flow_ml_per_min == y.flow_ml_per_min
        and np.allclose(x.xyz_mm, y.xyz_mm, atol=1e-9, rtol=0)
        for x, y in zip(a, b)
    )


def read_status(path, steps: int = 0) -> dict:
    """status.json of the run directory ``path``, as written, except that a ``running`` run
    whose directory no live process holds (killed with SIGKILL, a power cut) reads as
    ``interrupted``; ``unknown`` (step 0 of ``steps``) when there is none or it is unreadable."""
    path = Path(path)
    try:
        st = json.loads((path / "status.json").read_text())
        if not isinstance(st, dict):
            raise ValueError("not a JSON object")
    except (OSError, ValueError):
        return {"state": "unknown", "step": 0, "steps": int(steps), "message": ""}
    if st.get("state") == "running":
        holder = read_lock(path)
        if holder is None or holder.alive() is False:
            st["state"] = "interrupted"
            st["message"] = (
                "the process running it is gone (killed?); rerun the command to resume "
                "from the last checkpoint"
            )
    return st


def _num(cell: str | None) -> float | None:
    return float(cell) if cell not in (None, "") else None


@dataclass
class RecordedReport(ChunkReport):
    """A chunk report read back from progress.csv, which keeps each move kind's acceptance
    rate but not its counts: :attr:`acceptance` gives the rates as written (None where the
    chunk proposed none of that kind)."""

    rates: dict = field(default_factory=dict)

    @property
    def acceptance(self) -> dict[str, float | None]:
        return dict(self.rates)


def _report(
    row: dict, params: Params, previous_step: int, best_step: int, tissue_voxels: int | None
) -> ChunkReport:
    """A :class:`ChunkReport` from one progress.csv row (as :meth:`RunDirectory.record`
    wrote it): the same costs, temperature, step, seconds, acceptance rates and, where the
    row counted it and ``tissue_voxels`` is given, the supply."""
    w = (params.a_wv, params.a_o, params.a_s)

    def costs(prefix: str) -> Costs:
        return Costs(
            float(row[f"{prefix}C_w"]),
            float(row[f"{prefix}C_v"]),
            float(row[f"{prefix}C_o"]),
            int(float(row[f"{prefix}C_s"])),
            *w,
        )

    step = int(row["step"])
    seconds = float(row.get("seconds") or 0.0)
    # the kinds the anneal reports (Annealer's chunk reports): the paper's and any other
    # with a weight
    shown = [m.name for m, wk in zip(MOVES, params.kind_weights) if m.paper or wk > 0]
    rates = {name: _num(row.get(f"acc_{name}")) for name in shown}
    uncovered, overlap = _num(row.get("uncovered_voxels")), _num(row.get("overlap_voxels"))
    supply = None
    if tissue_voxels is not None and uncovered is not None and overlap is not None:
        supply = Supply(int(tissue_voxels), int(uncovered), int(overlap))
    return RecordedReport(
        step=step,
        steps_total=int(params.steps),
        temperature=float(row["temperature"]),
        current=costs(""),
        best=costs("best_"),
        best_step=best_step,
        proposed={},
        accepted={},
        seconds=seconds,
        steps_per_second=(step - previous_step) / seconds if seconds > 0 else 0.0,
        done=step >= params.steps,
        supply=supply,
        n_end=int(params.n_end),
        rates=rates,
    )


def read_progress(
    path, params: Params, upto_step: int | None = None, tissue_voxels: int | None = None
) -> list[ChunkReport]:
    """The rows of progress.csv in the run directory ``path`` as :class:`ChunkReport` objects
    (what the anneal yielded for each chunk, so a reader can replay them), up to ``upto_step``
    (the resumable checkpoint's step: rows past it are dropped on resume). A row that cannot
    be read ends the list there; no file gives []. ``best_step`` is the first step at which
    the best total reached its value (progress.csv does not record it). With the tissue's
    voxel count, the rows that counted the supply carry it (:attr:`ChunkReport.supply`)."""
    out: list[ChunkReport] = []
    try:
        fh = open(Path(path) / "progress.csv", newline="")
    except OSError:
        return out
    with fh:
        previous, best_step, best = 0, 0, None
        for row in csv.DictReader(fh):
            try:
                step = int(row["step"])
                if upto_step is not None and step > upto_step:
                    break
                if row["best_total"] != best:
                    best, best_step = row["best_total"], step
                out.append(_report(row, params, previous, best_step, tissue_voxels))
            except (KeyError, TypeError, ValueError):
                break
            previous = step
    return out


def last_progress_row(path) -> dict | None:
    """The last complete row of progress.csv in ``path`` as {column: text}, reading only the
    file's header and its end (a long run's file holds thousands of rows); None without one."""
    try:
        with open(Path(path) / "progress.csv", "rb") as fh:
            first = fh.readline()
            size = fh.seek(0, os.SEEK_END)
            fh.seek(max(len(first), size - 8192))
            tail = fh.read().decode("utf-8", "replace")
    except OSError:
        return None
    header = first.decode("utf-8", "replace").strip()
    lines = tail.split("\n")[:-1]  # the last piece is a row being appended, or empty
    lines = [ln for ln in lines if ln.strip()]
    if not header or not lines:
        return None
    names = header.split(",")
    cells = lines[-1].split(",")
    return dict(zip(names, cells)) if len(cells) == len(names) else None


class RunDirectory:
    """One run's folder (see docs/run-directory.md)."""

    def __init__(
        self,
        path,
        tissue: Tissue,
        root_mm,
        params: Params,
        seed: int,
        source: dict | None = None,
        *,
        inlets=None,
    ):
        self.path = Path(path)
        self.tissue = tissue
        #: the inlets (one named "root" for a run given ``root_mm``)
        self.inlets: tuple[Inlet, ...] = _inlets_or_root(inlets, root_mm)
        #: the first inlet's position, mm (the root of a one-inlet run)
        self.root_mm = np.asarray(self.inlets[0].xyz_mm, dtype=np.float64)
        self.params = params
        self.seed = int(seed)
        #: params.toml's ``[source]`` (:data:`SOURCE_KEYS`); empty when nothing was recorded
        self.source = _clean_source(source)

    # ------------------------------------------------------------------ creation
    @classmethod
    def create(
        cls,
        path,
        tissue: Tissue,
        root_mm,
        params: Params,
        seed: int = 0,
        exist_ok: bool = True,
        source: dict | None = None,
        *,
        inlets=None,
    ) -> RunDirectory:
        """Create (or reuse, when it holds the same run) a run directory.

        ``source`` (keys :data:`SOURCE_KEYS`) records where the inputs came from, for a
        reader that reopens the run as it was made; it does not make a run another one."""
        path = Path(path)
        inlets = _inlets_or_root(inlets, root_mm)
        if (path / "params.toml").exists():
            old = cls.open(path)
            same = (
                old.params.to_dict() == params.to_dict()
                and old.seed == int(seed)
                and _same_inlets(old.inlets, inlets)
                and old.tissue.shape == tissue.shape
                and np.array_equal(old.tissue.labels, tissue.labels)
                and np.allclose(old.tissue.affine, tissue.affine)
            )
            if not same:
                raise RunDirError(
                    f"{path} already holds a different run (other parameters, seed, inlets or "
                    "tissue); choose another --out folder or delete it"
                )
            if not exist_ok:
                raise RunDirError(f"{path} already exists")
            return old
        try:
            path.mkdir(parents=True, exist_ok=True)
            probe = path / ".write-test"
            probe.write_bytes(b"")
            probe.unlink()
        except OSError as e:
            raise RunDirError(
                f"{path}: cannot write here ({e.strerror}); choose a writable folder"
            ) from e
        rd = cls(path, tissue, None, params, seed, source, inlets=inlets)
        save_labels_nifti(tissue, path / "tissue.nii.gz")
        rd._write_params()
        rd.write_status("created", 0, "")
        return rd

    def _write_params(self):
        doc = {
            "params": self.params.to_toml_table(),
            "run": {
                "root_mm": [float(v) for v in self.root_mm],
                "seed": self.seed,
                "code_version": __version__,
                "tissue_file": "tissue.nii.gz",
                "created_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
            },
        }
        doc["inlets"] = [i.to_dict() for i in self.inlets]
        if self.source:
            doc["source"] = dict(self.source)
        atomic_write_text(self.path / "params.toml", tomli_w.dumps(doc))

    @classmethod
    def open(cls, path) -> RunDirectory:
        path = Path(path)
        params, run, source = read_run_params(path)
        try:
            root = np.asarray(run["root_mm"], dtype=float)
            seed = int(run["seed"])
            inlets = read_run_inlets(path, run)
        except (KeyError, TypeError, ValueError) as e:
            raise RunDirError(f"{path / 'params.toml'}: unreadable run parameters ({e})") from e
        # the tissue is named as it was when the run was made (not after tissue.nii.gz, whose
        # path says nothing about it)
        name = source.get("tissue_name") or _STAMP.sub("", path.name) or path.name
        tissue = load_labels_nifti(path / run.get("tissue_file", "tissue.nii.gz"), name=name)
        return cls(path, tissue, root, params, seed, source, inlets=inlets)

    # ------------------------------------------------------------------ annealer
    @property
    def checkpoint_path(self) -> Path:
        return self.path / "checkpoint.npz"

    @property
    def previous_checkpoint_path(self) -> Path:
        return self.path / "checkpoint.prev.npz"

    def new_annealer(self) -> Annealer:
        """A new annealer at step 0: from the warm start's tree when the run has one
        (``init-tree.npz``, :mod:`savo_gui.io.initial_tree`), else from its own."""
        from .initial_tree import INIT_TREE_FILE, read_initial_tree

        init = self.path / INIT_TREE_FILE
        initial = read_initial_tree(init) if init.exists() else None
        return Annealer(
            self.tissue, None, self.params, self.seed, inlets=self.inlets, initial=initial
        )

    def resume(self, *, from_previous: bool = False, notes: list[str] | None = None) -> Annealer:
        """The annealer from the latest checkpoint, or a fresh one if there is none.

        A refused latest checkpoint (corrupt, another format or run) raises CheckpointError
        and the file is left untouched; the message says whether ``checkpoint.prev.npz`` is
        usable. With ``from_previous``, that previous checkpoint is used instead, and the
        refused one is kept aside as ``checkpoint.refused.npz`` (so the next checkpoint does
        not rotate it over the good previous one). A missing latest checkpoint beside a
        previous one (a stop between the two renames of a checkpoint write) resumes from the
        previous one. Every such decision is appended to ``notes``.
        """
        notes = notes if notes is not None else []
        cur, prev = self.checkpoint_path, self.previous_checkpoint_path
        if not cur.exists():
            if prev.exists():
                ann = self._load(prev)
                notes.append(
                    f"{cur.name} is missing (the run stopped while replacing it): resumed from "
                    f"{prev.name} at step {ann.step:,}"
                )
                return ann
            return self.new_annealer()
        try:
            return self._load(cur)
        except CheckpointError as e:
            if not prev.exists():
                raise CheckpointError(
                    f"{e}; there is no {prev.name} to fall back on: delete {cur} to start "
                    "the run again from step 0"
                ) from e
            try:
                ann_prev = self._load(prev)
            except CheckpointError as e2:
                raise CheckpointError(
                    f"{e}; {prev.name} cannot be used either ({e2}): delete both to start the "
                    "run again from step 0"
                ) from e
            if not from_previous:
                raise CheckpointError(
                    f"{e}. The previous checkpoint {prev.name} (step {ann_prev.step:,}) is "
                    "valid: rerun with --resume-from-previous to continue from it"
                ) from e
            aside = self.path / "checkpoint.refused.npz"
            os.replace(cur, aside)
            notes.append(
                f"{cur.name} was refused ({e}); kept as {aside.name}; resumed from "
                f"{prev.name} at step {ann_prev.step:,}"
            )
            return ann_prev

    def _checkpoint_nbytes(self, ann: Annealer) -> int:
        """About how many bytes a checkpoint takes (the last one's size, else the state's)."""
        try:
            return self.checkpoint_path.stat().st_size
        except OSError:
            return ann.state_nbytes()

    def _load(self, path: Path) -> Annealer:
        return Annealer.from_checkpoint(path, self.tissue, self.params)

    def has_checkpoint(self) -> bool:
        return self.checkpoint_path.exists()

    def checkpoint(self, ann: Annealer):
        try:
            ann.save_checkpoint(self.checkpoint_path)
        except OSError as e:
            raise disk_error(e, self.checkpoint_path, self._checkpoint_nbytes(ann)) from e
        self.write_status("finished" if ann.done else "running", ann.step, "")

    # ------------------------------------------------------------------ records
    def record(self, rep: ChunkReport):
        """Append one chunk to progress.csv (and truncate rows past a resumed step)."""
        pfile = self.path / "progress.csv"
        new = not pfile.exists()
        acc = rep.acceptance
        row = [
            rep.step,
            rep.temperature,
            rep.current.total,
            rep.best.total,
            rep.current.c_w,
            rep.current.c_v,
            rep.current.c_o,
            rep.current.c_s,
            rep.best.c_w,
            rep.best.c_v,
            rep.best.c_o,
            rep.best.c_s,
            None if rep.supply is None else rep.supply.uncovered_voxels,
            None if rep.supply is None else rep.supply.overlap_voxels,
            *(acc.get(name) for name in MOVE_NAMES),
            rep.seconds,
        ]
        with open(pfile, "a", newline="") as fh:
            w = csv.writer(fh, lineterminator="\n")
            if new:
                w.writerow(PROGRESS_HEADER)
            w.writerow([_fmt(x) for x in row])

    def trim_progress(self, step: int):
        """Drop progress rows beyond ``step`` (after resuming from an earlier checkpoint).

        A progress.csv written by an earlier version with other columns (fewer move kinds)
        is rewritten under today's header, each value kept under its column's name and the
        new columns empty, so that every row has the same columns."""
        pfile = self.path / "progress.csv"
        if not pfile.exists():
            return
        with open(pfile, newline="") as fh:
            rows = list(csv.reader(fh))
        if not rows:
            return
        head, body = rows[0], [r for r in rows[1:] if r and int(r[0]) <= step]
        if head != PROGRESS_HEADER:
            where = {name: i for i, name in enumerate(head)}
            body = [[r[where[c]] if c in where else "" for c in PROGRESS_HEADER] for r in body]
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerows([PROGRESS_HEADER, *body])
        atomic_write_text(pfile, buf.getvalue())

    def write_status(self, state: str, step: int, message: str):
        """Write status.json: ``state`` (one of :data:`STATES`), step, steps, message, and
        who wrote it (host, pid) when (UTC)."""
        if state not in STATES:
            raise ValueError(f"unknown run state {state!r}")
        doc = {
            "state": state,
            "step": int(step),
            "steps": int(self.params.steps),
            "message": message,
            "host": socket.gethostname(),
            "pid": os.getpid(),
            "updated_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        }
        atomic_write_text(self.path / "status.json", json.dumps(doc, indent=1) + "\n")

    def status(self) -> dict:
        """status.json as written; a ``running`` run whose directory no live process holds
        (killed with SIGKILL, a power cut) reads as ``interrupted`` (:func:`read_status`)."""
        return read_status(self.path, self.params.steps)

    def read_progress(self, upto_step: int | None = None) -> list[ChunkReport]:
        """progress.csv as chunk reports (:func:`read_progress`), with the supply."""
        return read_progress(self.path, self.params, upto_step, self.tissue.n_tissue_voxels)

    def write_best(self, ann: Annealer) -> dict:
        """Write tree.csv, cost.json and territories.nii.gz (with its label tables) for the
        best forest so far."""
        forest = ann.best_forest()
        write_forest(self.path / "tree.csv", forest)
        terr = write_territories(
            self.path,
            self.tissue,
            forest,
            q_grey_per_s=self.params.q_grey_per_s,
            q_white_per_s=self.params.q_white_per_s,
        )
        cost = score_forest(forest, self.tissue, self.params, terr.territories.inlet_labels)
        cost["step"] = ann.best_step
        atomic_write_text(self.path / "cost.json", json.dumps(cost, indent=1) + "\n")
        return cost

    def finish(self, ann: Annealer, state: str | None = None, message: str = "") -> dict:
        """Checkpoint, write the best tree and its cost, and the final status."""
        self.checkpoint(ann)
        try:
            cost = self.write_best(ann)
        except OSError as e:
            raise disk_error(e, self.path / "tree.csv") from e
        state = state or ("finished" if ann.done else "stopped")
        if state == "stopped" and not message:
            message = f"stopped at step {ann.step:,}"
        if state == "stopped":
            message += "; rerun the same command to resume"
        self.write_status(state, ann.step, message)
        return cost

    def read_cost(self) -> dict:
        return json.loads((self.path / "cost.json").read_text())

    def read_forest(self) -> Forest:
        """The run's tree.csv as one tree per inlet."""
        return read_forest(self.path / "tree.csv", name=self.path.name)

    def read_tree(self) -> VascularTree:
        """The run's tree.csv (ids = node numbers); :class:`~.treecsv.TreeCSVError` if bad."""
        return read_tree_csv(self.path / "tree.csv", name=self.path.name)


__all__ += ["CheckpointError"]


def default_chunk_steps(params: Params) -> int:
    """Steps per reported chunk: about 500 rows over a whole schedule."""
    return int(min(max(params.steps // 500, 10_000), 5_000_000, params.checkpoint_every_steps))


#: the exit status of a command stopped by each signal (128 + the signal's number)
SIGNAL_EXIT = {signal.SIGINT: 130, signal.SIGTERM: 143}


class StopSignals:
    """While active, SIGINT and SIGTERM ask the run to stop instead of raising at once.

    The engine's state is only consistent between chunks (a chunk ends with resyncs and
    neighbour-table rebuilds in Python), so a KeyboardInterrupt raised part-way would
    checkpoint a state from which the resumed run differs. The first signal sets
    :attr:`signum`; :func:`execute` stops after the chunk under way, checkpoints and
    returns. A second signal raises KeyboardInterrupt at once: nothing is checkpointed
    then, and the run resumes from its last checkpoint, still bit-identically.

    Handlers can only be installed in the main thread; elsewhere (a GUI worker, a Dask
    task) this does nothing and the caller's own stop mechanism applies.
    """

    def __init__(self):
        self.signum: int | None = None
        self._old: dict = {}

    def _handle(self, signum, frame):
        if self.signum is not None:
            raise KeyboardInterrupt
        self.signum = signum

    def __enter__(self) -> StopSignals:
        if threading.current_thread() is threading.main_thread():
            for s in SIGNAL_EXIT:
                self._old[s] = signal.signal(s, self._handle)
        return self

    def __exit__(self, *exc):
        for s, h in self._old.items():
            signal.signal(s, h)
        self._old = {}

    @property
    def name(self) -> str:
        return signal.Signals(self.signum).name if self.signum else ""


def open_annealer(rd: RunDirectory, *, from_previous: bool = False, notes=None) -> Annealer:
    """Start or resume the anneal of a run directory: the annealer from its checkpoint (or a
    new one), progress.csv trimmed to it, ``notes`` told from which step (the first part of
    the run service, shared by :func:`execute` and the desktop application)."""
    notes = notes if notes is not None else []
    ann = rd.resume(from_previous=from_previous, notes=notes)
    if ann.done:
        notes.append(f"{rd.path} is already finished at step {ann.step:,}: rewriting its results")
    elif ann.step > 0:
        notes.append(f"resuming {rd.path} from step {ann.step:,} of {ann.steps_total:,}")
    rd.trim_progress(ann.step)
    return ann


@dataclass
class Chunk:
    """What the run service yields after every chunk."""

    report: ChunkReport
    annealer: Annealer
    #: problems with writes the service was told to survive (``keep_going``)
    notes: list[str]
    #: whether the last checkpoint attempt succeeded
    saved: bool


def run_chunks(
    ann: Annealer,
    rd: RunDirectory | None,
    *,
    chunk_steps: int | None = None,
    target_seconds: float | None = None,
    checkpoint_seconds: float | None = None,
    max_steps: int | None = None,
    keep_going: bool = False,
):
    """The run service: anneal ``ann`` chunk by chunk, writing ``rd``'s files.

    A generator: after every chunk (its progress row written) it yields a :class:`Chunk`;
    send it ``"stop"`` (or a reason, any other string) to stop there. It checkpoints when a
    chunk ends on a multiple of ``checkpoint_every_steps`` (chunks are cut to end there) and,
    with ``checkpoint_seconds``, when that long has passed since the last checkpoint. When the
    schedule ends, when stopped, or after ``max_steps`` steps of this call it writes the final
    checkpoint, tree.csv, cost.json and status.json (:meth:`RunDirectory.finish`) and returns
    ``{"state", "step", "cost", "notes", "saved", "reason"}``. Closing it (or an exception in
    the caller) writes nothing more.

    ``chunk_steps`` is the chunk length (default :func:`default_chunk_steps`); with
    ``target_seconds`` the length adapts so that a chunk takes about that long (the desktop
    application, to keep Stop prompt). A failed write raises :class:`RunDirError` (a full disk
    named), unless ``keep_going``: then it is reported in :attr:`Chunk.notes`, the anneal goes
    on in memory and the next checkpoint tries again. ``rd`` None runs in memory only.
    """
    chunk = int(chunk_steps or default_chunk_steps(ann.params))
    every = max(1, int(ann.params.checkpoint_every_steps))
    budget = math.inf if max_steps is None else int(max_steps)
    done_here = 0
    saved = True
    last_ckpt = time.monotonic()
    reason = ""
    notes: list[str] = []

    def attempt(what: str, fn, *args, file: str | None = None) -> bool:
        try:
            fn(*args)
            return True
        except (OSError, RunDirError) as e:
            err = disk_error(e, rd.path / (file or what)) if isinstance(e, OSError) else e
            if not keep_going:
                raise err from e
            notes.append(f"writing {what} failed: {err}; the anneal goes on in memory")
            return False

    if rd is not None:
        rd.write_status("running", ann.step, "")
    while not ann.done:
        if done_here >= budget:
            reason = f"stopped after {done_here:,} steps (a step budget)"
            break
        # chunks end on checkpoint boundaries so checkpoints land at fixed steps
        take = min(chunk, every - ann.step % every, int(min(budget - done_here, 2**62)))
        rep = ann.run(take)
        done_here += take
        if target_seconds and rep.seconds > 0:
            ideal = chunk * target_seconds / rep.seconds
            chunk = int(max(100, min(ideal, 4 * chunk)))
        notes = []
        if rd is not None:
            attempt("progress.csv", rd.record, rep)
        command = yield Chunk(rep, ann, notes, saved)
        if command:
            reason = command if command != "stop" else f"stopped at step {ann.step:,}"
            break
        now = time.monotonic()
        due = ann.step % every == 0 or (
            checkpoint_seconds is not None and now - last_ckpt >= checkpoint_seconds
        )
        if rd is not None and due and not ann.done:
            saved = attempt("checkpoint.npz", rd.checkpoint, ann)
            last_ckpt = now
    state = "finished" if ann.done else "stopped"
    notes = []
    cost = None
    if rd is not None:
        result = {}

        def finish():
            message = reason if state == "stopped" else ""
            result["cost"] = rd.finish(ann, state=state, message=message)

        saved = attempt("the final files", finish, file="tree.csv")
        cost = result.get("cost")
    return {
        "state": state,
        "step": ann.step,
        "cost": cost,
        "notes": notes,
        "saved": saved,
        "reason": reason,
    }


class RunService:
    """:func:`run_chunks` as a plain loop: ``for chunk in service: ...``, ``service.stop()``
    to end after the chunk just seen, ``service.result`` (the generator's return value) after
    the loop."""

    def __init__(self, chunks):
        self._chunks = chunks
        self._command: str | None = None
        self.result: dict | None = None

    def __iter__(self):
        while True:
            try:
                if self._command is None:
                    got = next(self._chunks)
                else:
                    got = self._chunks.send(self._command)
            except StopIteration as end:
                self.result = end.value
                return
            self._command = None
            yield got

    def stop(self, reason: str = "stop") -> None:
        """End the run after the chunk just yielded (``reason`` goes to status.json)."""
        self._command = reason


def execute(
    rd: RunDirectory,
    *,
    chunk_steps: int | None = None,
    on_report=None,
    should_stop=None,
    max_steps: int | None = None,
    notify=None,
    lock: DirectoryLock | None = None,
    resume_from_previous: bool = False,
    what: str = "savo run",
) -> dict:
    """Run (or resume) the anneal of a run directory to its end, or until told to stop:
    :func:`open_annealer` and :func:`run_chunks`, under the directory's lock, with SIGINT
    and SIGTERM turned into a stop (``savo run`` and every ensemble member).

    ``on_report(report, annealer)`` is called after every chunk; ``should_stop()`` is polled
    between chunks, and so are SIGINT and SIGTERM (:class:`StopSignals`) when called from the
    main thread. ``max_steps`` stops after that many steps of this call (for tests and for
    interruption drills). ``notify(text)`` hears what the user should know (resumed from
    which step, a stop request). The directory is locked for the whole call (``savo.lock``,
    see :mod:`savo_gui.io.lock`), unless the caller passes the ``lock`` it holds.

    Every way the call ends is written to status.json: ``finished``, ``stopped`` (with the
    signal or reason) or ``failed`` with the message, before the error is re-raised.

    Returns a summary dict (state, step, cost, annealer, signal: the signal's number or
    None).

    Raises
    ------
    RunDirError
        Another process holds the directory, or a write failed (a full disk: the message
        names the file and the space needed).
    CheckpointError
        The latest checkpoint is refused (the message says whether the previous is usable).
    """
    say = notify or (lambda text: None)
    own = None
    if lock is None:
        own = DirectoryLock(rd.path, LockOwner.current(f"{what} {rd.path}"))
        try:
            for note in own.acquire():
                say(note)
        except LockHeld as e:
            raise RunDirError(str(e)) from e
    held = own or lock
    ann = None
    try:
        with StopSignals() as stop:
            notes: list[str] = []
            ann = open_annealer(rd, from_previous=resume_from_previous, notes=notes)
            for note in notes:
                say(note)
            service = RunService(run_chunks(ann, rd, chunk_steps=chunk_steps, max_steps=max_steps))
            for got in service:
                if on_report is not None:
                    on_report(got.report, ann)
                if stop.signum is not None:
                    say(f"{stop.name}: stopping at step {ann.step:,} and saving a checkpoint")
                    service.stop(f"stopped by {stop.name} at step {ann.step:,}")
                elif should_stop is not None and should_stop():
                    service.stop()
            result = service.result
    except KeyboardInterrupt:
        # a second signal: quit now, keep the last checkpoint (the state in memory may be
        # part-way through a chunk's bookkeeping, so it is not saved)
        step = ann.step if ann is not None else 0
        _status_best_effort(
            rd, held, "stopped", step, "stopped at once by a second signal; rerun to resume "
            "from the last checkpoint",
        )  # fmt: skip
        raise
    except BaseException as e:
        step = ann.step if ann is not None else 0
        _status_best_effort(rd, held, "failed", step, f"{type(e).__name__}: {e}")
        raise
    finally:
        if own is not None:
            own.release()
    return {
        "state": result["state"],
        "step": result["step"],
        "cost": result["cost"],
        "annealer": ann,
        "signal": stop.signum,
    }


def _status_best_effort(rd: RunDirectory, lock, state: str, step: int, message: str):
    """Write the status, unless the directory is no longer ours (an ensemble that was
    stopped or taken over: its new holder writes it), ignoring a disk that refuses."""
    try:
        if lock.still_held():
            rd.write_status(state, step, message)
    except OSError:
        pass  # the disk that failed the run may refuse this too
