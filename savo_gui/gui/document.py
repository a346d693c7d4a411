"""The open document: tissue, angiogram, root, parameters and run directory, with signals.

Views observe a :class:`Document` and change it only through its methods (root changes go
through the undo stack as :class:`SetRootCommand`, committed parameter edits as
:class:`SetParamsCommand`), as napari's Qt widgets observe its ``ViewerModel``. Nothing here
draws.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PySide6.QtCore import QObject, Signal
from PySide6.QtGui import QUndoCommand, QUndoStack

from savo_gui.core.params import DEFAULT_PRESET, Params, preset
from savo_gui.core.tissue import Tissue
from savo_gui.io.image import Volume

from .root_status import RootStatus, root_status
from .slicing import grid_factor

__all__ = ["Document", "SetRootCommand", "SetParamsCommand"]


class SetRootCommand(QUndoCommand):
    """Move the root from ``old`` to ``new`` (world mm; None means no root)."""

    def __init__(self, doc: Document, old, new, text: str = "Set root"):
        super().__init__(text)
        self._doc = doc
        self._old = None if old is None else np.array(old, dtype=float)
        self._new = None if new is None else np.array(new, dtype=float)
        self._done_once = False

    def redo(self):
        self._doc.set_root(self._new)
        if self._done_once:  # a redo (the first call is the push: the user is there already)
            self._doc.rootRestored.emit()
        self._done_once = True

    def undo(self):
        self._doc.set_root(self._old)
        self._doc.rootRestored.emit()


class SetParamsCommand(QUndoCommand):
    """Change the parameters from ``old`` to ``new`` (one committed edit of the form)."""

    def __init__(self, doc: Document, old: Params, new: Params, text: str):
        super().__init__(text)
        self._doc, self._old, self._new = doc, old, new

    def redo(self):
        self._doc.set_params(self._new)

    def undo(self):
        self._doc.set_params(self._old)


class Document(QObject):
    """Everything a session saves; emits a signal when each part changes."""

    tissueChanged = Signal()
    angiogramChanged = Signal()
    rootChanged = Signal()
    #: the root moved by undo or redo: the slice views go to it (the user is elsewhere)
    rootRestored = Signal()
    paramsChanged = Signal()
    runDirChanged = Signal()

    def __init__(self, parent=None):
        super().__init__(parent)
        self.tissue: Tissue | None = None
        #: how the tissue was opened: {"kind": "demo"} or {"kind": ..., "paths": [...]}
        self.tissue_source: dict | None = None
        #: the angiogram resampled onto the tissue grid (io Volume, tissue.shape) or None
        self.angiogram: Volume | None = None
        self.angiogram_path: str | None = None
        self.root_mm: np.ndarray | None = None
        self.params: Params = preset(DEFAULT_PRESET)
        self.seed: int = 0
        self.run_dir: Path | None = None
        self.undo_stack = QUndoStack(self)
        self._drag_start: np.ndarray | None = None
        self._root_status: RootStatus | None = None  # made when first asked for

    def root_status(self) -> RootStatus:
        """The root's state (:func:`~.root_status.root_status`), made again after every
        change of the root (undo and redo included), the tissue or the angiogram."""
        if self._root_status is None:
            self._root_status = root_status(self.tissue, self.root_mm, self.angiogram)
        return self._root_status

    # --- tissue and angiogram ---
    def set_tissue(self, tissue: Tissue, source: dict, root_mm=None) -> None:
        self.tissue = tissue
        self.tissue_source = dict(source)
        self.angiogram = None
        self.angiogram_path = None
        self.undo_stack.clear()
        self.root_mm = None if root_mm is None else np.array(root_mm, dtype=float)
        self.run_dir = None
        self._root_status = None
        self.tissueChanged.emit()
        self.angiogramChanged.emit()
        self.rootChanged.emit()
        self.runDirChanged.emit()

    def set_angiogram(self, volume: Volume | None, path: str | None) -> None:
        """Show ``volume``, which must lie on the tissue grid or a refinement of it."""
        if volume is not None:
            if self.tissue is None:
                raise ValueError("open a tissue before its angiogram")
            grid_factor(self.tissue, volume)  # raises a readable ValueError
        self.angiogram = volume
        self.angiogram_path = path
        self._root_status = None
        self.angiogramChanged.emit()

    # --- root ---
    def set_root(self, root_mm) -> None:
        """Set the root directly (undo commands and drags use this; users go via push_root)."""
        self.root_mm = None if root_mm is None else np.array(root_mm, dtype=float)
        self._root_status = None
        self.rootChanged.emit()

    def push_root(self, root_mm, text: str = "Set root") -> None:
        """Set the root as one undoable step."""
        self.undo_stack.push(SetRootCommand(self, self.root_mm, root_mm, text))

    def drag_root(self, root_mm) -> None:
        """Move the root live while the user drags it; :meth:`drop_root` makes it one step."""
        if self._drag_start is None:
            self._drag_start = None if self.root_mm is None else self.root_mm.copy()
        self.set_root(root_mm)

    def drop_root(self, root_mm) -> None:
        start = self._drag_start if self._drag_start is not None else self.root_mm
        self._drag_start = None
        self.undo_stack.push(SetRootCommand(self, start, root_mm, "Move root"))

    # --- parameters and run ---
    def set_params(self, params: Params) -> None:
        self.params = params
        self.paramsChanged.emit()

    def push_params(self, old: Params, new: Params, text: str = "Change parameters") -> None:
        """Record the edit from ``old`` to ``new`` as one undoable step (and apply ``new``)."""
        self.undo_stack.push(SetParamsCommand(self, old, new, text))

    def set_run_dir(self, path) -> None:
        self.run_dir = None if path is None else Path(path)
        self.runDirChanged.emit()
