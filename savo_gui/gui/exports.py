"""Export menu actions: a file dialog, then :mod:`.tree_exports` (io/analysis) or the 3-D
view's screenshot. Failures (a read-only folder, a full disk) are reported, never raised."""

from __future__ import annotations

from pathlib import Path

from PySide6.QtCore import QObject, Qt
from PySide6.QtWidgets import QApplication, QFileDialog

from . import tree_exports
from .notifier import USER_ERRORS
from .tree_geometry import mirror_plane_x

__all__ = ["ExportActions", "EXPORTS"]

#: kind -> (menu title, file filter, default file name)
EXPORTS = {
    "povray": ("Export POV-Ray scene", "POV-Ray scenes (*.pov)", "tree.pov"),
    "csv": ("Export morphometry CSV", "CSV (*.csv)", "morphometry.csv"),
    "vtp": ("Export VTP", "VTK PolyData (*.vtp)", "tree.vtp"),
    "swc": ("Export SWC", "SWC (*.swc)", "tree.swc"),
    "nifti": ("Export territory NIfTI", "NIfTI (*.nii.gz *.nii)", "territories.nii.gz"),
    "png": ("Save 3-D screenshot", "PNG (*.png)", "savo-3d.png"),
}


class ExportActions(QObject):
    def __init__(self, window):
        super().__init__(window)
        self.w = window

    def _mirror_plane(self):
        if self.w.view3d.mirrored and self.w.doc.tissue is not None:
            return mirror_plane_x(self.w.doc.tissue)
        return None

    def export(self, kind: str, path) -> list[Path]:
        """Write export ``kind`` (a key of :data:`EXPORTS`) to ``path``; [] on failure."""
        w = self.w
        if kind == "png":
            written = self._run(kind, lambda: [_png(w.view3d, path)])
            return written
        if w.tree is None:
            w.notifier.status("No tree yet: start an anneal or open a run directory")
            return []
        tree, scale = w.tree, w.view3d.radius_spin.value()
        jobs = {
            "povray": lambda: tree_exports.export_povray(
                tree, path, radius_scale=scale, mirror_plane_x_mm=self._mirror_plane()
            ),
            "csv": lambda: tree_exports.export_morphometry_csv(tree, path),
            "vtp": lambda: tree_exports.export_vtp(
                tree, path, mirror_plane_x_mm=self._mirror_plane()
            ),
            "swc": lambda: tree_exports.export_swc(tree, path),
            "nifti": lambda: tree_exports.export_territory_nifti(
                tree, w.doc.tissue, w.doc.params, path
            ),
        }
        return self._run(kind, jobs[kind])

    def _run(self, kind: str, job) -> list[Path]:
        QApplication.setOverrideCursor(Qt.CursorShape.WaitCursor)
        try:
            written = job()
        except USER_ERRORS as e:
            self.w.notifier.user_error(EXPORTS[kind][0], e)
            return []
        finally:
            QApplication.restoreOverrideCursor()
        self.w.notifier.status("Wrote " + ", ".join(str(p) for p in written))
        if written:
            self.w.settings.set_last_folder(Path(written[0]).parent)
        return written

    def dialog(self, kind: str) -> None:
        title, filt, name = EXPORTS[kind]
        start = str(Path(self.w.settings.last_folder()) / name)
        path, _ = QFileDialog.getSaveFileName(self.w, title, start, filt)
        if path:
            self.export(kind, path)

    def povray_dialog(self) -> None:
        self.dialog("povray")

    def morphometry_csv_dialog(self) -> None:
        self.dialog("csv")

    def vtp_dialog(self) -> None:
        self.dialog("vtp")

    def swc_dialog(self) -> None:
        self.dialog("swc")

    def territory_nifti_dialog(self) -> None:
        self.dialog("nifti")

    def screenshot_dialog(self) -> None:
        self.dialog("png")

    def save_run_as_dialog(self) -> None:
        d = QFileDialog.getExistingDirectory(
            self.w, "Save the run into a folder", self.w.settings.runs_folder()
        )
        if d:
            self.w.save_run_as(d)


def _png(view3d, path) -> Path:
    p = Path(path)
    if p.suffix.lower() != ".png":
        p = p.with_suffix(".png")
    view3d.screenshot(p)
    return p
