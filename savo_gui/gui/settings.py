"""What the application remembers between sessions (QSettings): recent files and runs, last
folder, the last run, the window's geometry and the layout of its docks."""

from __future__ import annotations

import json
from pathlib import Path

from PySide6.QtCore import QByteArray, QSettings

__all__ = ["AppSettings", "MAX_RECENT", "WINDOW_STATE_VERSION"]

MAX_RECENT = 10
#: the version of the dock layout saved (``QMainWindow.saveState``): bump it when the docks
#: change, and a layout saved by an older version is ignored instead of misapplied
WINDOW_STATE_VERSION = 1


class AppSettings:
    """Typed access to the application's QSettings.

    Parameters
    ----------
    settings : QSettings, optional
        Defaults to ``QSettings("SAVO", "SAVO Studio")``; tests pass one backed by a file
        in a temporary folder.
    """

    def __init__(self, settings: QSettings | None = None):
        self.q = settings if settings is not None else QSettings("SAVO", "SAVO Studio")

    # --- recent files ---
    def recent(self) -> list[dict]:
        """Recently opened inputs, newest first: ``{"kind": ..., "paths": [...]}``.

        Kinds: "labels", "probabilities", "t1", "auto" (tissue), "angiogram", "session",
        "run".
        """
        v = self.q.value("recent", [])
        if isinstance(v, str):
            v = [v]
        out = []
        for item in v or []:
            try:
                d = json.loads(item)
                if isinstance(d, dict) and "kind" in d and isinstance(d.get("paths"), list):
                    out.append({"kind": str(d["kind"]), "paths": [str(p) for p in d["paths"]]})
            except (TypeError, ValueError):
                continue
        return out

    def add_recent(self, kind: str, paths, remember_folder: bool = True) -> None:
        """Put ``paths`` first in the recent list; with ``remember_folder``, file dialogs
        start in its folder from now on (not for a run the window just started)."""
        entry = {"kind": kind, "paths": [str(Path(p)) for p in paths]}
        items = [e for e in self.recent() if e != entry]
        self.q.setValue("recent", [json.dumps(e) for e in [entry, *items][:MAX_RECENT]])
        first = Path(entry["paths"][0]) if entry["paths"] else None
        if first is not None and remember_folder:
            self.set_last_folder(first if first.is_dir() else first.parent)

    def recent_runs(self) -> list[str]:
        """The run directories in the recent list, newest first."""
        return [e["paths"][0] for e in self.recent() if e["kind"] == "run" and e["paths"]]

    # --- the last run, and the offer to resume it ---
    def last_run(self) -> str:
        """The run directory the window last started or opened ("" if none)."""
        return str(self.q.value("last_run", "") or "")

    def set_last_run(self, path) -> None:
        self.q.setValue("last_run", str(path))

    def last_rate(self) -> tuple[float, int] | None:
        """(steps/s, terminals) of the last run that ran here, for the estimate of the next
        run's duration (None before the first run)."""
        rate, n = self.q.value("last_rate", None), self.q.value("last_rate_n_end", None)
        try:
            return (float(rate), int(n)) if rate is not None and n is not None else None
        except (TypeError, ValueError):
            return None

    def set_last_rate(self, steps_per_second: float, n_end: int) -> None:
        self.q.setValue("last_rate", float(steps_per_second))
        self.q.setValue("last_rate_n_end", int(n_end))

    def declined_offer(self) -> str:
        """The offer to resume a run the user declined (``runs.offer_key``), not made again."""
        return str(self.q.value("declined_resume_offer", "") or "")

    def set_declined_offer(self, key: str) -> None:
        self.q.setValue("declined_resume_offer", key)

    def clear_recent(self) -> None:
        self.q.setValue("recent", [])

    # --- folders ---
    def last_folder(self) -> str:
        return str(self.q.value("last_folder", str(Path.home())))

    def set_last_folder(self, folder) -> None:
        self.q.setValue("last_folder", str(folder))

    def last_export_folder(self) -> str:
        """Where the last export went (else the last folder used)."""
        return str(self.q.value("last_export_folder", self.last_folder()))

    def set_last_export_folder(self, folder) -> None:
        self.q.setValue("last_export_folder", str(folder))

    def runs_folder(self) -> str:
        return str(self.q.value("runs_folder", str(Path.home() / "savo-runs")))

    def set_runs_folder(self, folder) -> None:
        self.q.setValue("runs_folder", str(folder))

    # --- the window ---
    def save_window(self, window) -> None:
        """Remember ``window``'s geometry (size, position, maximised) and its docks' layout
        (``QMainWindow.saveGeometry`` / ``saveState``)."""
        self.q.setValue("window/geometry", window.saveGeometry())
        self.q.setValue("window/state", window.saveState(WINDOW_STATE_VERSION))

    def restore_window(self, window) -> bool:
        """Give ``window`` the geometry and dock layout it had when it last closed; False when
        none was saved (the window keeps its default size). Qt moves a geometry saved on a
        larger or a missing screen back onto the screen."""
        geometry, state = self.q.value("window/geometry"), self.q.value("window/state")
        restored = False
        if isinstance(geometry, QByteArray) and not geometry.isEmpty():
            restored = bool(window.restoreGeometry(geometry))
        if isinstance(state, QByteArray) and not state.isEmpty():
            window.restoreState(state, WINDOW_STATE_VERSION)
        return restored

    def sync(self) -> None:
        self.q.sync()
