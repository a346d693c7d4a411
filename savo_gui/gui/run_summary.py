"""The few numbers of a tree a user follows, in words and units: supply, power, volume, size.

Live it shows the tree the anneal is at (the chunk reports); when the run ends, the final
tree saved in the run directory (``cost.json``, recomputed from ``tree.csv`` by the full cost
code). The numbers come from core and io; this module only words and formats them.
"""

from __future__ import annotations

from PySide6.QtCore import Qt
from PySide6.QtWidgets import QFormLayout, QLabel, QVBoxLayout, QWidget

__all__ = ["RunSummary", "format_power", "format_voxels", "power_unit", "NBSP"]

#: a space a narrow dock must not wrap the text at (between a number and its unit)
NBSP = "\u00a0"


#: the rows of the panel: key, name shown, what it means (tooltip)
ROWS = (
    (
        "uncovered",
        "Unsupplied tissue",
        "Tissue voxels inside no terminal's supply sphere (the paper's blood supply penalty "
        "counts each 10 times)",
    ),
    (
        "overlap",
        "Supply overlap",
        "Tissue voxels inside the supply spheres of two or more terminals (penalised by "
        "(b - 1)² for b spheres)",
    ),
    (
        "pumping",
        "Pumping power",
        "Power needed to drive the blood through the tree's vessels against their friction "
        "(Poiseuille's law; the paper's C_w)",
    ),
    (
        "volume",
        "Blood volume",
        "Blood held in the tree's vessels (its metabolic upkeep is the paper's C_v)",
    ),
    ("terminals", "Terminal vessels", "Vessel ends, each feeding one supply sphere"),
    ("steps", "Steps done", "Annealing steps done, of the run's schedule"),
)


def power_unit(watts: float) -> tuple[str, float]:
    """The unit a power of about ``watts`` reads best in, and the factor from W to it."""
    w = abs(float(watts))
    if w >= 1.0:
        return "W", 1.0
    if w >= 1e-3:
        return "mW", 1e3
    return "µW", 1e6


def format_power(watts: float | None) -> str:
    """``0.0414`` -> ``"41.4 mW"``."""
    if watts is None:
        return "—"
    unit, k = power_unit(watts)
    return f"{watts * k:.3g}{NBSP}{unit}"


def format_voxels(n: int | None, of: int | None) -> str:
    """``3764, 108664`` -> ``"3,764 voxels (3.5 %)"`` (the only break before the "(")."""
    if n is None:
        return "—"
    if not of:
        return f"{n:,}{NBSP}voxels"
    pct = 100.0 * n / of
    share = f"{pct:.2g}" if pct < 10 else f"{pct:.0f}"
    return f"{n:,}{NBSP}voxels ({share}{NBSP}%)"


def _ml(v: float | None) -> str:
    return "—" if v is None else f"{v:.3g}{NBSP}ml"


class RunSummary(QWidget):
    """A heading and six named values (:data:`ROWS`); ``values`` holds the labels shown.

    A form whose values wrap, or go under their names, when the dock is too narrow for both on
    a line: nothing is cut off and nothing widens the dock."""

    def __init__(self, parent=None):
        super().__init__(parent)
        col = QVBoxLayout(self)
        col.setContentsMargins(6, 4, 6, 2)
        col.setSpacing(2)
        self.heading = QLabel()
        self.heading.setWordWrap(True)
        self.heading.setStyleSheet("font-weight: bold")
        col.addWidget(self.heading)
        form = QFormLayout()
        form.setRowWrapPolicy(QFormLayout.RowWrapPolicy.WrapLongRows)
        form.setFieldGrowthPolicy(QFormLayout.FieldGrowthPolicy.AllNonFixedFieldsGrow)
        form.setHorizontalSpacing(8)
        form.setVerticalSpacing(1)
        col.addLayout(form)
        self.names: dict[str, QLabel] = {}
        self.values: dict[str, QLabel] = {}
        for key, name, tip in ROWS:
            n, v = QLabel(name), QLabel("—")
            v.setWordWrap(True)  # a narrow dock wraps a value rather than cutting it off
            n.setToolTip(tip)
            v.setToolTip(tip)
            v.setTextInteractionFlags(Qt.TextInteractionFlag.TextSelectableByMouse)
            v.setObjectName(f"summary_{key}")
            form.addRow(n, v)
            self.names[key], self.values[key] = n, v
        self.clear()

    def clear(self) -> None:
        self.heading.setText("The tree's numbers appear here when a run starts")
        for v in self.values.values():
            v.setText("—")

    def show_values(
        self,
        heading: str,
        *,
        uncovered: int | None,
        overlap: int | None,
        tissue: int | None,
        pumping_w: float | None,
        volume_ml: float | None,
        terminals: int | None,
        step: int,
        steps_total: int,
    ) -> None:
        self.heading.setText(heading)
        texts = {
            "uncovered": format_voxels(uncovered, tissue),
            "overlap": format_voxels(overlap, tissue),
            "pumping": format_power(pumping_w),
            "volume": _ml(volume_ml),
            "terminals": "—" if not terminals else f"{terminals:,}",
            "steps": f"{step:,} of{NBSP}{steps_total:,}",
        }
        for key, text in texts.items():
            if self.values[key].text() != text:  # a label that changes re-lays the dock out
                self.values[key].setText(text)
