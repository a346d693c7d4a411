"""Run > What if an inlet is blocked...: ``savo occlude`` from the window, and the territories
before and after side by side.

The new run is ``savo occlude``'s own (:func:`savo_gui.io.occlusion.prepare`: the open run's
best forest without the inlet, or with its flow reduced, as a run directory of its own) and is
annealed by the window's ordinary run loop (live view, plots, Stop, resume); when it finishes,
:func:`savo_gui.io.occlusion.write_shift` compares the two best forests and writes the
territory shift into it, in a worker, and :class:`TerritoryShiftDialog` shows the territories
of both runs on one axial slice, each inlet in its colour, with how much tissue changed inlet.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_qtagg import FigureCanvasQTAgg
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure
from matplotlib.patches import Patch
from PySide6.QtCore import QObject
from PySide6.QtWidgets import (
    QButtonGroup,
    QComboBox,
    QDialog,
    QDialogButtonBox,
    QDoubleSpinBox,
    QFormLayout,
    QLabel,
    QRadioButton,
    QVBoxLayout,
)
from superqt.utils import create_worker

from savo_gui.io.occlusion import SHIFT_FILES, prepare, write_shift
from savo_gui.io.rundir import RunDirectory, open_annealer

from .notifier import USER_ERRORS
from .tree_colours import INLET_RGB

__all__ = ["OcclusionActions", "OccludedRun", "TerritoryShiftDialog", "occluded_path"]


def occluded_path(run_path, name: str, flow_ml_per_min: float | None = None) -> Path:
    """Beside the run: ``<run>-without-<inlet>`` (or ``-<inlet>-at-<F>ml``); ``-2``, ``-3``...
    when taken."""
    run_path = Path(run_path)
    slug = "".join(c if c.isalnum() else "-" for c in name).strip("-") or "inlet"
    tail = f"without-{slug}" if not flow_ml_per_min else f"{slug}-at-{flow_ml_per_min:g}ml"
    base = run_path.with_name(f"{run_path.name}-{tail}")
    out, n = base, 1
    while out.exists():
        n += 1
        out = base.with_name(f"{base.name}-{n}")
    return out


class OccludedRun:
    """Makes the occluded run directory and its annealer (called in the anneal's worker)."""

    def __init__(self, run_path, name: str, out, flow_ml_per_min: float | None = None):
        self.run_path, self.name, self.out = Path(run_path), name, Path(out)
        self.flow = flow_ml_per_min

    def __call__(self):
        rd = prepare(RunDirectory.open(self.run_path), self.name, self.out, self.flow)
        return open_annealer(rd), rd


class OcclusionDialog(QDialog):
    """Which inlet, blocked or with its flow reduced."""

    def __init__(self, names, parent=None):
        super().__init__(parent)
        self.setWindowTitle("What if an inlet is blocked?")
        form = QFormLayout(self)
        self.inlet_box = QComboBox()
        self.inlet_box.addItems(list(names))
        form.addRow("Inlet", self.inlet_box)
        self.blocked = QRadioButton("Blocked (an occlusion)")
        self.reduced = QRadioButton("Flow reduced to (a stenosis)")
        self.blocked.setChecked(True)
        group = QButtonGroup(self)
        group.addButton(self.blocked)
        group.addButton(self.reduced)
        self.flow_spin = QDoubleSpinBox()
        self.flow_spin.setRange(0.1, 10_000.0)
        self.flow_spin.setValue(50.0)
        self.flow_spin.setSuffix(" ml/min")
        form.addRow(self.blocked)
        form.addRow(self.reduced, self.flow_spin)
        form.addRow(
            QLabel(
                "The other inlets' trees take over its tissue as the forest is annealed again, "
                "in a run of its own beside this one."
            )
        )
        buttons = QDialogButtonBox(
            QDialogButtonBox.StandardButton.Ok | QDialogButtonBox.StandardButton.Cancel
        )
        buttons.accepted.connect(self.accept)
        buttons.rejected.connect(self.reject)
        form.addRow(buttons)

    def choice(self) -> tuple[str, float | None]:
        flow = self.flow_spin.value() if self.reduced.isChecked() else None
        return self.inlet_box.currentText(), flow


def _label_volume(shape, ijk, labels) -> np.ndarray:
    vol = np.full(shape, -1, dtype=np.int64)  # -1 outside the tissue
    vol[tuple(np.asarray(ijk).T)] = labels
    return vol


class TerritoryShiftDialog(QDialog):
    """The territories before and after on one axial slice (the one where most tissue changed
    inlet), each inlet in its colour, and the tissue that changed inlet, in ml."""

    def __init__(self, shift, tissue, before_names, title: str, parent=None):
        super().__init__(parent)
        self.setWindowTitle(title)
        self.shift = shift
        col = QVBoxLayout(self)
        # colours by the inlet's place in the run before (the same inlet: the same colour)
        colour_of = {n: INLET_RGB[k % len(INLET_RGB)] / 255.0 for k, n in enumerate(before_names)}
        names = list(before_names)
        index = {n: k for k, n in enumerate(names)}
        before = np.array([index[shift.before_names[i]] for i in shift.before])
        after = np.array([index.get(shift.after_names[i], -1) for i in shift.after])
        vb = _label_volume(tissue.shape, shift.ijk, before)
        va = _label_volume(tissue.shape, shift.ijk, after)
        changed = shift.changed
        k = int(np.bincount(shift.ijk[changed, 2], minlength=tissue.shape[2]).argmax())
        self.slice_index = k
        cmap = ListedColormap([(0, 0, 0)] + [colour_of[n] for n in names])
        self.figure = Figure(figsize=(8, 4.5), layout="constrained")
        self.images = []
        # as the axial slice view: radiological (the subject's right on the left), anterior up
        aff = np.asarray(tissue.affine, dtype=float)
        flip_x, flip_y = aff[0, 0] > 0, aff[1, 1] < 0
        for j, (vol, what) in enumerate(((vb, "before"), (va, "after"))):
            ax = self.figure.add_subplot(1, 2, j + 1)
            img = (vol[:, :, k] + 1).T  # rows: the second voxel axis
            img = img[:, ::-1] if flip_x else img
            img = img[::-1, :] if flip_y else img
            self.images.append(img)
            ax.imshow(img, origin="lower", cmap=cmap, vmin=-0.5, vmax=len(names) + 0.5)
            ax.set_title(f"Territories {what}", fontsize=10)
            ax.set_xticks([])
            ax.set_yticks([])
            for x, y, letter in ((0.02, 0.5, "R"), (0.98, 0.5, "L"), (0.5, 0.98, "A")):
                ax.text(x, y, letter, transform=ax.transAxes, color="#ffe650", ha="center",
                        va="center", fontweight="bold")  # fmt: skip
        self.figure.legend(
            handles=[Patch(color=colour_of[n], label=n) for n in names],
            loc="outside lower center",
            ncol=len(names),
            frameon=False,
        )
        self.canvas = FigureCanvasQTAgg(self.figure)
        col.addWidget(self.canvas, 1)
        ml = float(changed.sum() * shift.voxel_ml)
        total = float(changed.size * shift.voxel_ml)
        lines = [
            f"{ml:.1f} ml of {total:.1f} ml of tissue changed inlet (axial slice {k}); "
            "the files: " + ", ".join(SHIFT_FILES)
        ]
        for r in shift.rows():
            if r["changed"]:
                lines.append(
                    f"{r['inlet_before']} -> {r['inlet_after']}: {r['volume_ml']:.1f} ml, fed "
                    f"from {r['mean_path_after_mm']:.0f} mm of vessel on average "
                    f"(was {r['mean_path_before_mm']:.0f} mm)"
                )
        self.summary = QLabel("\n".join(lines))
        self.summary.setWordWrap(True)
        col.addWidget(self.summary)
        close = QDialogButtonBox(QDialogButtonBox.StandardButton.Close)
        close.rejected.connect(self.reject)
        col.addWidget(close)


class OcclusionActions(QObject):
    """Run > What if an inlet is blocked... for one main window."""

    def __init__(self, window):
        super().__init__(window)
        self.w = window
        self._pending: tuple | None = None  # (run before, run after, inlet names before)
        self.dialog: TerritoryShiftDialog | None = None
        self.shift = None
        self._worker = None

    def available(self) -> str:
        """Why the what-if cannot run now ("" when it can)."""
        w = self.w
        if w.controller.active:
            return "stop the anneal first"
        if w.doc.run_dir is None:
            return "open or run a run of several inlets first"
        if len(w.doc.inlets) < 2:
            return "the run has one inlet: its tissue would have no other to go to"
        return ""

    def ask(self) -> None:
        why = self.available()
        if why:
            self.w.notifier.status(f"What if an inlet is blocked: {why}")
            return
        d = OcclusionDialog([i.name for i in self.w.doc.inlets], self.w)
        if d.exec() == QDialog.DialogCode.Accepted:
            self.start(*d.choice())

    def start(self, name: str, flow_ml_per_min: float | None = None) -> bool:
        """Anneal the open run's forest with inlet ``name`` blocked (or reduced to
        ``flow_ml_per_min``) as a new run beside it."""
        why = self.available()
        if why:
            self.w.notifier.status(f"What if an inlet is blocked: {why}")
            return False
        before = Path(self.w.doc.run_dir)
        out = occluded_path(before, name, flow_ml_per_min)
        self._pending = (before, out, tuple(i.name for i in self.w.doc.inlets))
        what = "blocked" if not flow_ml_per_min else f"at {flow_ml_per_min:g} ml/min"
        self.w.launch(OccludedRun(before, name, out, flow_ml_per_min), f"{name} {what}: {out}")
        return True

    def on_state(self, state: str) -> None:
        """The window's run changed state: a finished what-if run gets its shift."""
        if self._pending is None or state not in ("finished", "stopped", "failed"):
            return
        before, after, names = self._pending
        self._pending = None
        if state != "finished":
            self.w.notifier.status(
                f"The what-if run {after.name} {state}: resume it (Runs) to see the shift"
            )
            return
        self.w.notifier.status("Comparing the territories before and after...")
        self._worker = create_worker(_shift, before, after, _start_thread=False)
        self._worker.returned.connect(self._show)
        self._worker.errored.connect(self._failed)
        self._names = names
        self._worker.start()

    def _show(self, got) -> None:
        self._worker = None
        shift, tissue, title = got
        self.shift = shift
        self.dialog = TerritoryShiftDialog(shift, tissue, self._names, title, self.w)
        self.w.notifier.status(self.dialog.summary.text().splitlines()[0])
        if self.w.notifier.interactive:
            self.dialog.show()

    def _failed(self, exc) -> None:
        self._worker = None
        if isinstance(exc, USER_ERRORS):
            self.w.notifier.user_error("What if an inlet is blocked", exc)
        else:
            self.w.notifier.error("What if an inlet is blocked", f"{type(exc).__name__}: {exc}")

    @property
    def busy(self) -> bool:
        return self._pending is not None or self._worker is not None


def _shift(before_path, after_path):
    """(TerritoryShift, tissue, title) of two run directories (in a worker)."""
    before, after = RunDirectory.open(before_path), RunDirectory.open(after_path)
    shift = write_shift(before, after)
    what = after.source.get("occlusion", "blocked")
    title = f"{after.source.get('occluded_inlet', 'inlet')} {what}: territories before and after"
    return shift, before.tissue, title
