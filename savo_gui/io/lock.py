"""A lock file that says who writes a directory, so two ensembles never write it at once.

The lock is a small JSON file (``savo.lock``) naming its holder: host, pid, the process's
start time, a random token and a description. It is created atomically (written to a private
file, then hard-linked into place, which fails if the lock exists, on local disks and NFS
alike), so a reader never sees half a lock.

A lock left behind by a killed process is *stale*. On the same host that is detected: the pid
no longer exists, or now belongs to another process (its start time differs). A stale lock is
removed under a short-lived guard file, so that of two processes that find the same stale lock
only one removes it. A lock held from another host cannot be checked from here: the message
says so and names the file to delete once that process is known to be gone.

>>> lock = DirectoryLock(path, LockOwner.current("savo ensemble runs/e1"))
>>> notes = lock.acquire()          # raises LockHeld with a clear message
>>> ...
>>> lock.release()
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import errno
import json
import os
import secrets
import socket
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import psutil

__all__ = ["DirectoryLock", "LockOwner", "LockHeld", "read_lock", "LOCK_FILE"]

LOCK_FILE = "savo.lock"
#: a guard file older than this (s) was left by a process killed while removing a stale lock
GUARD_STALE_S = 30.0
#: a lock file that cannot be parsed is trusted for this long (s) (it may be mid-creation on a
#: file system without hard links), then treated as stale
UNREADABLE_GRACE_S = 10.0


class LockHeld(RuntimeError):
    """Another live process (or one on another host) holds the lock; the message says who."""


@dataclass(frozen=True)
class LockOwner:
    """Who holds a lock."""

    host: str
    pid: int
    started: float  # the process's start time (s since the epoch), to detect pid reuse
    token: str
    what: str
    since_utc: str

    @classmethod
    def current(cls, what: str, token: str | None = None) -> LockOwner:
        """An owner record for this process."""
        return cls(
            host=socket.gethostname(),
            pid=os.getpid(),
            started=_start_time(os.getpid()) or 0.0,
            token=token or secrets.token_hex(8),
            what=what,
            since_utc=_dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        )

    def to_json(self) -> str:
        return json.dumps(asdict(self), indent=1) + "\n"

    @classmethod
    def from_json(cls, text: str) -> LockOwner:
        d = json.loads(text)
        return cls(
            host=str(d["host"]),
            pid=int(d["pid"]),
            started=float(d["started"]),
            token=str(d["token"]),
            what=str(d.get("what", "")),
            since_utc=str(d.get("since_utc", "")),
        )

    def alive(self) -> bool | None:
        """True if the process still runs, False if it is gone, None if it cannot be told
        (another host)."""
        if self.host != socket.gethostname():
            return None
        started = _start_time(self.pid)
        if started is None:
            return False
        # the same pid with another start time is another process (the pid was reused)
        return not (self.started and abs(started - self.started) > 1.0)

    def describe(self) -> str:
        who = self.what or "a SAVO process"
        return f"{who} (pid {self.pid} on host {self.host}, since {self.since_utc})"


def _start_time(pid: int) -> float | None:
    try:
        p = psutil.Process(pid)
        if p.status() == psutil.STATUS_ZOMBIE:
            return None
        return p.create_time()
    except (psutil.NoSuchProcess, psutil.AccessDenied, ProcessLookupError):
        return None


def read_lock(directory) -> LockOwner | None:
    """The holder of ``directory``'s lock, or None when it is not locked (or unreadable)."""
    try:
        return LockOwner.from_json((Path(directory) / LOCK_FILE).read_text())
    except (OSError, ValueError, KeyError, TypeError):
        return None


class DirectoryLock:
    """The lock of one directory, held by ``owner`` (see the module notes)."""

    def __init__(self, directory, owner: LockOwner):
        self.directory = Path(directory)
        self.owner = owner
        self.path = self.directory / LOCK_FILE
        self.held = False

    def acquire(self) -> list[str]:
        """Take the lock; returns notes (e.g. a stale lock was removed).

        Raises
        ------
        LockHeld
            When a live process, or one on another host, holds it.
        """
        notes: list[str] = []
        for _ in range(5):
            if self._create():
                self.held = True
                return notes
            holder = read_lock(self.directory)
            if holder is None:
                age = _age(self.path)
                if age is None:  # vanished meanwhile: try again
                    continue
                if age < UNREADABLE_GRACE_S:
                    time.sleep(0.2)
                    continue
                if self._remove_stale(None):
                    notes.append(f"removed an unreadable lock file {self.path}")
                continue
            if holder.token == self.owner.token:
                self.held = True
                return notes
            alive = holder.alive()
            if alive is None:
                raise LockHeld(
                    f"{self.directory} is locked by {holder.describe()}, another machine, so "
                    f"it cannot be checked from here; if that process has stopped, delete "
                    f"{self.path}"
                )
            if alive:
                raise LockHeld(
                    f"{self.directory} is in use by {holder.describe()}; wait for it to "
                    f"finish or stop it (its checkpoints are kept). If that process is gone, "
                    f"delete {self.path}"
                )
            if self._remove_stale(holder):
                notes.append(
                    f"removed a stale lock on {self.directory} left by {holder.describe()}, "
                    "which no longer runs"
                )
        raise LockHeld(f"{self.path}: could not take the lock (it keeps changing hands)")

    def release(self) -> None:
        """Remove the lock if (and only if) it is still ours."""
        if not self.held:
            return
        holder = read_lock(self.directory)
        if holder is not None and holder.token == self.owner.token:
            with contextlib.suppress(FileNotFoundError):
                self.path.unlink()
        self.held = False

    def still_held(self) -> bool:
        """True while the lock file on disk is ours."""
        holder = read_lock(self.directory)
        return holder is not None and holder.token == self.owner.token

    def __enter__(self) -> DirectoryLock:
        self.acquire()
        return self

    def __exit__(self, *exc) -> None:
        self.release()

    # ------------------------------------------------------------------ internals
    def _create(self) -> bool:
        """Create the lock atomically with our record; False if it exists."""
        self.directory.mkdir(parents=True, exist_ok=True)
        tmp = self.directory / f".{LOCK_FILE}.{self.owner.token}.{os.getpid()}.tmp"
        tmp.write_text(self.owner.to_json())
        try:
            os.link(tmp, self.path)
            return True
        except FileExistsError:
            return False
        except OSError as e:  # no hard links here (some network or FUSE file systems)
            if e.errno not in (errno.EPERM, errno.ENOTSUP, errno.EOPNOTSUPP, errno.EXDEV):
                raise
            return self._create_exclusive()
        finally:
            with contextlib.suppress(FileNotFoundError):
                tmp.unlink()

    def _create_exclusive(self) -> bool:
        try:
            fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            return False
        with os.fdopen(fd, "w") as fh:
            fh.write(self.owner.to_json())
            fh.flush()
            os.fsync(fh.fileno())
        return True

    def _remove_stale(self, holder: LockOwner | None) -> bool:
        """Remove the lock if it is still the stale one we judged (under a guard file)."""
        guard = self.directory / f"{LOCK_FILE}.guard"
        try:
            fd = os.open(guard, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            age = _age(guard)
            if age is not None and age > GUARD_STALE_S:
                with contextlib.suppress(FileNotFoundError):
                    guard.unlink()
            else:
                time.sleep(0.1)
            return False
        os.close(fd)
        try:
            now = read_lock(self.directory)
            same = (now is None and holder is None) or (
                now is not None and holder is not None and now.token == holder.token
            )
            if same:
                with contextlib.suppress(FileNotFoundError):
                    self.path.unlink()
                return True
            return False
        finally:
            with contextlib.suppress(FileNotFoundError):
                guard.unlink()


def _age(path: Path) -> float | None:
    try:
        return time.time() - path.stat().st_mtime
    except FileNotFoundError:
        return None
