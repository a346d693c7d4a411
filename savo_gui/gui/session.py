"""Session files: the whole state of the window as JSON (no Qt here).

A session names its inputs (it does not embed volumes): the tissue source (``{"kind":
"demo"}`` or a kind and its file paths), the angiogram path, the inlets (name, world mm, flow
mode and flow, as params.toml's ``[[inlets]]``) and which one is selected, every parameter,
the seed, the run directory and the view state. ``root_mm`` (the selected inlet's position)
is written too, so that a session of one root reads as before; a session written before
inlets (``root_mm`` alone) opens with one inlet named "root" there. Paths are stored as given and,
when relative, resolved against the session file's folder on reading, so a session saved
next to its data can be moved with it.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

from savo_gui.core.atomic import atomic_write_text
from savo_gui.core.params import ParamError, Params
from savo_gui.model.forest import ROOT_NAME, Inlet, InletError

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
    #: Inlet.to_dict() of each inlet; empty in sessions written before inlets
    inlets: list[dict] = field(default_factory=list)
    selected_inlet: int | None = None
    params: dict = field(default_factory=dict)
    seed: int = 0
    run_dir: str | None = None
    runs_folder: str | None = None
    view: dict = field(default_factory=dict)

    def params_object(self) -> Params:
        return Params.from_dict(self.params)

    def inlet_objects(self) -> tuple[Inlet, ...]:
        """The inlets (one named "root" at ``root_mm`` for a session without any)."""
        if self.inlets:
            return tuple(Inlet.from_dict(d) for d in self.inlets)
        return () if self.root_mm is None else (Inlet(ROOT_NAME, self.root_mm),)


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
    if not isinstance(s.inlets, list) or not all(isinstance(d, dict) for d in s.inlets):
        raise SessionError(f'{path}: "inlets" must be a list of inlets (name, xyz_mm, ...)')
    try:
        s.inlet_objects()
    except (InletError, TypeError, ValueError) as e:
        raise SessionError(f"{path}: {e}") from e
    if s.selected_inlet is not None and not isinstance(s.selected_inlet, int):
        s.selected_inlet = None
    try:
        s.params_object()
    except ParamError as e:
        raise SessionError(f"{path}: {e}") from e
    return s
