"""The parameter form, built from :class:`~savo_gui.core.params.Params` field metadata.

Every engine parameter gets a row: its display name, a text box (so an invalid value can be
typed, seen and fixed) holding the value in its display unit (150 µm, not 0.00015 m), the
unit, and a tooltip with the paper's meaning, the allowed range and the name and SI value
for ``savo run --set`` and params.toml. Names, units, scales, groups and when a parameter is
used all come from the metadata (``savo_gui.core.params``: one place, which the command
line's ``--list-params`` and the docs' table read too).

The rows are grouped as :func:`~savo_gui.core.params.display_order` says: the basic
sections, then the advanced ones, folded away under *Advanced settings*. A parameter the
current settings do not use (:meth:`Params.unused`: t_init and t_final under the measured
schedule, say) is greyed with the reason, and an invalid value there is ignored (the last
valid one is kept) rather than blocking Start. Invalid values elsewhere are marked with the
reason from :meth:`Params.problems`, in display units; :attr:`ParamForm.valid` is False (and
``validityChanged`` tells the window to disable Start) until every one is fixed.

Every valid keystroke goes out as ``paramsChanged``; an edit is *committed* (Enter or leaving
the box, a choice picked, a preset chosen) as ``paramsCommitted(old, new, text)``, which the
window turns into one step of the Edit menu's undo stack.
"""

from __future__ import annotations

import copy
import html
import re

from PySide6.QtCore import Qt, Signal
from PySide6.QtWidgets import (
    QComboBox,
    QFormLayout,
    QGroupBox,
    QHBoxLayout,
    QLabel,
    QLineEdit,
    QScrollArea,
    QToolButton,
    QVBoxLayout,
    QWidget,
)

from savo_gui.core.params import (
    DEFAULT_PRESET,
    PRESET_LABELS,
    PRESETS,
    Params,
    display_order,
    display_value,
    parse_display,
    preset,
)

__all__ = ["ParamForm", "preset_label", "parse_value", "format_value"]

_INVALID_STYLE = "QLineEdit { background: #ffd6d6; border: 1px solid #c00000; }"
_PROBLEM_STYLE = "color: #b00000"
_UNUSED_STYLE = "color: #707070"
CUSTOM = "(custom)"


def preset_label(name: str) -> str:
    """ "quick-preview" -> "Quick preview"; the labels of :data:`PRESET_LABELS` first."""
    if name in PRESET_LABELS:
        return PRESET_LABELS[name]
    return name.replace("-", " ").replace("_", " ").capitalize()


def format_value(v) -> str:
    """An SI value as plain text (no display unit): kept for callers outside the form."""
    if isinstance(v, bool | str):
        return str(v)
    if isinstance(v, int):
        return f"{v:_d}" if abs(v) >= 100_000 else str(v)
    return f"{v:.10g}"


def parse_value(text: str, want_int: bool):
    """Text -> number; ints accept "1e6" and "1_000_000". Raises ValueError with a reason."""
    s = text.strip().replace(",", "")
    if not s:
        raise ValueError("must not be empty")
    try:
        return int(s) if want_int else float(s)
    except ValueError:
        pass
    try:
        v = float(s)
    except ValueError:
        raise ValueError(f"must be a number, got {text!r}") from None
    if want_int:
        if v != int(v):
            raise ValueError(f"must be a whole number, got {text!r}")
        return int(v)
    return v


def _shown(name: str, si_value) -> str:
    """An SI value of ``name`` with its display unit: "150 µm"."""
    unit = Params.describe(name)["display_unit"]
    text = display_value(name, si_value)
    return f"{text} {unit}" if unit else text


_BOUND = re.compile(r"^must be (greater than|at least|at most) \S+.*, got \S+$")


def explain(name: str, problem: str, value) -> str:
    """A problem of :meth:`Params.problems` in the form's words: bounds in display units
    ("must be greater than 0 µm, got -3 µm"), other parameters by their display names."""
    md = Params.describe(name)
    m = _BOUND.match(problem)
    if m and not md.get("choices"):
        bound = md["hi"] if m.group(1) == "at most" else md["lo"]
        return f"must be {m.group(1)} {_shown(name, bound)}, got {_shown(name, value)}"
    for other in Params.names():  # "must not exceed t_init (1e+12)": the name in words
        if "_" in other and re.search(rf"\b{other}\b", problem):
            label = Params.describe(other)["label"]
            problem = re.sub(rf"\b{other}\b", label[0].lower() + label[1:], problem)
    return problem


class ParamForm(QWidget):
    """Edits one :class:`Params`; emits ``paramsChanged`` with each valid set.

    Attributes
    ----------
    edits, labels, units, reasons : dict
        Per parameter: its editor (QLineEdit, or QComboBox for a choice), its name label,
        its unit label and the line under it that gives a problem or why it is unused.
    groups : dict
        ``"Basic: Physiology"`` -> the parameters of that group box (:attr:`group_boxes`).
    advanced_button, advanced_box
        *Advanced settings* (folded by default) and the container it shows.
    unused : dict
        The parameters the current settings do not use, with the reason.
    """

    paramsChanged = Signal(object)  # Params (only when valid)
    validityChanged = Signal(bool)
    #: one committed edit: the parameters before, after, and what changed in words
    paramsCommitted = Signal(object, object, str)

    def __init__(self, params: Params | None = None, parent=None):
        super().__init__(parent)
        self.edits: dict[str, QLineEdit | QComboBox] = {}
        self.labels: dict[str, QLabel] = {}
        self.units: dict[str, QLabel] = {}
        self.reasons: dict[str, QLabel] = {}
        self.groups: dict[str, list[str]] = {}
        self.group_boxes: dict[str, QGroupBox] = {}
        self.problems: dict[str, str] = {}
        self.unused: dict[str, str] = {}
        self._params = params or preset(DEFAULT_PRESET)
        self._committed = self._params  # as of the last committed edit (or load)
        self._valid = True
        self._loading = False
        self._build()
        self.set_params(self._params)

    # --- layout ---
    def _build(self) -> None:
        outer = QVBoxLayout(self)
        outer.setContentsMargins(2, 2, 2, 2)
        row = QHBoxLayout()
        row.addWidget(QLabel("Preset"))
        self.preset_box = QComboBox()
        self.preset_box.setSizeAdjustPolicy(
            QComboBox.SizeAdjustPolicy.AdjustToMinimumContentsLengthWithIcon
        )
        self.preset_box.setMinimumContentsLength(12)
        for name in PRESETS:
            self.preset_box.addItem(preset_label(name), name)
        self.preset_box.addItem(CUSTOM, None)
        self.preset_box.setToolTip(
            "SAVO fast: the quality benchmark's winner (constructive initial tree, temperature "
            "schedule measured from the run, local swaps; docs/quality.md). Paper: the paper's "
            "method exactly. Quick preview: SAVO fast with 256 terminals, a first look within "
            "a minute."
        )
        self.preset_box.activated.connect(self._on_preset)
        row.addWidget(self.preset_box, 1)
        outer.addLayout(row)
        self.summary = QLabel("")
        self.summary.setObjectName("param_summary")
        self.summary.setWordWrap(True)
        self.summary.setStyleSheet(_PROBLEM_STYLE)
        outer.addWidget(self.summary)

        body = QWidget()
        col = QVBoxLayout(body)
        col.setContentsMargins(0, 0, 0, 0)
        self.advanced_button = QToolButton()
        self.advanced_button.setObjectName("param_advanced")
        self.advanced_button.setText("Advanced settings")
        self.advanced_button.setCheckable(True)
        self.advanced_button.setToolButtonStyle(Qt.ToolButtonStyle.ToolButtonTextBesideIcon)
        self.advanced_button.setAutoRaise(True)
        self.advanced_button.toggled.connect(self.show_advanced)
        self.advanced_box = QWidget()
        adv = QVBoxLayout(self.advanced_box)
        adv.setContentsMargins(0, 0, 0, 0)
        order = display_order()
        basic_sections = {section for level, section, _n in order if level == "basic"}
        for level, section, names in order:
            key = f"{level.capitalize()}: {section}"
            title = section
            if level != "basic" and section in basic_sections:
                title = f"{section}: details"
            box = QGroupBox(title)
            form = QFormLayout(box)
            form.setRowWrapPolicy(QFormLayout.RowWrapPolicy.WrapLongRows)
            form.setFieldGrowthPolicy(QFormLayout.FieldGrowthPolicy.AllNonFixedFieldsGrow)
            for name in names:
                form.addRow(self._label_for(name), self._row_for(name))
            self.groups[key] = list(names)
            self.group_boxes[key] = box
            if level == "basic":
                col.addWidget(box)
            else:
                adv.addWidget(box)
        n_adv = sum(len(v) for k, v in self.groups.items() if k.startswith("Advanced"))
        self.advanced_button.setToolTip(
            f"{n_adv} expert settings: cost weights, the moves and their weights, the initial "
            "tree's and the schedule's details, checkpoints"
        )
        col.addWidget(self.advanced_button)
        col.addWidget(self.advanced_box)
        col.addStretch(1)
        self.show_advanced(False)
        scroll = QScrollArea()
        scroll.setWidgetResizable(True)
        scroll.setWidget(body)
        outer.addWidget(scroll, 1)

    def show_advanced(self, shown: bool = True) -> None:
        """Unfold (or fold) the advanced settings."""
        if self.advanced_button.isChecked() != shown:
            self.advanced_button.setChecked(shown)  # comes back here through toggled
            return
        self.advanced_box.setVisible(shown)
        self.advanced_button.setArrowType(
            Qt.ArrowType.DownArrow if shown else Qt.ArrowType.RightArrow
        )

    def _tooltip(self, name: str) -> str:
        md = Params.describe(name)
        lines = [f"<b>{html.escape(md['label'])}</b>: {html.escape(md['doc'], quote=False)}"]
        lo, hi = md.get("lo"), md.get("hi")
        if lo is not None or hi is not None:
            lo_s = "-∞" if lo is None else display_value(name, lo)
            hi_s = "∞" if hi is None else display_value(name, hi)
            br = "(" if md.get("lo_open") else "["
            unit = f" {md['display_unit']}" if md["display_unit"] else ""
            lines.append(f"allowed: {br}{lo_s}, {hi_s}]{unit}")
        if md.get("choices"):
            lines.append("one of: " + ", ".join(str(c) for c in md["choices"]))
        lines.append(f"the paper's: {html.escape(_shown(name, md['default']))}")
        si = md["default"]
        si_text = si if isinstance(si, str) else repr(si)
        unit = f" {md['unit']}" if md["unit"] else ""
        lines.append(
            f"<i>savo run --set {name}=…</i> and params.toml take it in SI units "
            f"(the paper's: {si_text}{unit})"
        )
        return "<br>".join(lines)

    def _label_for(self, name: str) -> QLabel:
        lab = QLabel(Params.describe(name)["label"])
        lab.setObjectName(f"param_label_{name}")
        lab.setWordWrap(True)
        lab.setToolTip(self._tooltip(name))
        self.labels[name] = lab
        return lab

    def _row_for(self, name: str) -> QWidget:
        md = Params.describe(name)
        w = QWidget()
        v = QVBoxLayout(w)
        v.setContentsMargins(0, 0, 0, 0)
        v.setSpacing(0)
        h = QHBoxLayout()
        h.setContentsMargins(0, 0, 0, 0)
        if md.get("choices"):
            edit = QComboBox()
            edit.addItems([str(c) for c in md["choices"]])
            edit.currentTextChanged.connect(self._on_edited)
            edit.activated.connect(self.commit)
        else:
            edit = QLineEdit()
            edit.setMinimumWidth(60)
            edit.textEdited.connect(self._on_edited)
            edit.editingFinished.connect(self.commit)
        edit.setObjectName(f"param_{name}")
        edit.setToolTip(self._tooltip(name))
        h.addWidget(edit, 1)
        ulab = QLabel(md["display_unit"])
        ulab.setObjectName(f"param_unit_{name}")
        ulab.setMinimumWidth(40)
        h.addWidget(ulab)
        v.addLayout(h)
        reason = QLabel("")
        reason.setWordWrap(True)
        reason.hide()
        v.addWidget(reason)
        self.edits[name] = edit
        self.units[name] = ulab
        self.reasons[name] = reason
        return w

    # --- model in/out ---
    @property
    def valid(self) -> bool:
        return self._valid

    def params(self) -> Params | None:
        """The form's parameters, or None while any value is invalid."""
        return self._params if self._valid else None

    def set_params(self, params: Params) -> None:
        """Show ``params`` (a load, an undo: not an edit of its own)."""
        self._committed = params
        self._loading = True
        try:
            for name, edit in self.edits.items():
                text = display_value(name, getattr(params, name))
                if isinstance(edit, QComboBox):
                    edit.setCurrentText(text)
                else:
                    edit.setText(text)
        finally:
            self._loading = False
        self._params = params
        self._revalidate()
        self._sync_preset_box()

    def select_preset(self, name: str) -> None:
        self.set_params(preset(name))

    def _on_preset(self, index: int) -> None:
        name = self.preset_box.itemData(index)
        if name is not None:
            old = self._committed
            self.select_preset(name)
            self._emit_commit(old, f"Preset {preset_label(name)}")

    def commit(self, *_args) -> None:
        """Make the edits since the last commit one undoable step (nothing while a value is
        invalid or nothing changed)."""
        old = self._committed
        new = self.params()
        if new is None:
            return
        changed = [n for n in Params.names() if getattr(old, n) != getattr(new, n)]
        if len(changed) == 1:
            text = f"Change {Params.describe(changed[0])['label'].lower()}"
        else:
            text = f"Change {len(changed)} parameters"
        self._emit_commit(old, text)

    def _emit_commit(self, old: Params, text: str) -> None:
        new = self.params()
        if new is None or new.to_dict() == old.to_dict():
            return
        self._committed = new
        self.paramsCommitted.emit(old, new, text)

    def _on_edited(self, _text: str) -> None:
        if not self._loading:
            self._revalidate()
            self._sync_preset_box()

    def _sync_preset_box(self) -> None:
        current = self.params()
        idx = self.preset_box.findData(None)
        if current is not None:
            for name in PRESETS:
                if preset(name).to_dict() == current.to_dict():
                    idx = self.preset_box.findData(name)
                    break
        self.preset_box.setCurrentIndex(idx)

    def _revalidate(self) -> None:
        probs: dict[str, str] = {}
        typed: dict[str, object] = {}
        candidate = copy.copy(self._params)
        for name, edit in self.edits.items():
            text = edit.currentText() if isinstance(edit, QComboBox) else edit.text()
            try:
                typed[name] = parse_display(name, text)
                setattr(candidate, name, typed[name])
            except ValueError as e:
                probs[name] = str(e)
        # what these settings do not use never blocks a run: a bad value there is ignored
        # and the last valid one kept (it changes nothing: the engine does not read it)
        unused = candidate.unused()
        for name in unused:
            probs.pop(name, None)
        if not probs:
            found = candidate.problems()
            if any(name in unused for name in found):
                for name in unused:
                    setattr(candidate, name, getattr(self._params, name))
                found = candidate.problems()
            probs = {n: explain(n, p, getattr(candidate, n)) for n, p in found.items()}
        self.problems = probs
        self.unused = unused
        self._show_state(probs, unused, typed, candidate)
        was = self._valid
        self._valid = not probs
        if self._valid:
            self._params = candidate.validate()
            self.paramsChanged.emit(self._params)
        if was != self._valid:
            self.validityChanged.emit(self._valid)

    def _show_state(self, probs: dict, unused: dict, typed: dict, candidate: Params) -> None:
        for name, edit in self.edits.items():
            reason = self.reasons[name]
            used = name not in unused
            for w in (edit, self.labels[name], self.units[name]):
                w.setEnabled(used)
            if name in probs:
                edit.setStyleSheet(_INVALID_STYLE)
                reason.setStyleSheet(_PROBLEM_STYLE)
                reason.setText(probs[name])
                reason.show()
            elif not used:
                edit.setStyleSheet("")
                note = unused[name][0].upper() + unused[name][1:]
                if name not in typed or typed[name] != getattr(candidate, name):
                    note += " (the value typed is ignored)"
                reason.setStyleSheet(_UNUSED_STYLE)
                reason.setText(note)
                reason.show()
            else:
                edit.setStyleSheet("")
                reason.hide()
        if probs:
            self.summary.setText(
                "Fix before starting: "
                + "; ".join(f"{Params.describe(k)['label']} {v}" for k, v in probs.items())
            )
            if any(Params.describe(k)["level"] == "advanced" for k in probs):
                self.show_advanced(True)
        else:
            self.summary.setText("")
