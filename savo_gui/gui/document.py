"""The open document: tissue, angiogram, inlets, parameters and run directory, with signals.

Views observe a :class:`Document` and change it only through its methods (inlet changes go
through the undo stack as :class:`SetInletsCommand`, committed parameter edits as
:class:`SetParamsCommand`), as napari's Qt widgets observe its ``ViewerModel``. Nothing here
draws.

The inlets are a tuple of :class:`~savo_gui.model.forest.Inlet` (one tree each), one of them
selected: clicks move the selected inlet, the line under the slice views is about it. A
document with one inlet named :data:`~savo_gui.model.forest.ROOT_NAME` is the paper's single
root, and ``root_mm`` / :meth:`Document.push_root` (the selected inlet's position; the first
click on a document without inlets makes that one) keep working for it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PySide6.QtCore import QObject, Signal
from PySide6.QtGui import QUndoCommand, QUndoStack

from savo_gui.core.params import DEFAULT_PRESET, Params, preset
from savo_gui.core.tissue import Tissue
from savo_gui.io.image import Volume
from savo_gui.model.forest import ROOT_NAME, Inlet

from .root_status import RootStatus, inlet_words, root_status, start_refusal
from .slicing import grid_factor

__all__ = ["Document", "SetInletsCommand", "SetParamsCommand", "new_inlet_name"]


def new_inlet_name(taken) -> str:
    """A name for a new inlet none of ``taken`` has: "root" for the first, then "inlet 2",
    "inlet 3"... (the user renames it ICA-L, BA... in the inlet table)."""
    taken = set(taken)
    if not taken:
        return ROOT_NAME
    k = len(taken) + 1
    while f"inlet {k}" in taken:
        k += 1
    return f"inlet {k}"


def inlet_called(name: str) -> str:
    """``inlet BA``, but ``inlet 4`` (not ``inlet inlet 4``) for the automatic names."""
    return name if name.lower().startswith("inlet") else f"inlet {name}"


class SetInletsCommand(QUndoCommand):
    """Change the inlets from ``old`` to ``new`` (tuples of Inlet), the selection with them:
    one add, move, rename, flow edit or delete."""

    def __init__(self, doc: Document, old, new, old_selected, new_selected, text: str):
        super().__init__(text)
        self._doc = doc
        self._old, self._new = tuple(old), tuple(new)
        self._old_sel, self._new_sel = old_selected, new_selected
        self._done_once = False

    def redo(self):
        self._doc.set_inlets(self._new, self._new_sel)
        if self._done_once:  # a redo (the first call is the push: the user is there already)
            self._doc.inletsRestored.emit()
        self._done_once = True

    def undo(self):
        self._doc.set_inlets(self._old, self._old_sel)
        self._doc.inletsRestored.emit()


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
    #: an inlet was added, moved, renamed, re-flowed or deleted (or the selection changed)
    inletsChanged = Signal()
    #: undo or redo changed the inlets: the slice views go to the selected one (the user is
    #: elsewhere)
    inletsRestored = Signal()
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
        self.inlets: tuple[Inlet, ...] = ()
        #: the index of the selected inlet (None only without inlets)
        self.selected: int | None = None
        self.params: Params = preset(DEFAULT_PRESET)
        self.seed: int = 0
        self.run_dir: Path | None = None
        self.undo_stack = QUndoStack(self)
        self._drag_start: tuple | None = None  # (inlets, selected) as a drag began
        self._root_status: RootStatus | None = None  # made when first asked for

    # --- the selected inlet, as the single root of before ---
    @property
    def selected_inlet(self) -> Inlet | None:
        return None if self.selected is None else self.inlets[self.selected]

    @property
    def root_mm(self) -> np.ndarray | None:
        """The selected inlet's position (world mm), None without inlets."""
        i = self.selected_inlet
        return None if i is None else np.array(i.xyz_mm, dtype=float)

    def root_status(self) -> RootStatus:
        """The selected inlet's state (:func:`~.root_status.root_status`), made again after
        every change of the inlets (undo and redo included), the tissue or the angiogram."""
        if self._root_status is None:
            i = self.selected_inlet
            self._root_status = root_status(
                self.tissue,
                None if i is None else i.xyz_mm,
                self.angiogram,
                ROOT_NAME if i is None else i.name,
            )
        return self._root_status

    def start_refusal(self) -> str:
        """Why Start cannot use the inlets, naming the inlet ("" when it can)."""
        return start_refusal(self.tissue, self.inlets)

    # --- tissue and angiogram ---
    def set_tissue(self, tissue: Tissue, source: dict, root_mm=None, inlets=None) -> None:
        """Open ``tissue``; its inlets are ``inlets`` (a sequence of Inlet), or one named
        "root" at ``root_mm``, or none."""
        self.tissue = tissue
        self.tissue_source = dict(source)
        self.angiogram = None
        self.angiogram_path = None
        self.undo_stack.clear()
        if inlets is None:
            inlets = () if root_mm is None else (Inlet(ROOT_NAME, root_mm),)
        self.inlets = tuple(inlets)
        self.selected = 0 if self.inlets else None
        self.run_dir = None
        self._root_status = None
        self.tissueChanged.emit()
        self.angiogramChanged.emit()
        self.inletsChanged.emit()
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

    # --- inlets ---
    def set_inlets(self, inlets, selected: int | None = None) -> None:
        """Set the inlets directly (undo commands and drags use this; users go through the
        undoable methods below). ``selected`` is clamped to the inlets."""
        self.inlets = tuple(inlets)
        self.selected = self._clamp(self.selected if selected is None else selected)
        self._root_status = None
        self.inletsChanged.emit()

    def _clamp(self, k) -> int | None:
        if not self.inlets:
            return None
        return int(min(max(0 if k is None else k, 0), len(self.inlets) - 1))

    def select(self, k: int) -> None:
        """Select inlet ``k`` (not an undo step: nothing of the run changes)."""
        k = self._clamp(k)
        if k != self.selected:
            self.selected = k
            self._root_status = None
            self.inletsChanged.emit()

    def push_inlets(self, inlets, selected: int | None, text: str) -> None:
        """Change the inlets (and the selection) as one undoable step."""
        self.undo_stack.push(
            SetInletsCommand(self, self.inlets, inlets, self.selected, selected, text)
        )

    def _replaced(self, k: int, inlet: Inlet) -> tuple[Inlet, ...]:
        return self.inlets[:k] + (inlet,) + self.inlets[k + 1 :]

    def add_inlet(self, xyz_mm, name: str | None = None) -> None:
        """Add an inlet at ``xyz_mm`` (named :func:`new_inlet_name` unless given), selected."""
        name = name or new_inlet_name(i.name for i in self.inlets)
        self.push_inlets(
            self.inlets + (Inlet(name, xyz_mm),), len(self.inlets), f"Add {inlet_called(name)}"
        )

    def move_inlet(self, k: int, xyz_mm) -> None:
        inlet = self.inlets[k]
        self.push_inlets(self._replaced(k, inlet.moved(xyz_mm)), k, self._move_text(inlet))

    @staticmethod
    def _move_text(inlet: Inlet) -> str:
        it = inlet_words(inlet.name)[1]
        return "Move root" if it == "the root" else f"Move {it}"

    def rename_inlet(self, k: int, name: str) -> None:
        """Rename inlet ``k``; InletError (its message for the user) for a name a file cannot
        keep. Two inlets may share a name for a while (a swap of two names takes two steps);
        Start refuses that until one is renamed."""
        inlet = self.inlets[k]
        new = inlet.renamed(name)  # raises InletError
        if new.name != inlet.name:
            text = f"Rename {inlet_called(inlet.name)} to {new.name}"
            self.push_inlets(self._replaced(k, new), k, text)

    def set_inlet_flow(self, k: int, flow_mode: str, flow_ml_per_min=None) -> None:
        """Inlet ``k``'s flow: "free", or "prescribed" at ``flow_ml_per_min`` (InletError for
        a prescribed flow that is not a positive number)."""
        inlet = self.inlets[k]
        new = Inlet(inlet.name, inlet.xyz_mm, flow_mode, flow_ml_per_min)
        if new != inlet:
            what = "free flow" if flow_mode == "free" else f"{new.flow_ml_per_min:g} ml/min"
            self.push_inlets(self._replaced(k, new), k, f"Inlet {inlet.name}: {what}")

    def delete_inlet(self, k: int) -> None:
        name = self.inlets[k].name
        rest = self.inlets[:k] + self.inlets[k + 1 :]
        selected = min(k, len(rest) - 1) if rest else None
        self.push_inlets(rest, selected, f"Delete {inlet_called(name)}")

    # --- the selected inlet (the root, for one inlet) ---
    def push_root(self, root_mm, text: str | None = None) -> None:
        """Move the selected inlet to ``root_mm`` as one undoable step (without inlets: make
        the first, named "root")."""
        if self.selected is None:
            self.push_inlets((Inlet(ROOT_NAME, root_mm),), 0, text or "Set root")
        else:
            inlet = self.inlets[self.selected]
            self.push_inlets(
                self._replaced(self.selected, inlet.moved(root_mm)),
                self.selected,
                text or self._move_text(inlet),
            )

    def drag_inlet(self, k: int, xyz_mm) -> None:
        """Move inlet ``k`` live while the user drags it; :meth:`drop_inlet` makes it one
        step."""
        if self._drag_start is None:
            self._drag_start = (self.inlets, self.selected)
        self.set_inlets(self._replaced(k, self.inlets[k].moved(xyz_mm)), k)

    def drop_inlet(self, k: int, xyz_mm) -> None:
        start = self._drag_start[0] if self._drag_start is not None else self.inlets
        self._drag_start = None
        new = self._replaced(k, self.inlets[k].moved(xyz_mm))
        # undone, the dragged inlet is selected where it was (the slice views go to it)
        self.undo_stack.push(
            SetInletsCommand(self, start, new, k, k, self._move_text(self.inlets[k]))
        )

    def drag_root(self, root_mm) -> None:
        self.drag_inlet(self.selected, root_mm)

    def drop_root(self, root_mm) -> None:
        self.drop_inlet(self.selected, root_mm)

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
