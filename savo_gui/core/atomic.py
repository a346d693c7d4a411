"""The one atomic file write of SAVO Studio: temporary file, fsync, rename.

Every file that is replaced while other programs may read it (checkpoints, tree.csv,
cost.json, status.json, ensemble summaries, GUI sessions) goes through :func:`atomic_write`,
so a reader sees the old file or the new one, never half of one, and a crash or a full disk
mid-write leaves the old file in place.

The new file gets the mode an ordinary ``open(path, "w")`` would give it (0666 minus the
process's umask), not the 0600 of :func:`tempfile.mkstemp`.

>>> atomic_write(run / "cost.json", json.dumps(cost).encode())
>>> atomic_write(run / "checkpoint.npz", blob, keep_previous=run / "checkpoint.prev.npz")
"""

from __future__ import annotations

import os
import secrets
import tempfile
from contextlib import contextmanager
from pathlib import Path

__all__ = ["atomic_write", "atomic_write_text", "atomic_path", "atomic_open", "current_umask"]


def current_umask() -> int:
    """The process's umask, read without changing it where Linux allows (/proc)."""
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    old = os.umask(0o022)  # elsewhere: set and restore (not thread-safe, but brief)
    os.umask(old)
    return old


def atomic_write(path, data: bytes, *, keep_previous=None) -> Path:
    """Replace ``path`` with ``data`` atomically.

    Parameters
    ----------
    path : path-like
        The file to write (its folder is created if missing).
    data : bytes
        The whole new content.
    keep_previous : path-like, optional
        If given and ``path`` exists, the old file is renamed to this name just before the
        new one takes its place (checkpoints keep their predecessor this way).

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    OSError
        From the file system (a full disk: ``errno.ENOSPC``); the old file is untouched and
        no temporary file is left behind.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    try:
        os.fchmod(fd, 0o666 & ~current_umask())
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        if keep_previous is not None and path.exists():
            os.replace(path, keep_previous)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def atomic_write_text(path, text: str) -> Path:
    """:func:`atomic_write` of UTF-8 text."""
    return atomic_write(path, text.encode("utf-8"))


@contextmanager
def atomic_path(path):
    """A temporary path beside ``path`` to write to (by a library that wants a file name:
    nibabel, matplotlib); on leaving the block it is fsynced, given the umask's mode and
    renamed to ``path``. On an error nothing is renamed and the temporary file is removed.

    The temporary name keeps ``path``'s suffixes (``.nii.gz``, ``.png``), so a writer that
    picks the format from the name picks the right one.

    >>> with atomic_path(out / "territories.nii.gz") as tmp:
    ...     nib.save(img, tmp)
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    suffix = "".join(path.suffixes)
    base = path.name[: len(path.name) - len(suffix)] if suffix else path.name
    tmp = path.with_name(f".{base}.{secrets.token_hex(4)}.tmp{suffix}")
    try:
        yield tmp
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fchmod(fd, 0o666 & ~current_umask())
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


@contextmanager
def atomic_open(path, *, newline: str | None = None):
    """A text file to write (UTF-8) that replaces ``path`` atomically when the block ends.

    >>> with atomic_open(out / "orders.csv", newline="") as fh:
    ...     csv.writer(fh).writerows(rows)
    """
    with atomic_path(path) as tmp, open(tmp, "w", encoding="utf-8", newline=newline) as fh:
        yield fh
