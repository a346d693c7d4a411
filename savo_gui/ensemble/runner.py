"""Run an ensemble on a Dask cluster: prepare the folder, lock it, submit, watch, summarise.

>>> with dask_client() as client:
...     outcome = run_ensemble(spec, Path("runs/e1"), client, on_progress=print)

The folder (docs/ensemble.md): ``ensemble.toml`` and ``tissue.nii.gz`` (the specification),
``members/<set>/seed-<NNNN>/`` (one ordinary run directory each), ``summary.csv``,
``best.csv`` and ``spread.csv``. Running the same specification on the same folder again
resumes it: finished members are skipped, the others continue from their checkpoints.

One task per member (:func:`~savo_gui.ensemble.member.run_member`). When a worker dies the
scheduler runs the task again on another worker, which resumes from the member's checkpoint;
after ``distributed.scheduler.allowed-failures`` deaths the member is reported as failed and
the others go on. This process holds the locks of the folder and of every member for the
whole run (:mod:`savo_gui.io.lock`); the tasks work only while the locks carry its token.
"""

from __future__ import annotations

import contextlib
import queue
import time
from dataclasses import dataclass, field
from pathlib import Path

from ..core.atomic import atomic_write_text
from ..io.lock import DirectoryLock, LockOwner
from ..io.rundir import RunDirectory, RunDirError
from ..io.volumes import save_labels_nifti
from .member import probe_worker, run_member
from .spec import SPEC_FILE, TISSUE_FILE, EnsembleError, EnsembleSpec, Member, recorded_identity
from .summary import MemberRow, write_tables

__all__ = ["run_ensemble", "Progress", "EnsembleOutcome", "member_is_finished"]

#: least time between two rewrites of the tables while members finish (s)
TABLES_INTERVAL_S = 5.0
STOPPED_MESSAGE = "the ensemble was stopped; rerun it to resume from this checkpoint"
#: how long a stopped ensemble waits for its running tasks to notice (s)
STOP_WAIT_S = 15.0


@dataclass(frozen=True)
class Progress:
    """Where the ensemble stands (for a terminal line or a GUI)."""

    members: int
    finished: int
    running: int
    failed: int
    stopped: int
    queued: int
    steps_done: int
    steps_total: int
    steps_per_second: float  # aggregate over the running members


@dataclass
class EnsembleOutcome:
    """What a run of :func:`run_ensemble` did."""

    out: Path
    rows: list[MemberRow]
    skipped: list[str] = field(default_factory=list)  # finished before this run
    notes: list[str] = field(default_factory=list)
    seconds: float = 0.0

    @property
    def finished(self) -> int:
        return sum(r.finished for r in self.rows)

    @property
    def failed(self) -> list[MemberRow]:
        return [r for r in self.rows if r.state == "failed"]

    @property
    def complete(self) -> bool:
        return all(r.finished for r in self.rows)


def member_is_finished(rd: RunDirectory) -> bool:
    """True when the member's anneal ran to its end and its tree and cost are written."""
    st = rd.status()
    return (
        st.get("state") == "finished"
        and int(st.get("step", -1)) >= rd.params.steps
        and (rd.path / "tree.csv").exists()
        and (rd.path / "cost.json").exists()
    )


class _Board:
    """Per-member state, fed by worker events and completed futures."""

    def __init__(self, members: list[Member]):
        self.state: dict[str, str] = {}
        self.step: dict[str, int] = {}
        self.steps: dict[str, int] = {}
        self.rate: dict[str, float] = {}
        self.starts: dict[str, int] = {}
        for m in members:
            self.state[m.name] = "failed" if m.params is None else "queued"
            self.step[m.name] = 0
            self.steps[m.name] = 0 if m.params is None else m.params.steps
            self.rate[m.name] = 0.0

    def snapshot(self) -> Progress:
        st = list(self.state.values())
        return Progress(
            members=len(st),
            finished=st.count("finished"),
            running=st.count("running"),
            failed=st.count("failed"),
            stopped=st.count("stopped"),
            queued=st.count("queued"),
            steps_done=sum(self.step.values()),
            steps_total=sum(self.steps.values()),
            steps_per_second=sum(self.rate[k] for k, s in self.state.items() if s == "running"),
        )


def _prepare(
    spec: EnsembleSpec, out: Path, owner: LockOwner, notes: list[str], locks: list
) -> dict[str, RunDirectory]:
    """Check or write the specification; create and lock every member's run directory.

    Every lock taken is appended to ``locks`` at once, so that the caller releases them even
    when a later one cannot be had."""
    top = DirectoryLock(out, owner)
    notes += top.acquire()
    locks.append(top)
    spec_path = out / SPEC_FILE
    if spec_path.exists():
        diff = spec.differences(recorded_identity(spec_path))
        if diff:
            raise EnsembleError(
                f"{out} holds a different ensemble ({'; '.join(diff[:4])}); choose another "
                "--out folder, or rerun with the same specification to resume it"
            )
    else:
        save_labels_nifti(spec.tissue, out / TISSUE_FILE)
        atomic_write_text(spec_path, spec.to_toml())
    rds: dict[str, RunDirectory] = {}
    for m in spec.members():
        if m.params is None:
            notes.append(f"{m.name}: not run: {m.problem}")
            continue
        path = out / m.relpath
        lock = DirectoryLock(path, owner)
        notes += lock.acquire()
        locks.append(lock)
        try:
            rds[m.name] = RunDirectory.create(
                path, spec.tissue, None, m.params, m.seed, inlets=spec.inlets
            )
        except RunDirError as e:
            raise EnsembleError(f"member {m.name}: {e}") from e
    return rds


def _check_workers(client, out: Path, token: str, notes: list[str]):
    if not client.scheduler_info().get("workers"):
        notes.append("no Dask workers yet; waiting for workers to connect")
    fut = client.submit(probe_worker, str(out), pure=False, key=f"savo-probe-{token}")
    try:
        info = fut.result()
    except Exception as e:
        raise EnsembleError(
            f"the Dask workers cannot run SAVO ({type(e).__name__}: {e}); install SAVO Studio "
            "in the workers' Python environment"
        ) from e
    if not info["sees_out"]:
        raise EnsembleError(
            f"the Dask worker on host {info['host']} does not see {out}: put the ensemble "
            "folder on a file system shared with every worker, at the same path"
        )
    from .. import __version__

    if info["version"] != __version__:
        notes.append(
            f"workers run SAVO {info['version']}, this command {__version__}: results "
            "may differ from a run with one version"
        )


def run_ensemble(
    spec: EnsembleSpec,
    out,
    client,
    *,
    chunk_steps: int | None = None,
    max_member_steps: int | None = None,
    on_progress=None,
    on_note=None,
    poll_s: float = 0.25,
) -> EnsembleOutcome:
    """Run (or resume) the ensemble ``spec`` in folder ``out`` on a Dask ``client``.

    Parameters
    ----------
    spec : EnsembleSpec
    out : path-like
        The ensemble folder (created if needed; must be visible to every worker).
    client : distributed.Client
    chunk_steps : int, optional
        Steps per progress row of each member (default: the run directory's default).
    max_member_steps : int, optional
        Stop each member after this many steps of this run (interruption drills, tests); the
        members are then left ``stopped`` at a checkpoint and a rerun continues them.
    on_progress : callable(Progress), optional
        Called about every ``poll_s`` seconds.
    on_note : callable(str), optional
        Called with each notice (a member failed or was restarted, a stale lock removed).

    Returns
    -------
    EnsembleOutcome

    Raises
    ------
    EnsembleError, LockHeld
        When the folder holds another ensemble, is locked by a live process, or the workers
        cannot run the members.
    """
    t_start = time.perf_counter()
    out = Path(out).resolve()
    notes: list[str] = []
    emitted = [0]

    def note(msg: str):
        notes.append(msg)

    def flush_notes():
        if on_note is not None:
            for n in notes[emitted[0] :]:
                on_note(n)
        emitted[0] = len(notes)

    owner = LockOwner.current(f"savo ensemble {out}")
    token = owner.token
    topic = f"savo-ensemble-{token}"
    members = spec.members()
    board = _Board(members)
    locks: list[DirectoryLock] = []
    futures: dict = {}
    skipped: list[str] = []
    events: queue.SimpleQueue = queue.SimpleQueue()
    subscribed = False
    rds: dict[str, RunDirectory] = {}
    try:
        out.mkdir(parents=True, exist_ok=True)
        rds = _prepare(spec, out, owner, notes, locks)
        to_run = []
        for m in members:
            rd = rds.get(m.name)
            if rd is None:
                continue
            if member_is_finished(rd):
                skipped.append(m.name)
                board.state[m.name] = "finished"
                board.step[m.name] = m.params.steps
            else:
                board.step[m.name] = int(rd.status().get("step", 0))
                to_run.append(m)
        write_tables(spec, out)
        flush_notes()
        if to_run:
            _check_workers(client, out, token, notes)
            flush_notes()
            client.subscribe_topic(topic, events.put)
            subscribed = True
            for i, m in enumerate(to_run):
                fut = client.submit(
                    run_member,
                    str(out / m.relpath),
                    m.name,
                    token,
                    topic=topic,
                    chunk_steps=chunk_steps,
                    max_steps=max_member_steps,
                    key=f"savo-member-{m.name}-{token}",
                    pure=False,
                    priority=len(to_run) - i,
                )
                futures[fut] = m
        pending = set(futures)
        last_tables = time.monotonic()
        while pending:
            _drain(events, board, note)
            for fut in [f for f in pending if f.done()]:
                pending.discard(fut)
                _collect(fut, futures[fut], rds, board, note)
            _drain(events, board, note)
            flush_notes()
            if on_progress is not None:
                on_progress(board.snapshot())
            if pending and time.monotonic() - last_tables > TABLES_INTERVAL_S:
                write_tables(spec, out)
                last_tables = time.monotonic()
            if pending:
                time.sleep(poll_s)
        rows = write_tables(spec, out)
        for r in rows:  # the files have the last word (a member may fail in its files only)
            if r.member.name in board.state and r.finished:
                board.state[r.member.name] = "finished"
        if on_progress is not None:
            on_progress(board.snapshot())
        flush_notes()
        return EnsembleOutcome(out, rows, skipped, notes, time.perf_counter() - t_start)
    finally:
        aborted = [f for f in futures if not f.done()]
        if aborted:  # stopped early (Ctrl-C, an error): stop the tasks, say so in the files
            with contextlib.suppress(Exception):
                client.cancel(aborted)
            for lock in locks[1:]:  # tasks stop at their next chunk, writing nothing more
                with contextlib.suppress(OSError):
                    lock.release()
            running = {
                futures[f].name for f in aborted if board.state[futures[f].name] == "running"
            }
            _wait_for_ends(events, running, STOP_WAIT_S)
            for f in aborted:
                rd = rds.get(futures[f].name)
                st = rd.status() if rd is not None else {}
                if st.get("state") in ("running", "interrupted", "created"):
                    with contextlib.suppress(OSError):
                        rd.write_status("stopped", int(st.get("step", 0)), STOPPED_MESSAGE)
        if subscribed:
            with contextlib.suppress(Exception):
                client.unsubscribe_topic(topic)
        for lock in reversed(locks):
            with contextlib.suppress(OSError):
                lock.release()


def _wait_for_ends(
    events: queue.SimpleQueue, names: set[str], timeout_s: float, grace_s: float = 0.5
):
    """Wait until each task of ``names`` (and any that reports its start meanwhile, its
    event having been on its way) has reported its end, or ``timeout_s`` passed."""
    left = set(names)
    ended: set[str] = set()
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s and (left or time.monotonic() - t0 < grace_s):
        try:
            ev = events.get(timeout=0.05)
        except queue.Empty:
            continue
        msg = ev[1] if isinstance(ev, tuple) and len(ev) == 2 else ev
        if not isinstance(msg, dict):
            continue
        name = msg.get("name")
        if msg.get("kind") == "end":
            ended.add(name)
            left.discard(name)
        elif msg.get("kind") in ("start", "progress") and name not in ended:
            left.add(name)


def _drain(events: queue.SimpleQueue, board: _Board, note):
    while True:
        try:
            ev = events.get_nowait()
        except queue.Empty:
            return
        msg = ev[1] if isinstance(ev, tuple) and len(ev) == 2 else ev
        if not isinstance(msg, dict) or msg.get("name") not in board.state:
            continue
        name = msg["name"]
        kind = msg.get("kind")
        if board.state[name] in ("finished", "failed"):
            continue
        if kind == "start":
            n = board.starts.get(name, 0) + 1
            board.starts[name] = n
            if n > 1:
                note(
                    f"{name}: restarted from step {msg.get('step', 0)} on "
                    f"{msg.get('host', '?')} (attempt {n}; the previous worker stopped)"
                )
            board.state[name] = "running"
            board.step[name] = int(msg.get("step", 0))
        elif kind == "progress":
            board.state[name] = "running"
            board.step[name] = int(msg.get("step", board.step[name]))
            board.rate[name] = float(msg.get("rate", 0.0))
        elif kind == "end":
            board.rate[name] = 0.0


def _collect(fut, m: Member, rds: dict, board: _Board, note):
    """Book a completed member task (its result, or the reason it has none)."""
    from distributed import KilledWorker

    rd = rds[m.name]
    board.rate[m.name] = 0.0
    try:
        res = fut.result()
    except KilledWorker as e:
        res = {
            "state": "failed",
            "message": "the workers running it died repeatedly (killed, or out of memory?); "
            f"its last checkpoint is kept, rerun to retry ({e})",
        }
    except Exception as e:
        res = {"state": "failed", "message": f"{type(e).__name__}: {e}"}
    state = res.get("state", "failed")
    if state == "failed":
        msg = res.get("message", "")
        st = rd.status()
        if st.get("state") != "failed":
            with contextlib.suppress(OSError):
                rd.write_status("failed", int(st.get("step", 0)), msg)
        note(f"{m.name}: failed: {msg}")
        board.state[m.name] = "failed"
    elif state == "finished":
        board.state[m.name] = "finished"
        board.step[m.name] = m.params.steps
    else:  # stopped (a drill's step budget) or abandoned (lock taken over)
        board.state[m.name] = "stopped"
        board.step[m.name] = int(res.get("step", board.step[m.name]))
        if state == "abandoned":
            note(f"{m.name}: {res.get('message', 'abandoned')}")
