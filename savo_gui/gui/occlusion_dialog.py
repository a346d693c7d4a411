"""Run > What if an inlet is blocked...: the dialog that asks which inlet, how, for how long and
where the new run goes.

:func:`occlusion_refusal` says, in the dialog's words, why a run cannot be occluded (one
inlet, still running, unreadable); :class:`OcclusionDialog` reads the run's inlets and their
flows (``cost.json``) and gives an :class:`OcclusionRequest`, checked before anything is
written (the inlet, the flow, the folder). The run itself is made by
:func:`savo_gui.io.occlusion.prepare`, the same code as ``savo occlude``.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

from PySide6.QtCore import Qt
from PySide6.QtWidgets import (
    QButtonGroup,
    QComboBox,
    QDialog,
    QDialogButtonBox,
    QDoubleSpinBox,
    QFileDialog,
    QFormLayout,
    QHBoxLayout,
    QLabel,
    QLineEdit,
    QPushButton,
    QRadioButton,
    QSpinBox,
    QVBoxLayout,
)

from savo_gui.io.rundir import RunDirError, read_run_inlets, read_run_params, read_status

from .run_panel import format_duration

__all__ = [
    "OcclusionRequest",
    "OcclusionDialog",
    "InletChoice",
    "occlusion_refusal",
    "read_inlet_choices",
    "default_out",
]

#: run states an occlusion may start from (its best forest is on disk)
OCCLUDABLE_STATES = ("finished", "stopped", "interrupted")


@dataclass(frozen=True)
class OcclusionRequest:
    """What the dialog asks for: block ``inlet`` of ``run`` (``flow_ml_per_min`` None) or
    reduce it to that flow, anneal ``steps`` steps, into the new run directory ``out``."""

    run: Path
    inlet: str
    flow_ml_per_min: float | None
    steps: int
    out: Path


@dataclass(frozen=True)
class InletChoice:
    name: str
    #: whether the run prescribes its flow (a prescribed inlet's tree keeps its terminals)
    prescribed: bool
    #: its flow in the run's best forest (ml/min) and terminal count; None if not known
    flow_ml_per_min: float | None
    n_terminals: int | None


def read_inlet_choices(run) -> tuple[InletChoice, ...]:
    """The run's inlets with their flows from ``cost.json`` (per inlet), when it has one."""
    inlets = read_run_inlets(run)
    flows = {}
    try:
        for row in json.loads((Path(run) / "cost.json").read_text()).get("per_inlet") or ():
            flows[row["name"]] = (float(row["flow_ml_per_min"]), int(row["n_terminals"]))
    except (OSError, ValueError, KeyError, TypeError):
        pass
    return tuple(
        InletChoice(i.name, i.prescribed, *flows.get(i.name, (None, None))) for i in inlets
    )


def occlusion_refusal(run) -> str:
    """Why ``run`` cannot be occluded, in words for the user ("" when it can)."""
    if run is None:
        return "Open or select (Runs panel) a finished or stopped run of two or more inlets"
    run = Path(run)
    try:
        read_run_params(run)
        inlets = read_run_inlets(run)
    except RunDirError as e:
        return f"{run.name} cannot be read: {e}"
    if len(inlets) < 2:
        return (
            f"{run.name} has one inlet ({inlets[0].name}): blocking it would leave nothing "
            "to feed the tissue. A what-if needs a run of two or more inlets"
        )
    state = read_status(run).get("state", "unknown")
    if state not in OCCLUDABLE_STATES:
        what = {"running": "still running", "created": "not started yet"}.get(state, state)
        return f"{run.name} is {what}: a what-if starts from a finished or stopped run"
    return ""


def _slug(text: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "-" for c in text)


def default_out(run, inlet: str, flow_ml_per_min: float | None = None) -> Path:
    """Beside the run: ``<run>-without-ICA-L`` or ``<run>-ICA-L-at-120ml`` (``-2``... when
    taken by something other than that same occlusion, which would resume)."""
    run = Path(run)
    tail = f"without-{inlet}" if not flow_ml_per_min else f"{inlet}-at-{flow_ml_per_min:g}ml"
    base = run.with_name(f"{run.name}-{_slug(tail)}")
    out, n = base, 1
    while out.exists() and not _same_occlusion(out, run, inlet):
        n += 1
        out = base.with_name(f"{base.name}-{n}")
    return out


def _same_occlusion(out: Path, run: Path, inlet: str) -> bool:
    try:
        _, _, source = read_run_params(out)
    except RunDirError:
        return False
    return (
        source.get("occluded_inlet") == inlet
        and Path(str(source.get("occluded_from", ""))).resolve() == run.resolve()
    )


def _folder_refusal(out: Path, run: Path, inlet: str) -> str:
    if not str(out).strip():
        return "Give a folder for the new run"
    if out.resolve() == run.resolve():
        return "The new run needs a folder of its own, not the run's"
    if out.exists():
        if not out.is_dir():
            return f"{out} is a file: give a folder for the new run"
        if any(out.iterdir()) and not _same_occlusion(out, run, inlet):
            return f"{out} is not empty: give a new folder for the new run"
    parent = out
    while not parent.exists():
        parent = parent.parent
    if not os.access(parent, os.W_OK | os.X_OK):
        return f"The new run cannot be written in {parent} (no permission): pick another folder"
    return ""


class OcclusionDialog(QDialog):
    """Which inlet, blocked or reduced, how many steps, where: :meth:`request` reads it.

    Parameters
    ----------
    run : path
        A run of two or more inlets (:func:`occlusion_refusal` says when not: the dialog then
        shows why and offers nothing to start).
    rate : (steps per second, terminals) or None
        The last run's speed, for the time estimate.
    """

    def __init__(self, run, rate=None, parent=None):
        super().__init__(parent)
        self.setWindowTitle("What if an inlet is blocked?")
        self.run = Path(run)
        self._rate = rate
        self._out_edited = False
        self.refusal = occlusion_refusal(self.run)
        self.choices: tuple[InletChoice, ...] = ()
        params = None
        if not self.refusal:
            try:
                params = read_run_params(self.run)[0]
                self.choices = read_inlet_choices(self.run)
            except RunDirError as e:
                self.refusal = str(e)
        self._n_end = params.n_end if params is not None else 0

        lay = QVBoxLayout(self)
        intro = QLabel(
            f"Start a new run from <b>{self.run.name}</b>'s best forest with one inlet "
            "blocked (or its flow reduced): the other arteries' trees take over its tissue "
            "as the forest is annealed again."
        )
        intro.setWordWrap(True)
        lay.addWidget(intro)
        form = QFormLayout()
        self.inlet_combo = QComboBox()
        for c in self.choices:
            flow = (
                "flow not known" if c.flow_ml_per_min is None else f"{c.flow_ml_per_min:.0f} ml/min"
            )
            self.inlet_combo.addItem(f"{c.name} ({flow})", c.name)
        self.inlet_combo.setToolTip("The artery to block; its flow in the run's best forest")
        form.addRow("Inlet", self.inlet_combo)

        self.blocked_radio = QRadioButton("Blocked (no flow)")
        self.reduced_radio = QRadioButton("Reduced flow (a stenosis):")
        self.blocked_radio.setChecked(True)
        group = QButtonGroup(self)
        group.addButton(self.blocked_radio)
        group.addButton(self.reduced_radio)
        self.flow_spin = QDoubleSpinBox()
        self.flow_spin.setDecimals(1)
        self.flow_spin.setRange(0.1, 1e5)
        self.flow_spin.setSuffix(" ml/min")
        self.flow_spin.setToolTip("The inlet's flow after the stenosis")
        row = QHBoxLayout()
        row.addWidget(self.reduced_radio)
        row.addWidget(self.flow_spin, 1)
        form.addRow("", self.blocked_radio)
        form.addRow("", row)

        self.steps_spin = QSpinBox()
        self.steps_spin.setRange(1_000, 2_000_000_000)
        self.steps_spin.setSingleStep(100_000)
        self.steps_spin.setGroupSeparatorShown(True)
        self.steps_spin.setValue(int(params.steps) if params is not None else 1_000_000)
        self.steps_spin.setToolTip("Annealing steps of the new run (the run's by default)")
        form.addRow("Annealing steps", self.steps_spin)
        self.estimate_label = QLabel("")
        self.estimate_label.setWordWrap(True)
        form.addRow("", self.estimate_label)

        self.out_edit = QLineEdit()
        self.out_edit.setToolTip("The new run directory (beside the run by default)")
        browse = QPushButton("Browse...")
        browse.clicked.connect(self._browse)
        out_row = QHBoxLayout()
        out_row.addWidget(self.out_edit, 1)
        out_row.addWidget(browse)
        form.addRow("New run folder", out_row)
        lay.addLayout(form)

        self.error_label = QLabel("")
        self.error_label.setWordWrap(True)
        self.error_label.setStyleSheet("color: #b00020")
        self.error_label.setTextInteractionFlags(Qt.TextInteractionFlag.TextSelectableByMouse)
        lay.addWidget(self.error_label)
        self.buttons = QDialogButtonBox(
            QDialogButtonBox.StandardButton.Ok | QDialogButtonBox.StandardButton.Cancel
        )
        self.start_button = self.buttons.button(QDialogButtonBox.StandardButton.Ok)
        self.start_button.setText("Start the what-if run")
        self.buttons.accepted.connect(self.accept)
        self.buttons.rejected.connect(self.reject)
        lay.addWidget(self.buttons)

        self.inlet_combo.currentIndexChanged.connect(self._on_inlet)
        self.blocked_radio.toggled.connect(self._on_mode)
        self.flow_spin.valueChanged.connect(self._suggest_out)
        self.steps_spin.valueChanged.connect(self._update)
        self.out_edit.textEdited.connect(self._on_out_edited)
        self._on_inlet()
        self._on_mode()
        if self.refusal:
            for wdg in (self.inlet_combo, self.blocked_radio, self.reduced_radio, self.flow_spin):
                wdg.setEnabled(False)
            self.steps_spin.setEnabled(False)
            self.out_edit.setEnabled(False)
        self._update()

    # --- what the user sees change ---
    def choice(self) -> InletChoice | None:
        i = self.inlet_combo.currentIndex()
        return self.choices[i] if 0 <= i < len(self.choices) else None

    def _on_inlet(self, *_args) -> None:
        c = self.choice()
        if c is not None and c.flow_ml_per_min:
            self.flow_spin.setValue(round(c.flow_ml_per_min / 2, 1))
        self._suggest_out()

    def _on_mode(self, *_args) -> None:
        self.flow_spin.setEnabled(self.reduced_radio.isChecked() and not self.refusal)
        self._suggest_out()

    def _on_out_edited(self, _text) -> None:
        self._out_edited = True
        self._update()

    def _suggest_out(self, *_args) -> None:
        c = self.choice()
        if c is not None and not self._out_edited:
            self.out_edit.setText(str(default_out(self.run, c.name, self.flow())))
        self._update()

    def _browse(self) -> None:
        d = QFileDialog.getExistingDirectory(self, "Folder for the new run", str(self.run.parent))
        if d:
            c = self.choice()
            self.out_edit.setText(str(Path(d) / default_out(self.run, c.name, self.flow()).name))
            self._out_edited = True
            self._update()

    def flow(self) -> float | None:
        return float(self.flow_spin.value()) if self.reduced_radio.isChecked() else None

    def _estimate(self) -> str:
        if not self._rate or self._rate[0] <= 0:
            return ""
        rate, n_end = self._rate
        steps = self.steps_spin.value()
        return (
            f"About {format_duration(steps / rate)} at the last run's {rate:,.0f} steps/s "
            f"({n_end:,} terminals; this run has {self._n_end:,})"
        )

    def problem(self) -> str:
        """Why the dialog's choices cannot start ("" when they can)."""
        if self.refusal:
            return self.refusal
        c = self.choice()
        if c is None:
            return "The run has no inlets to choose from"
        if all(o.prescribed for o in self.choices if o is not c):
            return (
                f"Every other inlet's flow is prescribed in this run, so none can take over "
                f"{c.name}'s tissue: make one of them free (in a new run) first"
            )
        flow = self.flow()
        if flow is not None and c.flow_ml_per_min is not None and c.n_terminals:
            per_terminal = c.flow_ml_per_min / c.n_terminals
            if flow >= c.flow_ml_per_min:
                return (
                    f"{c.name} carries {c.flow_ml_per_min:.0f} ml/min now: a reduced flow must "
                    "be less than that"
                )
            if round(flow / per_terminal) < 1:
                return (
                    f"{flow:g} ml/min is less than one terminal vessel's flow "
                    f"({per_terminal:.2g} ml/min): choose Blocked instead"
                )
        return _folder_refusal(Path(self.out_edit.text().strip()), self.run, c.name)

    def _update(self, *_args) -> None:
        why = self.problem()
        self.error_label.setText(why)
        self.error_label.setVisible(bool(why))
        self.start_button.setEnabled(not why)
        self.estimate_label.setText(self._estimate())

    def request(self) -> OcclusionRequest | None:
        """The choices as a request, or None (the reason is :meth:`problem`)."""
        if self.problem():
            return None
        return OcclusionRequest(
            self.run,
            self.choice().name,
            self.flow(),
            int(self.steps_spin.value()),
            Path(self.out_edit.text().strip()).expanduser(),
        )
