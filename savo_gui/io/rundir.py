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
import json
import math
import os
import shutil
import signal
import socket
import threading
from pathlib import Path

import numpy as np
import tomli_w

from .. import __version__
from ..core.annealer import Annealer, CheckpointError, ChunkReport, Costs, TreeSnapshot
from ..core.atomic import atomic_write_text
from ..core.params import ParamError, Params
from ..core.reference import full_cost
from ..core.tissue import Tissue
from .lock import DirectoryLock, LockHeld, LockOwner, read_lock
from .volumes import load_labels_nifti, save_labels_nifti

__all__ = [
    "RunDirectory",
    "RunDirError",
    "write_tree_csv",
    "read_tree_csv",
    "score_tree",
    "TREE_CSV_HEADER",
    "PROGRESS_HEADER",
]

TREE_CSV_HEADER = [
    "node",
    "parent",
    "x_mm",
    "y_mm",
    "z_mm",
    "radius_mm",
    "flow_ml_per_min",
    "n_terminals",
]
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
    "acc_bif_small",
    "acc_bif_large",
    "acc_term_small",
    "acc_term_large",
    "acc_swap",
    "seconds",
]


#: every state status.json can hold; ``interrupted`` is only ever read (see RunDirectory.status)
STATES = ("created", "running", "stopped", "finished", "failed")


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


def write_tree_csv(
    path,
    tree: TreeSnapshot,
    root_radius_mm: float | None = None,
    root_flow_ml_per_min: float | None = None,
):
    """Write a tree as the run directory's ``tree.csv`` (mm, ml/min, %.17g)."""
    rows = ["node,parent,x_mm,y_mm,z_mm,radius_mm,flow_ml_per_min,n_terminals"]
    r = tree.radius_mm
    f = tree.flow_ml_per_min
    for i in range(tree.n_nodes):
        x, y, z = tree.pos_mm[i]
        rows.append(
            f"{i},{int(tree.parent[i])},{x:.17g},{y:.17g},{z:.17g},{r[i]:.17g},"
            f"{f[i]:.17g},{int(tree.n_terminals[i])}"
        )
    atomic_write_text(Path(path), "\n".join(rows) + "\n")


def read_tree_csv(path) -> TreeSnapshot:
    """Read a ``tree.csv`` back (node ids must be 0..N-1 in order)."""
    path = Path(path)
    try:
        data = np.genfromtxt(path, delimiter=",", names=True, dtype=None, encoding="utf-8")
    except (OSError, ValueError) as e:
        raise RunDirError(f"{path}: cannot read tree ({e})") from e
    names = list(data.dtype.names or ())
    if names != TREE_CSV_HEADER:
        raise RunDirError(
            f"{path}: expected columns {','.join(TREE_CSV_HEADER)}, got {','.join(names)}"
        )
    data = np.atleast_1d(data)
    if not np.array_equal(data["node"], np.arange(len(data))):
        raise RunDirError(f"{path}: node ids must run 0..N-1 in order")
    return TreeSnapshot(
        parent=data["parent"].astype(np.int64),
        pos_mm=np.column_stack([data["x_mm"], data["y_mm"], data["z_mm"]]).astype(np.float64),
        radius_mm=data["radius_mm"].astype(np.float64),
        flow_ml_per_min=data["flow_ml_per_min"].astype(np.float64),
        n_terminals=data["n_terminals"].astype(np.int64),
    )


def score_tree(tree: TreeSnapshot, tissue: Tissue, params: Params) -> dict:
    """Every cost term of a tree by the full (reference) cost code, as written to cost.json."""
    rc = full_cost(tree.parent, tree.pos_mm * 1e-3, tissue, params)
    c = Costs(rc.c_w, rc.c_v, rc.c_o, rc.c_s, params.a_wv, params.a_o, params.a_s)
    out = c.as_dict()
    out.update(
        uncovered_voxels=rc.uncovered_voxels,
        n_tissue_voxels=tissue.n_tissue_voxels,
        terminals_outside_tissue=rc.terminals_outside_tissue,
        weighted={k: v for k, v in c.weighted().items()},
    )
    return out


def _fmt(x):
    if x is None:
        return ""
    if isinstance(x, float):
        return f"{x:.10g}" if math.isfinite(x) else str(x)
    return str(x)


class RunDirectory:
    """One run's folder (see docs/run-directory.md)."""

    def __init__(self, path, tissue: Tissue, root_mm, params: Params, seed: int):
        self.path = Path(path)
        self.tissue = tissue
        self.root_mm = np.asarray(root_mm, dtype=np.float64).reshape(3)
        self.params = params
        self.seed = int(seed)

    # ------------------------------------------------------------------ creation
    @classmethod
    def create(
        cls, path, tissue: Tissue, root_mm, params: Params, seed: int = 0, exist_ok: bool = True
    ) -> RunDirectory:
        """Create (or reuse, when it holds the same run) a run directory."""
        path = Path(path)
        if (path / "params.toml").exists():
            old = cls.open(path)
            same = (
                old.params.to_dict() == params.to_dict()
                and old.seed == int(seed)
                and np.allclose(old.root_mm, root_mm, atol=1e-9, rtol=0)
                and old.tissue.shape == tissue.shape
                and np.array_equal(old.tissue.labels, tissue.labels)
                and np.allclose(old.tissue.affine, tissue.affine)
            )
            if not same:
                raise RunDirError(
                    f"{path} already holds a different run (other parameters, seed, root or "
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
        rd = cls(path, tissue, root_mm, params, seed)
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
        atomic_write_text(self.path / "params.toml", tomli_w.dumps(doc))

    @classmethod
    def open(cls, path) -> RunDirectory:
        path = Path(path)
        pfile = path / "params.toml"
        if not pfile.exists():
            raise RunDirError(f"{path} is not a run directory (no params.toml)")
        import tomllib

        try:
            doc = tomllib.loads(pfile.read_text())
            params = Params.from_dict(doc["params"])
            run = doc["run"]
            root = np.asarray(run["root_mm"], dtype=float)
            seed = int(run["seed"])
        except (tomllib.TOMLDecodeError, KeyError, ParamError, ValueError) as e:
            raise RunDirError(f"{pfile}: unreadable run parameters ({e})") from e
        tissue = load_labels_nifti(path / run.get("tissue_file", "tissue.nii.gz"))
        return cls(path, tissue, root, params, seed)

    # ------------------------------------------------------------------ annealer
    @property
    def checkpoint_path(self) -> Path:
        return self.path / "checkpoint.npz"

    @property
    def previous_checkpoint_path(self) -> Path:
        return self.path / "checkpoint.prev.npz"

    def new_annealer(self) -> Annealer:
        return Annealer(self.tissue, self.root_mm, self.params, self.seed)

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
            acc["bif_small"],
            acc["bif_large"],
            acc["term_small"],
            acc["term_large"],
            acc["swap"],
            rep.seconds,
        ]
        with open(pfile, "a", newline="") as fh:
            w = csv.writer(fh)
            if new:
                w.writerow(PROGRESS_HEADER)
            w.writerow([_fmt(x) for x in row])

    def trim_progress(self, step: int):
        """Drop progress rows beyond ``step`` (after resuming from an earlier checkpoint)."""
        pfile = self.path / "progress.csv"
        if not pfile.exists():
            return
        lines = pfile.read_text().splitlines()
        keep = [lines[0]] + [ln for ln in lines[1:] if ln and int(ln.split(",")[0]) <= step]
        atomic_write_text(pfile, "\n".join(keep) + "\n")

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
        (killed with SIGKILL, a power cut) reads as ``interrupted``."""
        try:
            st = json.loads((self.path / "status.json").read_text())
        except (OSError, ValueError):
            return {"state": "unknown", "step": 0, "steps": self.params.steps, "message": ""}
        if st.get("state") == "running":
            holder = read_lock(self.path)
            if holder is None or holder.alive() is False:
                st["state"] = "interrupted"
                st["message"] = (
                    "the process running it is gone (killed?); rerun the command to resume "
                    "from the last checkpoint"
                )
        return st

    def write_best(self, ann: Annealer) -> dict:
        """Write tree.csv and cost.json for the best tree so far."""
        tree = ann.best_tree()
        write_tree_csv(self.path / "tree.csv", tree)
        cost = score_tree(tree, self.tissue, self.params)
        cost["step"] = int(ann.xs[ann_best_step_index()])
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

    def read_tree(self) -> TreeSnapshot:
        return read_tree_csv(self.path / "tree.csv")


def ann_best_step_index() -> int:
    from ..core import kernels as K

    return K.X_BSTEP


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
    """Run (or resume) the anneal of a run directory to its end, or until told to stop.

    Checkpoints at every multiple of ``params.checkpoint_every_steps`` and when stopped;
    writes tree.csv / cost.json at the end (and on stop). ``on_report(report, annealer)`` is
    called after every chunk; ``should_stop()`` is polled between chunks, and so are SIGINT
    and SIGTERM (:class:`StopSignals`) when called from the main thread. ``max_steps`` stops
    after that many steps of this call (for tests and for interruption drills).
    ``notify(text)`` hears what the user should know (resumed from which step, a stop
    request). The directory is locked for the whole call (``savo.lock``, see
    :mod:`savo_gui.io.lock`), unless the caller passes the ``lock`` it holds.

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
    try:
        with StopSignals() as stop:
            return _execute(
                rd, own or lock, stop, chunk_steps, on_report, should_stop, max_steps, say,
                resume_from_previous,
            )  # fmt: skip
    finally:
        if own is not None:
            own.release()


def _execute(rd, lock, stop, chunk_steps, on_report, should_stop, max_steps, say, from_previous):
    ann = None
    try:
        notes: list[str] = []
        ann = rd.resume(from_previous=from_previous, notes=notes)
        for note in notes:
            say(note)
        if ann.done:
            say(f"{rd.path} is already finished at step {ann.step:,}: rewriting its results")
        elif ann.step > 0:
            say(f"resuming {rd.path} from step {ann.step:,} of {ann.steps_total:,}")
        rd.trim_progress(ann.step)
        rd.write_status("running", ann.step, "")
        chunk = int(chunk_steps or default_chunk_steps(rd.params))
        every = rd.params.checkpoint_every_steps
        budget = max_steps if max_steps is not None else math.inf
        done_here = 0
        reason = ""
        while not ann.done:
            if stop.signum is not None:
                reason = f"stopped by {stop.name} at step {ann.step:,}"
                say(f"{stop.name}: stopping at step {ann.step:,} and saving a checkpoint")
                break
            if should_stop is not None and should_stop():
                reason = f"stopped at step {ann.step:,}"
                break
            if done_here >= budget:
                reason = f"stopped after {done_here:,} steps (a step budget)"
                break
            # chunks end on checkpoint boundaries so checkpoints land at fixed steps
            take = min(chunk, every - ann.step % every, int(min(budget - done_here, 2**62)))
            rep = ann.run(take)
            done_here += take
            try:
                rd.record(rep)
            except OSError as e:
                raise disk_error(e, rd.path / "progress.csv") from e
            if on_report is not None:
                on_report(rep, ann)
            if ann.step % every == 0 or ann.done:
                rd.checkpoint(ann)
        state = "finished" if ann.done else "stopped"
        cost = rd.finish(ann, state=state, message=reason if state == "stopped" else "")
    except KeyboardInterrupt:
        # a second signal: quit now, keep the last checkpoint (the state in memory may be
        # part-way through a chunk's bookkeeping, so it is not saved)
        step = ann.step if ann is not None else 0
        _status_best_effort(
            rd, lock, "stopped", step, "stopped at once by a second signal; rerun to resume "
            "from the last checkpoint",
        )  # fmt: skip
        raise
    except BaseException as e:
        step = ann.step if ann is not None else 0
        _status_best_effort(rd, lock, "failed", step, f"{type(e).__name__}: {e}")
        raise
    return {
        "state": state,
        "step": ann.step,
        "cost": cost,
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
