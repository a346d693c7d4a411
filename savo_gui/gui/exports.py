"""Export menu actions: a file dialog, then :mod:`.tree_exports` (io/analysis) or the 3-D
view's screenshot; *Export all* into a folder in a worker thread; *Render with POV-Ray*
(:mod:`.povray_render`). Failures (a read-only folder, a full disk) are reported, never raised.

Every dialog opens in the open run's folder (else where the last export went) with the name
*Export all* would give the file; the name the user types is kept (:func:`.typed_path`).
"""

from __future__ import annotations

import logging
from functools import partial
from pathlib import Path

from PySide6.QtCore import QObject, Qt, Signal
from PySide6.QtWidgets import QApplication, QFileDialog, QProgressDialog
from superqt.utils import create_worker

from savo_gui.core.atomic import atomic_path
from savo_gui.io.export import safe_stem
from savo_gui.io.povray import PovRayError, find_povray

from . import tree_exports
from .notifier import NO_TREE, USER_ERRORS, describe_error
from .tree_exports import ExportStep, run_exports, typed_path
from .tree_geometry import mirror_plane_x
from .view3d import save_png

__all__ = ["ExportActions", "ExportAll", "EXPORTS", "ALL_EXPORTS"]

log = logging.getLogger("savo_gui.gui")

#: kind -> (the Export menu's words, file filter, the file name's ending after the stem)
EXPORTS = {
    "povray": ("POV-Ray scene", "POV-Ray scenes (*.pov)", ".pov"),
    "csv": ("Morphometry CSV", "CSV (*.csv)", ".csv"),
    "vtp": ("VTP (ParaView)", "VTK PolyData (*.vtp)", ".vtp"),
    "swc": ("SWC", "SWC (*.swc)", ".swc"),
    "nifti": ("Territory NIfTI", "NIfTI (*.nii.gz *.nii)", "_territories.nii.gz"),
    "png": ("PNG screenshot", "PNG (*.png)", "_3d-view.png"),
}
#: what Export all writes, in ``savo export``'s order: its formats (the menu's and the
#: tree.csv table), then the 3-D view's picture
ALL_EXPORTS = ("swc", "treecsv", "vtp", "csv", "povray", "nifti", "png")
_LABELS = {**{k: v[0] for k, v in EXPORTS.items()}, "treecsv": "Tree table (tree.csv)"}
_ENDINGS = {**{k: v[2] for k, v in EXPORTS.items()}, "treecsv": ".tree.csv"}


class _ExportTask(QObject):
    """One menu export in a worker; its slots (bound methods of this GUI-thread object) get
    the worker's result in the GUI thread."""

    def __init__(self, actions, kind: str, job):
        super().__init__(actions)
        self.actions, self.kind = actions, kind
        self.worker = create_worker(job, _start_thread=False, _ignore_errors=True)
        self.worker.returned.connect(self._returned)
        self.worker.errored.connect(self._errored)

    def _returned(self, written) -> None:
        self.actions._exported(self, written)
        self.deleteLater()

    def _errored(self, exc) -> None:
        self.actions._export_failed(self, exc)
        self.deleteLater()


class ExportActions(QObject):
    def __init__(self, window):
        super().__init__(window)
        self.w = window
        #: the Export all running (None when none)
        self.batch: ExportAll | None = None
        self.render_dialog = None  # povray_render.RenderDialog, made when first asked for
        self._running: set = set()  # the workers writing the menus' single exports

    # --- names and folders ---
    def title(self, key: str) -> str:
        """The menu's words for action ``key`` ("Export > SWC"), as messages name it."""
        return getattr(self.w, "menu_words", {}).get(key, "Export")

    def start_folder(self) -> Path:
        """Where export dialogs open: the open run's folder, else where the last export went."""
        run = self.w.doc.run_dir
        if run is not None and Path(run).is_dir():
            return Path(run)
        return Path(self.w.settings.last_export_folder())

    def stem(self) -> str:
        """The exports' file name stem: the open run's name (else the tree's), as ``savo
        export`` names them."""
        run, tree = self.w.doc.run_dir, self.w.tree
        return safe_stem(Path(run).name if run is not None else tree.name if tree else "tree")

    def default_name(self, kind: str) -> str:
        return self.stem() + _ENDINGS[kind]

    def _mirror_plane(self):
        if self.w.view3d.mirrored and self.w.doc.tissue is not None:
            return mirror_plane_x(self.w.doc.tissue)
        return None

    # --- one export ---
    def _job(self, kind: str, path):
        """The export ``kind`` writing ``path``, as a call that needs no widget (what it
        takes from the window, the 3-D view's picture included, is read now)."""
        w = self.w
        if kind == "png":
            return partial(_write_png, w.view3d.screenshot(), path)
        tree, scale, plane = w.tree, w.view3d.radius_spin.value(), self._mirror_plane()
        jobs = {
            "povray": partial(
                tree_exports.export_povray, tree, path, radius_scale=scale, mirror_plane_x_mm=plane
            ),
            "csv": partial(tree_exports.export_morphometry_csv, tree, path),
            "vtp": partial(tree_exports.export_vtp, tree, path, mirror_plane_x_mm=plane),
            "swc": partial(tree_exports.export_swc, tree, path),
            "treecsv": partial(tree_exports.export_tree_csv, tree, path),
            "nifti": partial(
                tree_exports.export_territory_nifti, tree, w.doc.tissue, w.doc.params, path
            ),
        }
        return jobs[kind]

    @property
    def busy(self) -> bool:
        """Whether an export from a dialog is still being written (in a worker)."""
        return bool(self._running)

    def export_in_background(self, kind: str, path) -> None:
        """:meth:`export` in a worker thread (the menus' exports: a territory NIfTI of a
        large tissue takes seconds, which must not hold the window); the result is told in
        the status bar, a failure in the menu's words."""
        if kind != "png" and self.w.tree is None:
            self.w.notifier.status(NO_TREE)
            return
        task = _ExportTask(self, kind, self._job(kind, path))  # the window read now
        self._running.add(task)
        self.w.notifier.status(f"Writing {Path(path).name}...")
        task.worker.start()

    def _exported(self, task, written) -> None:
        self._running.discard(task)
        self._tell_written(written)

    def _tell_written(self, written) -> None:
        self.w.notifier.status("Wrote " + ", ".join(str(p) for p in written))
        if written:
            self.w.settings.set_last_export_folder(Path(written[0]).parent)

    def _export_failed(self, task, exc: Exception) -> None:
        self._running.discard(task)
        self.w.notifier.user_error(self.title(f"export_{task.kind}"), exc)

    def export(self, kind: str, path) -> list[Path]:
        """Write export ``kind`` (a key of :data:`EXPORTS`) to ``path``; [] on failure."""
        if kind != "png" and self.w.tree is None:
            self.w.notifier.status(NO_TREE)
            return []
        QApplication.setOverrideCursor(Qt.CursorShape.WaitCursor)
        try:
            written = self._job(kind, path)()
        except USER_ERRORS as e:
            self.w.notifier.user_error(self.title(f"export_{kind}"), e)
            return []
        finally:
            QApplication.restoreOverrideCursor()
        self._tell_written(written)
        return written

    def dialog(self, kind: str) -> None:
        title, filt, _ending = EXPORTS[kind]
        start = str(self.start_folder() / self.default_name(kind))
        path, _ = QFileDialog.getSaveFileName(self.w, f"Export {title}", start, filt)
        if path:
            self.export_in_background(kind, path)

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

    # --- every export at once ---
    def export_all_dialog(self) -> None:
        if self._no_tree():
            return
        d = QFileDialog.getExistingDirectory(
            self.w, "Export all into a folder", str(self.start_folder())
        )
        if d:
            self.export_all(d)

    def export_all(self, folder) -> ExportAll | None:
        """Write every export (:data:`ALL_EXPORTS`) into ``folder`` in a worker thread, with
        a progress dialog; returns the run (its ``finished`` signal says when it is done)."""
        if self._no_tree():
            return None
        if self.batch is not None:
            self.w.notifier.status("Export all is still writing; wait for it or cancel it")
            return None
        folder = Path(folder)
        jobs = [(_LABELS[k], self._job(k, folder / self.default_name(k))) for k in ALL_EXPORTS]
        self.batch = ExportAll(self, folder, jobs)
        self.batch.finished.connect(self._on_batch_finished)
        return self.batch

    def _on_batch_finished(self) -> None:
        self.batch = None

    def _no_tree(self) -> bool:
        if self.w.tree is None:
            self.w.notifier.status(NO_TREE)
            return True
        return False

    # --- POV-Ray ---
    def render_povray_dialog(self) -> None:
        """Export > Render with POV-Ray: the dialog that writes the scene, renders it in a
        background process and shows the picture."""
        if self._no_tree():
            return
        try:
            find_povray()
        except PovRayError as e:
            self.w.notifier.error(self.title("export_render"), str(e))
            return
        from .povray_render import RenderDialog

        if self.render_dialog is None:
            self.render_dialog = RenderDialog(self)
        self.render_dialog.show()
        self.render_dialog.raise_()

    def scene_writer(self, path, **size_and_view):
        """A call that writes the current tree's POV-Ray scene at ``path`` (a ``.pov`` name)
        and returns it, with the 3-D view's radius scale and mirror read now; with the legend
        (colour key, directions, scale bar), as ``savo export --render`` draws it."""
        return partial(
            tree_exports.write_povray, self.w.tree, path,
            radius_scale=self.w.view3d.radius_spin.value(),
            mirror_plane_x_mm=self._mirror_plane(), legend=True, **size_and_view,
        )  # fmt: skip

    # --- runs ---
    def save_run_as_dialog(self) -> None:
        d = QFileDialog.getExistingDirectory(
            self.w, "Save the run into a folder", self.w.settings.runs_folder()
        )
        if d:
            self.w.save_run_as(d)

    def shutdown(self) -> None:
        """The window closes: Export all stops after the export being written, a render is
        cancelled (POV-Ray stopped)."""
        if self.batch is not None:
            self.batch.cancel()
        if self.render_dialog is not None:
            self.render_dialog.cancel()


class ExportAll(QObject):
    """One *Export > Export all*: the exports in a worker thread (:func:`.run_exports`), a
    progress dialog whose Cancel stops after the export being written, and the closing
    message listing what was written and where, and what was not and why."""

    finished = Signal()

    def __init__(self, actions: ExportActions, folder: Path, jobs):
        super().__init__(actions)
        self.actions, self.folder = actions, Path(folder)
        self.labels = [label for label, _job in jobs]
        self.steps: list[ExportStep] = []
        self.cancelled = False
        self.done = False
        n = len(jobs)
        self.progress = QProgressDialog(
            f"Writing {n} exports into {self.folder}...", "Cancel", 0, n, actions.w
        )
        self.progress.setWindowTitle(actions.title("export_all"))
        self.progress.setMinimumDuration(0)
        self.progress.setAutoClose(False)
        self.progress.setAutoReset(False)
        self.progress.canceled.connect(self.cancel)
        self.worker = create_worker(run_exports, jobs, _start_thread=False, _ignore_errors=True)
        self.worker.yielded.connect(self._on_step)
        self.worker.finished.connect(self._on_finished)
        self.progress.setValue(0)
        self.progress.show()
        self.worker.start()

    def cancel(self) -> None:
        """Stop after the export being written (its files are kept)."""
        if self.done or self.cancelled:
            return
        self.cancelled = True
        self.worker.quit()
        self.progress.setLabelText("Cancelling after the export being written...")

    def _on_step(self, step: ExportStep) -> None:
        self.steps.append(step)
        self.progress.setValue(len(self.steps))
        if not self.cancelled:
            done = "written" if step.error is None else "failed"
            self.progress.setLabelText(
                f"{step.label} {done} ({len(self.steps)} of {len(self.labels)}) in {self.folder}"
            )

    def _on_finished(self) -> None:
        self.done = True
        self.progress.canceled.disconnect(self.cancel)
        self.progress.hide()
        self.progress.deleteLater()
        notifier = self.actions.w.notifier
        written = [p for s in self.steps for p in s.paths]
        failed = [s for s in self.steps if s.error is not None]
        lines = [f"{len(written)} files written into {self.folder}:"]
        lines += [f"    {_relative(p, self.folder)}" for p in written]
        if failed:
            lines += ["", "Not written:"]
            lines += [f"    {s.label}: {_error_text(s.error)}" for s in failed]
        left = self.labels[len(self.steps) :]
        if left:
            lines += ["", "Cancelled before: " + ", ".join(left)]
        title, text = self.actions.title("export_all"), "\n".join(lines)
        if written:
            self.actions.w.settings.set_last_export_folder(self.folder)
        if failed:
            notifier.warning(title, text)
        else:
            notifier.info(title, text)
        self.finished.emit()


def _write_png(img, path) -> list[Path]:
    p = typed_path(path, (".png",))
    p.parent.mkdir(parents=True, exist_ok=True)
    try:
        with atomic_path(p) as tmp:
            save_png(img, tmp)
    except OSError as e:
        e.filename = str(p)  # not the temporary name
        raise
    return [p]


def _relative(p: Path, folder: Path) -> str:
    try:
        return str(Path(p).relative_to(folder))
    except ValueError:
        return str(p)


def _error_text(err: BaseException) -> str:
    if isinstance(err, USER_ERRORS):
        return describe_error(err)
    log.error("export failed", exc_info=err)  # a bug: its traceback in the log, not here
    return "an unexpected error (the details are in the log file; please report it)"
