"""Session files: the whole state of the window as JSON (no Qt here).

A session names its inputs (it does not embed volumes): the tissue source (``{"kind":
"demo"}`` or a kind and its file paths), the angiogram path, the root (world mm), every
parameter, the seed, the run directory and the view state. Paths are stored as given and,
when relative, resolved against the session file's folder on reading, so a session saved
next to its data can be moved with it.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

from savo_gui.core.atomic import atomic_write_text
from savo_gui.core.params import ParamError, Params

__all__ = ["Session", "SessionError", "save_session", "load_session", "SESSION_SUFFIX"]

SESSION_SUFFIX = ".savo.json"
FORMAT = "savo-session"
VERSION = 1


class SessionError(ValueError):
    """A session file cannot be read; the message names the file and the problem."""


@dataclass
class Session:
    tissue: dict | None = None  # {"kind": "demo"} or {"kind": ..., "paths": [...]}
    angiogram: str | None = None
    root_mm: list[float] | None = None
    params: dict = field(default_factory=dict)
    seed: int = 0
    run_dir: str | None = None
    runs_folder: str | None = None
    view: dict = field(default_factory=dict)

    def params_object(self) -> Params:
        return Params.from_dict(self.params)


def _resolve(p: str | None, base: Path) -> str | None:
    if p is None:
        return None
    q = Path(p).expanduser()
    return str(q if q.is_absolute() else (base / q))


def save_session(path, session: Session) -> Path:
    """Write ``session`` to ``path`` atomically (temporary file + rename)."""
    path = Path(path)
    doc = {"format": FORMAT, "version": VERSION, **asdict(session)}
    text = json.dumps(doc, indent=2, allow_nan=False)
    return atomic_write_text(path, text + "\n")


def load_session(path) -> Session:
    """Read a session file; every problem raises :class:`SessionError` naming the file."""
    path = Path(path)
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError as e:
        raise SessionError(f"{path}: no such session file") from e
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise SessionError(f"{path}: not a SAVO session (not valid JSON: {e})") from e
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise SessionError(f'{path}: not a SAVO session file (no "format": "{FORMAT}")')
    if int(doc.get("version", 0)) > VERSION:
        raise SessionError(
            f"{path}: session version {doc.get('version')} is newer than this program "
            f"understands ({VERSION}); update SAVO Studio"
        )
    known = set(Session.__dataclass_fields__)
    s = Session(**{k: v for k, v in doc.items() if k in known})
    base = path.parent
    if s.tissue is not None:
        if not isinstance(s.tissue, dict) or "kind" not in s.tissue:
            raise SessionError(f'{path}: "tissue" must say its kind, e.g. {{"kind": "demo"}}')
        s.tissue = dict(s.tissue)
        if "paths" in s.tissue:
            s.tissue["paths"] = [_resolve(p, base) for p in s.tissue["paths"]]
    s.angiogram = _resolve(s.angiogram, base)
    s.run_dir = _resolve(s.run_dir, base)
    if s.root_mm is not None:
        try:
            s.root_mm = [float(v) for v in s.root_mm]
        except (TypeError, ValueError):
            s.root_mm = None
        if s.root_mm is None or len(s.root_mm) != 3:
            raise SessionError(f'{path}: "root_mm" must be three numbers (world mm)')
    try:
        s.params_object()
    except ParamError as e:
        raise SessionError(f"{path}: {e}") from e
    return s
