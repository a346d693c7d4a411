"""Opening things: the demo, tissue, angiograms, run directories, sessions, dropped files.

Every loader is the io layer's (the same calls as the command line); every failure a user can
cause is caught here and reported through the window's notifier, titled with what the user
did in the menu's words ("File > Open angiogram"), and the document is left as it was, so the
window stays usable. A file that may open as another kind of tissue (io's ``open_as``) is
answered with the menu items that open it so.
"""

from __future__ import annotations

import logging
from contextlib import contextmanager
from pathlib import Path

import numpy as np
from PySide6.QtCore import QObject, Qt
from PySide6.QtWidgets import QApplication, QDialog, QFileDialog

from savo_gui.core.params import DEFAULT_PRESET, preset
from savo_gui.io.angiogram import load_angiogram
from savo_gui.io.demo import DEMO_NAMES, demo_name_for, load_demo
from savo_gui.io.errors import SegmentationError
from savo_gui.io.preparation import KIND_FILES, TissuePreparation
from savo_gui.io.volumes import load_tissue
from savo_gui.model.forest import Inlet

from .notifier import USER_ERRORS, describe_error
from .runs import DEMO_ANGIOGRAM, is_run_dir, open_run
from .session import SESSION_SUFFIX, Session, load_session, save_session
from .tissue_prep import TissueLoad, TissuePrepDialog

__all__ = ["InputActions", "IMAGE_FILTER", "TISSUE_KINDS"]

log = logging.getLogger("savo_gui.gui")

IMAGE_FILTER = "Images (*.nii *.nii.gz *.mgz *.mgh *.mha *.mhd *.nrrd *.nhdr);;All files (*)"
#: tissue kinds offered in File > Open tissue, with the files each needs
TISSUE_KINDS = {
    "labels": ("Open label map (0/1/2 or FreeSurfer)", ("label map",)),
    "probabilities": (
        "Open grey/white probability maps",
        ("grey probability", "white probability"),
    ),
    "t1": ("Open T1 + brain mask", ("T1 image", "brain mask")),
}
#: an angiogram is resampled onto the tissue grid refined this many times when the tissue's
#: voxels are coarser than 1.5 mm (the demo's 2 mm tissue gets a 1 mm angiogram view)
ANGIO_REFINE = 2
#: an angiogram covering less than this fraction of the tissue draws a warning dialog
ANGIO_MIN_COVERAGE = 0.5


class InputActions(QObject):
    """Open and save for one :class:`~savo_gui.gui.main_window.MainWindow`."""

    def __init__(self, window):
        super().__init__(window)
        self.w = window
        self._prep_dialog: TissuePrepDialog | None = None
        self._load: TissueLoad | None = None  # the tissue being prepared in a worker
        self._load_action = ""

    @property
    def doc(self):
        return self.w.doc

    def words(self, key: str, fallback: str = "") -> str:
        """The menu's words for action ``key`` ("File > Open angiogram")."""
        return getattr(self.w, "menu_words", {}).get(key, fallback)

    def _report(self, title: str, err: BaseException) -> None:
        text = describe_error(err)
        other = [self.words(f"open_{k}") for k in getattr(err, "open_as", ())]
        if any(other):
            text += "; use " + " or ".join(o for o in other if o)
        self.w.notifier.error(title, text)

    @contextmanager
    def _guard(self, title: str):
        QApplication.setOverrideCursor(Qt.CursorShape.WaitCursor)
        try:
            yield
        except USER_ERRORS as e:
            self._report(title, e)
        finally:
            QApplication.restoreOverrideCursor()

    def _busy(self, what: str) -> bool:
        if self.w.controller.active:
            self.w.notifier.status(f"Stop the anneal before {what}")
            return True
        if self._load is not None:
            self.w.notifier.status(f"A tissue is being opened: wait for it before {what}")
            return True
        return False

    # --- the demo and tissue ---
    def open_demo(self, name: str = DEMO_NAMES[0]) -> bool:
        """Open the embedded demo ``name`` (one of :data:`~savo_gui.io.demo.DEMO_NAMES`) with
        its inlets (the hemisphere's root; the whole brain's ICA-L, ICA-R and BA), the first
        selected (``self.w.demo_inlets`` holds them as the demo gives them)."""
        if self._busy("opening the demo"):
            return False
        ok = False
        key = "demo" if name == DEMO_NAMES[0] else "demo_" + name.replace("-", "_")
        with self._guard(self.words(key, "Opening the demo")):
            demo = load_demo(name)
            source = {"kind": "demo"} if name == DEMO_NAMES[0] else {"kind": "demo", "name": name}
            inlets = tuple(Inlet(n, xyz) for n, xyz in demo.inlets) or None
            self.doc.set_tissue(demo.tissue, source, root_mm=demo.root_mm, inlets=inlets)
            self.doc.set_angiogram(demo.angiogram, None)  # comes with the demo: no path
            if self.doc.params.to_dict() == preset(DEFAULT_PRESET).to_dict():
                self.w.form.select_preset("quick-preview")  # a first look within a minute
            where = (
                "root at the left ICA terminus"
                if len(self.doc.inlets) == 1
                else f"inlets {', '.join(i.name for i in self.doc.inlets)}"
            )
            self.w.notifier.status(
                f"Demo: {demo.tissue.summary()}; {where}. Data licences: Help > Demo data notices"
            )
            self.w.demo_notices = dict(demo.notices)
            self.w.demo_inlets = demo.inlets
            ok = True
        return ok

    def open_tissue(self, paths, kind: str = "auto", action: str | None = None, prep=None) -> bool:
        """Open ``paths`` as tissue of ``kind`` (prepared as ``prep`` says, a
        :class:`~savo_gui.io.preparation.TissuePreparation`, when given); a failure is
        reported as ``action`` (default: the File menu's item for ``kind``)."""
        if self._busy("opening a tissue"):
            return False
        paths = [str(p) for p in paths]
        ok = False
        name = Path(paths[0]).name if paths else "tissue"
        with self._guard(action or self.words(f"open_{kind}", f"Opening {name}")):
            if prep is not None:
                self.doc.set_tissue(prep.load(), prep.as_dict())
            else:
                tissue = load_tissue(paths if len(paths) > 1 else paths[0], kind=kind)
                self.doc.set_tissue(tissue, {"kind": kind, "paths": paths})
            self.w.settings.add_recent(kind, paths)
            ok = True
        return ok

    @property
    def loading(self) -> bool:
        """Whether a tissue is being read and prepared in a worker."""
        return self._load is not None

    def prep_dialog(self) -> TissuePrepDialog:
        """The window's tissue preparation dialog (made once; it keeps the last choices)."""
        if self._prep_dialog is None:
            self._prep_dialog = TissuePrepDialog(self.w, self.w.settings.last_folder)
        return self._prep_dialog

    def open_prepared(self, prep, action: str) -> bool:
        """Read and prepare ``prep`` in a worker; the document gets the tissue when it is
        ready, a failure is reported as ``action``. False when it cannot start now."""
        if self._busy("opening a tissue"):
            return False
        self._load = TissueLoad(prep, self)
        self._load_action = action
        self._load.done.connect(self._prepared)
        self._load.failed.connect(self._prepare_failed)
        self.w.tissue_label.show_opening(prep.describe())
        self.w.notifier.status(f"Opening the tissue: {prep.describe()}...")
        self._load.start()
        return True

    def _prepared(self, prep, tissue) -> None:
        self._load = None
        if self.w.controller.active:  # started while the tissue was read: it stays
            self.w.tissue_label.refresh()
            self.w.notifier.status("Stop the anneal before opening a tissue")
            return
        self.doc.set_tissue(tissue, prep.as_dict())
        self.w.settings.add_recent(prep.kind, list(prep.paths))

    def _prepare_failed(self, prep, exc) -> None:
        self._load = None
        self.w.tissue_label.refresh()
        if isinstance(exc, USER_ERRORS):
            self._report(self._load_action, exc)
        else:  # a bug: logged and reported, the window carries on
            log.error("preparing %s failed", prep, exc_info=exc)
            self.w.notifier.error(
                self._load_action, f"{type(exc).__name__}: {exc} (unexpected; see the log)"
            )

    def open_angiogram(self, path, remember: bool = True) -> bool:
        """Open the angiogram ``path`` over the open tissue; ``remember`` it in File > Recent
        (not when it comes with a reopened run)."""
        t = self.doc.tissue
        if t is None:
            self.w.notifier.status("Open a tissue before its angiogram")
            return False
        ok = False
        with self._guard(self.words("open_angiogram", "Opening the angiogram")):
            refine = ANGIO_REFINE if float(np.min(t.voxel_size_mm)) > 1.5 else 1
            vol = load_angiogram(str(path), t, refine=refine)
            self.doc.set_angiogram(vol, str(path))
            if remember:
                self.w.settings.add_recent("angiogram", [str(path)])
            cov = vol.meta.get("tissue_coverage")
            if cov is not None and cov < ANGIO_MIN_COVERAGE:
                self.w.notifier.warning(
                    "The angiogram covers little of the tissue",
                    f"{Path(path).name} covers only {100 * cov:.1f} % of the tissue. It is "
                    "shown where it overlaps; if it should cover the whole brain, it is "
                    "probably of another subject or in another space (check that both "
                    "images share the scanner's world coordinates).",
                )
            ok = True
        return ok

    # --- run directories ---
    def open_run_dir(self, path) -> bool:
        if self._busy("opening a run"):
            return False
        ok = False
        with self._guard(self.words("open_run", "Opening the run directory")):
            info = open_run(path)
            self.doc.set_tissue(
                info.tissue,
                {"kind": "run", "paths": [str(info.path)], "source": info.source},
                inlets=info.inlets,
            )
            self.w.form.set_params(info.params)
            self.w.run_panel.seed_spin.setValue(info.seed)
            self.doc.seed = info.seed
            self.doc.set_run_dir(info.path)
            self.w.set_origin(
                info.params.to_dict(), info.seed, info.inlets, finished=info.state == "finished"
            )
            if info.tree is not None:
                self.w.show_tree(info.tree)
            # its cost history, replayed into the live plots as the anneal reported it
            for report in info.history:
                self.w.plots.append(report)
            self.w.plots.redraw_all()
            if info.history:  # the progress bar where the run stopped, not at 0 %
                self.w.run_panel.show_report(info.history[-1])
            self.w.settings.add_recent("run", [str(info.path)])
            self.w.notifier.status(
                f"Run {info.path.name}: {info.state} at step {info.step:,} of {info.steps:,}"
                + ("" if info.state == "finished" else "; Resume run continues it")
            )
            ok = True
        if ok and info.angiogram:
            self._open_run_angiogram(info.angiogram)
        return ok

    def _open_run_angiogram(self, source: str) -> None:
        """The angiogram a reopened run was made beside (params.toml's ``[source]``)."""
        if source == DEMO_ANGIOGRAM:
            with self._guard("Opening the demo's angiogram"):
                name = demo_name_for(self.doc.tissue) or DEMO_NAMES[0]
                self.doc.set_angiogram(load_demo(name).angiogram, None)
        elif Path(source).is_file():
            self.open_angiogram(source, remember=False)
        else:
            self.w.notifier.status(
                f"The run's angiogram {source} is no longer there: File > Open angiogram "
                "opens another"
            )

    # --- sessions ---
    def session(self) -> Session:
        d = self.doc
        return Session(
            tissue=d.tissue_source,
            angiogram=d.angiogram_path,
            root_mm=None if d.root_mm is None else [float(v) for v in d.root_mm],
            inlets=[i.to_dict() for i in d.inlets],
            selected_inlet=d.selected,
            params=d.params.to_dict(),
            seed=int(d.seed),
            run_dir=None if d.run_dir is None else str(d.run_dir),
            runs_folder=self.w.run_panel.folder_edit.text() or None,
            view={"slices": self.w.slices.view_state(), "view3d": self.w.view3d.view_state()},
        )

    def save_session(self, path) -> bool:
        path = Path(path)
        ok = False
        with self._guard(self.words("save_session", "Saving the session")):
            save_session(path, self.session())
            self.w.settings.add_recent("session", [str(path)])
            self.w.notifier.status(f"Session saved to {path}")
            ok = True
        return ok

    def open_session(self, path) -> bool:
        if self._busy("opening a session"):
            return False
        ok = False
        with self._guard(self.words("open_session", "Opening the session")):
            s = load_session(path)
            self.apply_session(s)
            self.w.settings.add_recent("session", [str(path)])
            ok = True
        return ok

    def apply_session(self, s: Session) -> None:
        src = s.tissue or {}
        kind = src.get("kind")
        if kind == "demo":
            if not self.open_demo(src.get("name", DEMO_NAMES[0])):
                return
        elif kind == "run":
            if not self.open_run_dir(src["paths"][0]):
                return
        elif kind is not None:
            prep = None
            if kind in KIND_FILES and any(k in src for k in ("voxel_mm", "hemisphere")):
                prep = TissuePreparation.from_dict(src)  # opened prepared: again so
            if not self.open_tissue(src.get("paths", []), kind=kind, prep=prep):
                return
        if s.angiogram:
            self.open_angiogram(s.angiogram)
        self.w.form.set_params(s.params_object())
        self.w.run_panel.seed_spin.setValue(int(s.seed))
        if s.runs_folder:
            self.w.run_panel.folder_edit.setText(s.runs_folder)
        if self.doc.tissue is not None and (s.inlets or s.root_mm is not None):
            self.doc.undo_stack.clear()
            self.doc.set_inlets(s.inlet_objects(), s.selected_inlet)
        if s.run_dir and kind != "run" and is_run_dir(s.run_dir):
            self.doc.set_run_dir(s.run_dir)
        view = s.view or {}
        if view.get("slices"):
            self.w.slices.restore_view_state(view["slices"])
        if view.get("view3d"):
            self.w.view3d.restore_view_state(view["view3d"])

    # --- any path: recent files, drops, the command line ---
    def open_path(self, path) -> bool:
        p = Path(path)
        if p.is_dir():
            if is_run_dir(p):
                return self.open_run_dir(p)
            self.w.notifier.error(
                f"Opening {p.name}",
                f"{p}: not a run directory (a run's folder holds params.toml); open a run's "
                f"folder with {self.words('open_run', 'File > Open run directory')}",
            )
            return False
        if p.name.endswith(".json"):
            return self.open_session(p)
        return self.open_tissue([p])

    def open_recent(self, entry: dict) -> bool:
        kind, paths = entry["kind"], entry["paths"]
        if kind == "session":
            return self.open_session(paths[0])
        if kind == "run":
            return self.open_run_dir(paths[0])
        if kind == "angiogram":
            return self.open_angiogram(paths[0])
        return self.open_tissue(paths, kind=kind)

    def open_dropped(self, paths) -> bool:
        """Drops: a run folder or a session opens; two images open as grey/white
        probabilities; one image opens as a label map, or as the angiogram when a tissue is
        open and the image is no label map."""
        paths = [Path(p) for p in paths]
        if len(paths) == 1 and (paths[0].is_dir() or paths[0].name.endswith(".json")):
            return self.open_path(paths[0])
        dropped = "Files dropped on the window"
        if len(paths) == 2:
            return self.open_tissue(
                paths, kind="probabilities", action=f"{dropped} (as grey/white probability maps)"
            )
        if len(paths) != 1:
            self.w.notifier.error(
                dropped,
                f"{len(paths)} files: drop one image, two probability maps, a session file or "
                "a run folder",
            )
            return False
        if self.doc.tissue is None:
            return self.open_tissue(paths, action=dropped)
        try:
            tissue = load_tissue(str(paths[0]), kind="labels")
        except SegmentationError:
            return self.open_angiogram(paths[0])
        except USER_ERRORS as e:
            self._report(dropped, e)
            return False
        self.doc.set_tissue(tissue, {"kind": "labels", "paths": [str(paths[0])]})
        self.w.settings.add_recent("labels", [str(paths[0])])
        return True

    # --- dialogs (menus) ---
    def _ask_files(self, title: str, n: int) -> list[str]:
        out = []
        for what in range(n):
            label = title if n == 1 else f"{title}: file {what + 1} of {n}"
            f, _ = QFileDialog.getOpenFileName(
                self.w, label, self.w.settings.last_folder(), IMAGE_FILTER
            )
            if not f:
                return []
            out.append(f)
            self.w.settings.set_last_folder(Path(f).parent)
        return out

    def open_tissue_dialog(self, kind: str) -> None:
        """The File menu's open for ``kind``: its files, then how to prepare them
        (:class:`~.tissue_prep.TissuePrepDialog`; a non-interactive window takes the dialog's
        choices as they stand), read and prepared in a worker."""
        title, files = TISSUE_KINDS[kind]
        chosen = []
        for what in files:
            got = self._ask_files(f"{title}: {what}", 1)
            if not got:
                return
            chosen += got
        dialog = self.prep_dialog()
        dialog.set_files(kind, chosen)
        if self.w.notifier.interactive and dialog.exec() != QDialog.DialogCode.Accepted:
            return
        action = self.words(f"open_{dialog.kind()}", "Opening the tissue")
        try:
            prep = dialog.preparation()
        except USER_ERRORS as e:
            self._report(action, e)
            return
        self.open_prepared(prep, action)

    def open_angiogram_dialog(self) -> None:
        got = self._ask_files("Open angiogram (TOF MRA)", 1)
        if got:
            self.open_angiogram(got[0])

    def open_run_dialog(self) -> None:
        d = QFileDialog.getExistingDirectory(
            self.w, "Open run directory", self.w.settings.runs_folder()
        )
        if d:
            self.open_run_dir(d)

    def open_session_dialog(self) -> None:
        f, _ = QFileDialog.getOpenFileName(
            self.w,
            "Open session",
            self.w.settings.last_folder(),
            f"SAVO sessions (*{SESSION_SUFFIX} *.json)",
        )
        if f:
            self.open_session(f)

    def save_session_dialog(self) -> None:
        f, _ = QFileDialog.getSaveFileName(
            self.w,
            "Save session",
            str(Path(self.w.settings.last_folder()) / f"session{SESSION_SUFFIX}"),
            f"SAVO sessions (*{SESSION_SUFFIX})",
        )
        if f:
            self.save_session(f)
