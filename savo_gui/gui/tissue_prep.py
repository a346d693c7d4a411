"""Preparing a tissue on opening it: the dialog, the loading worker and the tissue's line.

File > Open label map (or probability maps, or T1 + brain mask) asks for the files, then
:class:`TissuePrepDialog` for how to prepare them: voxel size (as in the file, 1, 2 or 3 mm,
by majority as the paper does), hemisphere (both, left, right; the midline at x = 0 or
estimated), the probability threshold. The choices fill one
:class:`~savo_gui.io.preparation.TissuePreparation`, the recipe ``savo run``'s flags fill
too; :class:`TissueLoad` reads and prepares the tissue in a worker (a 1 mm whole brain
takes seconds), and :class:`TissueLabel` shows the tissue the next run anneals (voxel size,
grey and white matter, tissue voxels) above the run's controls.
"""

from __future__ import annotations

from pathlib import Path

from PySide6.QtCore import QObject, Signal
from PySide6.QtWidgets import (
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
    QVBoxLayout,
    QWidget,
)
from superqt.utils import create_worker

from savo_gui.io.preparation import KIND_FILES, TissuePreparation, file_voxel_mm, tissue_facts

__all__ = ["TissuePrepDialog", "TissueLoad", "TissueLabel", "VOXEL_CHOICES", "KIND_WORDS"]

#: the dialog's "Tissue from" choices
KIND_WORDS = {
    "labels": "A label map (0/1/2 or FreeSurfer)",
    "probabilities": "Grey and white matter probability maps",
    "t1": "A T1 image and its brain mask",
}
#: voxel size choices: (words, mm or None for the file's own)
VOXEL_CHOICES = (
    ("As in the file", None),
    ("1 mm", 1.0),
    ("2 mm (as the paper)", 2.0),
    ("3 mm", 3.0),
)
_HEMISPHERES = (
    ("Both", "both"),
    ("Left (the subject's left, x < midline)", "left"),
    ("Right (the subject's right, x > midline)", "right"),
)
_MIDLINES = (
    ("At x = 0 mm (MNI space)", 0.0),
    ("Estimated from the image's symmetry", "estimate"),
)


def _combo(items) -> QComboBox:
    box = QComboBox()
    for text, value in items:
        box.addItem(text, value)
    return box


class TissuePrepDialog(QDialog):
    """The files of a tissue and how to prepare them; :meth:`preparation` is the recipe.

    One dialog per window, kept between openings: it offers the last choices again.
    """

    def __init__(self, parent=None, start_folder=lambda: ""):
        super().__init__(parent)
        self.setWindowTitle("Open tissue")
        self._start_folder = start_folder
        form = QFormLayout()
        self.kind_combo = _combo((w, k) for k, w in KIND_WORDS.items())
        self.kind_combo.setToolTip("What the files hold")
        form.addRow("Tissue from", self.kind_combo)
        self.file_labels: list[QLabel] = []
        self.file_edits: list[QLineEdit] = []
        self._rows: list[QWidget] = []
        for i in range(2):
            row = QWidget()
            h = QHBoxLayout(row)
            h.setContentsMargins(0, 0, 0, 0)
            edit = QLineEdit()
            edit.setMinimumWidth(320)
            edit.textChanged.connect(self._update)
            browse = QPushButton("Browse...")
            browse.clicked.connect(lambda _=False, i=i: self._browse(i))
            h.addWidget(edit, 1)
            h.addWidget(browse)
            label = QLabel()
            form.addRow(label, row)
            self.file_labels.append(label)
            self.file_edits.append(edit)
            self._rows.append(row)
        self.threshold_label = QLabel("Probability threshold")
        self.threshold_spin = QDoubleSpinBox()
        self.threshold_spin.setRange(0.05, 1.0)
        self.threshold_spin.setSingleStep(0.05)
        self.threshold_spin.setDecimals(2)
        self.threshold_spin.setValue(0.5)
        self.threshold_spin.setToolTip(
            "A voxel is grey (white) matter where its grey (white) probability is at least "
            "this and the larger of the two"
        )
        form.addRow(self.threshold_label, self.threshold_spin)
        self.voxel_combo = _combo(VOXEL_CHOICES)
        self.voxel_combo.setToolTip(
            "Coarser voxels make the anneal faster: each new voxel takes the tissue most of "
            "its volume holds, as the paper downscales its 1 mm data to 2 mm"
        )
        form.addRow("Voxel size", self.voxel_combo)
        self.voxel_note = QLabel("")
        self.voxel_note.setObjectName("voxel_note")
        form.addRow("", self.voxel_note)
        self.hemisphere_combo = _combo(_HEMISPHERES)
        self.hemisphere_combo.setToolTip("Keep one hemisphere, cut at the midline")
        form.addRow("Hemisphere", self.hemisphere_combo)
        self.midline_combo = _combo(_MIDLINES)
        self.midline_combo.setToolTip(
            "Where the hemispheres are cut: x = 0 mm is the midline of MNI-space images; "
            "for an image in its scanner's space, estimate it"
        )
        form.addRow("Midline", self.midline_combo)
        self.buttons = QDialogButtonBox(
            QDialogButtonBox.StandardButton.Open | QDialogButtonBox.StandardButton.Cancel
        )
        self.buttons.accepted.connect(self.accept)
        self.buttons.rejected.connect(self.reject)
        col = QVBoxLayout(self)
        col.addLayout(form)
        col.addWidget(self.buttons)
        self.kind_combo.currentIndexChanged.connect(self._update)
        self.hemisphere_combo.currentIndexChanged.connect(self._update)
        self._update()

    # --- the choices ---
    def kind(self) -> str:
        return self.kind_combo.currentData()

    def paths(self) -> list[str]:
        n = len(KIND_FILES[self.kind()])
        return [e.text().strip() for e in self.file_edits[:n]]

    def set_files(self, kind: str, paths) -> None:
        """Show ``kind`` with ``paths`` (the files just chosen in the file dialogs)."""
        self.kind_combo.setCurrentIndex(self.kind_combo.findData(kind))
        for edit, p in zip(self.file_edits, paths):
            edit.setText(str(p))
        self._update()

    def set_voxel_mm(self, mm: float | None) -> None:
        self.voxel_combo.setCurrentIndex(self.voxel_combo.findData(mm))

    def set_hemisphere(self, side: str) -> None:
        self.hemisphere_combo.setCurrentIndex(self.hemisphere_combo.findData(side))

    def preparation(self) -> TissuePreparation:
        """The recipe the dialog shows (raises io's InputError for an unusable choice)."""
        return TissuePreparation(
            self.kind(),
            tuple(self.paths()),
            threshold=self.threshold_spin.value(),
            voxel_mm=self.voxel_combo.currentData(),
            hemisphere=self.hemisphere_combo.currentData(),
            midline=self.midline_combo.currentData(),
        )

    def _update(self) -> None:
        words = KIND_FILES[self.kind()]
        for i, (label, row) in enumerate(zip(self.file_labels, self._rows)):
            shown = i < len(words)
            label.setVisible(shown)
            row.setVisible(shown)
            if shown:
                label.setText(words[i][0].upper() + words[i][1:])
        probs = self.kind() == "probabilities"
        self.threshold_label.setVisible(probs)
        self.threshold_spin.setVisible(probs)
        self.midline_combo.setEnabled(self.hemisphere_combo.currentData() != "both")
        ok = self.buttons.button(QDialogButtonBox.StandardButton.Open)
        ok.setEnabled(all(self.paths()))
        self._offer_voxel_sizes()

    def _offer_voxel_sizes(self) -> None:
        """Say the first file's voxel size and offer only coarser ones (header only)."""
        first = self.paths()[0]
        have = file_voxel_mm(first) if first else None
        self.voxel_note.setText(
            ""
            if have is None
            else "The file's voxels: " + " x ".join(f"{v:g}" for v in have) + " mm"
        )
        model = self.voxel_combo.model()
        for i in range(self.voxel_combo.count()):
            mm = self.voxel_combo.itemData(i)
            usable = have is None or mm is None or mm >= max(have) - 1e-6
            model.item(i).setEnabled(usable)
        if not model.item(self.voxel_combo.currentIndex()).isEnabled():
            self.voxel_combo.setCurrentIndex(0)  # as in the file

    def _browse(self, i: int) -> None:
        what = KIND_FILES[self.kind()][i]
        start = self.file_edits[i].text() or self._start_folder()
        from .inputs import IMAGE_FILTER

        f, _ = QFileDialog.getOpenFileName(self, f"Open tissue: {what}", start, IMAGE_FILTER)
        if f:
            self.file_edits[i].setText(f)


class TissueLoad(QObject):
    """Read and prepare one tissue in a worker; :attr:`done` (recipe, tissue) or
    :attr:`failed` (recipe, exception) arrive in the GUI thread (slots of this object)."""

    done = Signal(object, object)
    failed = Signal(object, object)

    def __init__(self, prep: TissuePreparation, parent=None):
        super().__init__(parent)
        self.prep = prep
        self.worker = create_worker(prep.load, _start_thread=False, _ignore_errors=True)
        self.worker.returned.connect(self._returned)
        self.worker.errored.connect(self._errored)

    def start(self) -> None:
        self.worker.start()

    def _returned(self, tissue) -> None:
        self.done.emit(self.prep, tissue)
        self.deleteLater()

    def _errored(self, exc) -> None:
        self.failed.emit(self.prep, exc)
        self.deleteLater()


class TissueLabel(QLabel):
    """The open tissue, as the next run anneals it: its name, voxel size, grey and white
    matter (ml) and tissue voxels; "Opening ..." while one is prepared."""

    def __init__(self, doc, parent=None):
        super().__init__(parent)
        self.setObjectName("tissue_label")
        self.setWordWrap(True)
        self.doc = doc
        doc.tissueChanged.connect(self.refresh)
        self.refresh()

    def refresh(self) -> None:
        t = self.doc.tissue
        if t is None:
            self.setText("No tissue: File > Open demo, or open a label map")
            return
        name = Path(t.name).name if "/" in t.name or "\\" in t.name else t.name
        self.setText(f"Tissue: {name}\n{tissue_facts(t, lines=True)}")
        self.setToolTip(t.summary())

    def show_opening(self, what: str) -> None:
        self.setText(f"Opening the tissue: {what}...")
