"""Run directories: the files every run writes (see docs/run-directory.md, the contract).

>>> rd = RunDirectory.create(out, tissue, root_mm, params, seed)
>>> ann = rd.new_annealer()            # or rd.resume() after a stop
>>> for report in ...: rd.record(report)
>>> rd.checkpoint(ann); rd.finish(ann)
"""

from __future__ import annotations

import csv
import datetime as _dt
import json
import math
import os
import tempfile
from pathlib import Path

import numpy as np
import tomli_w

from .. import __version__
from ..core.annealer import Annealer, CheckpointError, ChunkReport, Costs, TreeSnapshot
from ..core.params import ParamError, Params
from ..core.reference import full_cost
from ..core.tissue import Tissue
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


class RunDirError(RuntimeError):
    """A run directory cannot be created, read or resumed; the message says why."""


def _atomic_write_bytes(path: Path, data: bytes):
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _atomic_write_text(path: Path, text: str):
    _atomic_write_bytes(path, text.encode())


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
    _atomic_write_text(Path(path), "\n".join(rows) + "\n")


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
        _atomic_write_text(self.path / "params.toml", tomli_w.dumps(doc))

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

    def new_annealer(self) -> Annealer:
        return Annealer(self.tissue, self.root_mm, self.params, self.seed)

    def resume(self) -> Annealer:
        """The annealer from the latest checkpoint, or a fresh one if there is none.

        A corrupt latest checkpoint raises CheckpointError (the file is left untouched)."""
        if self.checkpoint_path.exists():
            return Annealer.from_checkpoint(self.checkpoint_path, self.tissue, self.params)
        return self.new_annealer()

    def has_checkpoint(self) -> bool:
        return self.checkpoint_path.exists()

    def checkpoint(self, ann: Annealer):
        ann.save_checkpoint(self.checkpoint_path)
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
        _atomic_write_text(pfile, "\n".join(keep) + "\n")

    def write_status(self, state: str, step: int, message: str):
        doc = {
            "state": state,
            "step": int(step),
            "steps": int(self.params.steps),
            "message": message,
        }
        _atomic_write_text(self.path / "status.json", json.dumps(doc, indent=1) + "\n")

    def status(self) -> dict:
        try:
            return json.loads((self.path / "status.json").read_text())
        except (OSError, ValueError):
            return {"state": "unknown", "step": 0, "steps": self.params.steps, "message": ""}

    def write_best(self, ann: Annealer) -> dict:
        """Write tree.csv and cost.json for the best tree so far."""
        tree = ann.best_tree()
        write_tree_csv(self.path / "tree.csv", tree)
        cost = score_tree(tree, self.tissue, self.params)
        cost["step"] = int(ann.xs[ann_best_step_index()])
        _atomic_write_text(self.path / "cost.json", json.dumps(cost, indent=1) + "\n")
        return cost

    def finish(self, ann: Annealer, state: str | None = None) -> dict:
        self.checkpoint(ann)
        cost = self.write_best(ann)
        self.write_status(state or ("finished" if ann.done else "stopped"), ann.step, "")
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


def execute(
    rd: RunDirectory,
    *,
    chunk_steps: int | None = None,
    on_report=None,
    should_stop=None,
    max_steps: int | None = None,
) -> dict:
    """Run (or resume) the anneal of a run directory to its end, or until told to stop.

    Checkpoints at every multiple of ``params.checkpoint_every_steps`` and when stopped;
    writes tree.csv / cost.json at the end (and on stop). ``on_report(report, annealer)`` is
    called after every chunk; ``should_stop()`` is polled between chunks. ``max_steps`` stops
    after that many steps of this call (for tests and for interruption drills).

    Returns a summary dict (state, step, cost).
    """
    ann = rd.resume()
    rd.trim_progress(ann.step)
    rd.write_status("running", ann.step, "")
    chunk = int(chunk_steps or default_chunk_steps(rd.params))
    every = rd.params.checkpoint_every_steps
    budget = max_steps if max_steps is not None else math.inf
    done_here = 0
    state = "finished"
    try:
        while not ann.done:
            if should_stop is not None and should_stop():
                state = "stopped"
                break
            if done_here >= budget:
                state = "stopped"
                break
            # chunks end on checkpoint boundaries so checkpoints land at fixed steps
            take = min(chunk, every - ann.step % every, int(min(budget - done_here, 2**62)))
            rep = ann.run(take)
            done_here += take
            rd.record(rep)
            if on_report is not None:
                on_report(rep, ann)
            if ann.step % every == 0 or ann.done:
                rd.checkpoint(ann)
    except KeyboardInterrupt:
        rd.finish(ann, state="stopped")
        raise
    cost = rd.finish(ann, state=state if not ann.done else "finished")
    return {
        "state": "finished" if ann.done else state,
        "step": ann.step,
        "cost": cost,
        "annealer": ann,
    }
