"""The parameter form, built from :class:`~savo_gui.core.params.Params` field metadata.

Every engine parameter gets a row: a text box (so an invalid value can be typed, seen and
fixed), its SI unit, and a tooltip with the paper's meaning and the allowed range. Invalid
values are marked with the reason from :meth:`Params.problems`; :attr:`ParamForm.valid` is
False (and ``validityChanged`` tells the window to disable Start) until every one is fixed.
"""

from __future__ import annotations

import copy
from dataclasses import fields

from PySide6.QtCore import Signal
from PySide6.QtWidgets import (
    QComboBox,
    QFormLayout,
    QGroupBox,
    QHBoxLayout,
    QLabel,
    QLineEdit,
    QScrollArea,
    QVBoxLayout,
    QWidget,
)

from savo_gui.core.params import DEFAULT_PRESET, PRESET_LABELS, PRESETS, Params, preset

__all__ = ["ParamForm", "preset_label", "parse_value", "format_value"]

# Sections shown in the form, in the order of the paper's tables; parameters not named here
# (added to Params later) appear under "Other", so the form always covers every field.
_GROUPS = {
    "Physiology (Table of parameters)": (
        "gamma", "r_root_m", "mu_pa_s", "m_b_w_per_m3", "q_grey_per_s", "q_white_per_s",
        "r_ex_m", "n_end",
    ),
    "Annealing (Table of parameters)": ("steps", "t_init", "t_final", "a_wv", "a_o", "a_s"),
    "Moves (Table of move weights)": (
        "d_small_m", "d_large_m", "w_bif_small", "w_bif_large", "w_term_small", "w_term_large",
        "w_swap",
    ),
    "Initialisation": ("init_topology", "init_swaps_per_node"),
    "Engine bookkeeping": ("checkpoint_every_steps",),
}  # fmt: skip
_INVALID_STYLE = "QLineEdit { background: #ffd6d6; border: 1px solid #c00000; }"
CUSTOM = "(custom)"


def preset_label(name: str) -> str:
    """ "quick-preview" -> "Quick preview"; the labels of :data:`PRESET_LABELS` first."""
    if name in PRESET_LABELS:
        return PRESET_LABELS[name]
    return name.replace("-", " ").replace("_", " ").capitalize()


def format_value(v) -> str:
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


class ParamForm(QWidget):
    """Edits one :class:`Params`; emits ``paramsChanged`` with each valid set."""

    paramsChanged = Signal(object)  # Params (only when valid)
    validityChanged = Signal(bool)

    def __init__(self, params: Params | None = None, parent=None):
        super().__init__(parent)
        self._fields = {f.name: f for f in fields(Params)}
        self.edits: dict[str, QLineEdit | QComboBox] = {}
        self.reasons: dict[str, QLabel] = {}
        self.problems: dict[str, str] = {}
        self._params = params or preset(DEFAULT_PRESET)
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
        self.summary.setStyleSheet("color: #b00000")
        outer.addWidget(self.summary)
        body = QWidget()
        col = QVBoxLayout(body)
        col.setContentsMargins(0, 0, 0, 0)
        placed = set()
        groups = dict(_GROUPS)
        other = tuple(n for n in Params.names() if all(n not in g for g in groups.values()))
        if other:
            groups["Other"] = other
        for title, names in groups.items():
            names = [n for n in names if n in self._fields]
            if not names:
                continue
            box = QGroupBox(title)
            form = QFormLayout(box)
            for name in names:
                form.addRow(self._label_for(name), self._row_for(name))
                placed.add(name)
            col.addWidget(box)
        col.addStretch(1)
        scroll = QScrollArea()
        scroll.setWidgetResizable(True)
        scroll.setWidget(body)
        outer.addWidget(scroll, 1)

    def _tooltip(self, name: str) -> str:
        md = Params.describe(name)
        lines = [f"<b>{name}</b>: {md['doc']}"]
        lo, hi = md.get("lo"), md.get("hi")
        unit = f" {md['unit']}" if md.get("unit") else ""
        if lo is not None or hi is not None:
            lo_s = "-inf" if lo is None else f"{lo:g}"
            hi_s = "inf" if hi is None else f"{hi:g}"
            br = "(" if md.get("lo_open") else "["
            lines.append(f"allowed: {br}{lo_s}, {hi_s}]{unit}")
        if md.get("choices"):
            lines.append("one of: " + ", ".join(str(c) for c in md["choices"]))
        lines.append(f"default: {format_value(md['default'])}{unit}")
        return "<br>".join(lines)

    def _label_for(self, name: str) -> QLabel:
        lab = QLabel(name)
        lab.setToolTip(self._tooltip(name))
        return lab

    def _row_for(self, name: str) -> QWidget:
        w = QWidget()
        v = QVBoxLayout(w)
        v.setContentsMargins(0, 0, 0, 0)
        v.setSpacing(0)
        h = QHBoxLayout()
        h.setContentsMargins(0, 0, 0, 0)
        choices = Params.describe(name).get("choices")
        if choices:
            edit = QComboBox()
            edit.addItems([str(c) for c in choices])
            edit.currentTextChanged.connect(self._on_edited)
        else:
            edit = QLineEdit()
            edit.textEdited.connect(self._on_edited)
        edit.setObjectName(f"param_{name}")
        edit.setToolTip(self._tooltip(name))
        h.addWidget(edit, 1)
        unit = Params.describe(name).get("unit") or ""
        ulab = QLabel(unit)
        ulab.setMinimumWidth(40)
        h.addWidget(ulab)
        v.addLayout(h)
        reason = QLabel("")
        reason.setStyleSheet("color: #b00000")
        reason.setWordWrap(True)
        reason.hide()
        v.addWidget(reason)
        self.edits[name] = edit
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
        self._loading = True
        try:
            for name, edit in self.edits.items():
                text = format_value(getattr(params, name))
                if isinstance(edit, QComboBox):
                    edit.setCurrentText(text)
                else:
                    edit.setText(text)
        finally:
            self._loading = False
        self._revalidate()
        self._sync_preset_box()

    def select_preset(self, name: str) -> None:
        self.set_params(preset(name))

    def _on_preset(self, index: int) -> None:
        name = self.preset_box.itemData(index)
        if name is not None:
            self.select_preset(name)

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
        candidate = copy.copy(self._params)
        for name, edit in self.edits.items():
            if isinstance(edit, QComboBox):
                setattr(candidate, name, edit.currentText())
                continue
            want_int = self._fields[name].type in (int, "int")
            try:
                setattr(candidate, name, parse_value(edit.text(), want_int))
            except ValueError as e:
                probs[name] = str(e)
        if not probs:
            probs = candidate.problems()
        self.problems = probs
        for name, edit in self.edits.items():
            reason = self.reasons[name]
            if name in probs:
                edit.setStyleSheet(_INVALID_STYLE)
                reason.setText(probs[name])
                reason.show()
            else:
                edit.setStyleSheet("")
                reason.hide()
        if probs:
            self.summary.setText(
                "Fix before starting: " + "; ".join(f"{k} {v}" for k, v in probs.items())
            )
        else:
            self.summary.setText("")
        was = self._valid
        self._valid = not probs
        if self._valid:
            self._params = candidate.validate()
            self.paramsChanged.emit(self._params)
        if was != self._valid:
            self.validityChanged.emit(self._valid)
