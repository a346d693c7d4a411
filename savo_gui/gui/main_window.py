"""The main window: slice views and the 3-D view side by side, docks for the run, the
parameters, the live plots and the inspection of the current tree.

The window assembles and wires; the work is elsewhere: :class:`~.document.Document` holds
the state, :class:`~.inputs.InputActions` opens files and sessions,
:class:`~.controller.AnnealController` runs the engine, :class:`~.exports.ExportActions`
writes files through io/analysis, and :class:`~.notifier.Notifier` carries every message.
"""

from __future__ import annotations

import gc
import time
from pathlib import Path

import numpy as np
from PySide6.QtCore import QCoreApplication, QPoint, QRect, QSettings, Qt, QThreadPool, QTimer
from PySide6.QtGui import QImage, QPainter
from PySide6.QtWidgets import (
    QDockWidget,
    QFileDialog,
    QFrame,
    QMainWindow,
    QScrollArea,
    QSplitter,
    QStyle,
    QTabWidget,
    QVBoxLayout,
    QWidget,
)

from savo_gui.core.annealer import Annealer
from savo_gui.model.forest import Forest

from .anneal_worker import AnnealJob
from .controller import AnnealController
from .document import Document
from .exports import ExportActions
from .inlet_table import InletTable
from .inputs import InputActions
from .inspect_panel import InspectPanel
from .menus import build_menus
from .mesh_builder import MeshBuilder, MeshRequest
from .notifier import NO_TREE, USER_ERRORS, Notifier
from .occlusion_actions import OcclusionActions
from .ortho_view import OrthoViewer
from .param_form import ParamForm
from .plots import LivePlots
from .run_panel import RunPanel, format_duration
from .runs import (
    NewRun,
    create_run,
    new_run_path,
    offer_key,
    resume_candidate,
    resume_run,
    run_source,
)
from .runs_panel import ResumeOffer, RunsPanel
from .settings import AppSettings
from .threads import RenderGate
from .tissue_prep import TissueLabel
from .tree_colours import LIVE_INTERVAL_S, MeshRecipe
from .tree_geometry import live_detail, max_live_level, tree_fill_mm2
from .view3d import TreeView3D, next_live_level

__all__ = ["MainWindow", "STILL_BUDGET_MS"]

#: a tree that stays on screen (stopped, paused, finished, opened) is drawn in more detail, one
#: level at a time, only while a render is predicted to take at most this long: every render
#: holds the window (and a rotation renders every frame). Beyond it, View > Draw every vessel.
STILL_BUDGET_MS = 60.0


class MainWindow(QMainWindow):
    """SAVO Studio's window.

    Parameters
    ----------
    settings : QSettings, optional
        Where recent files and folders are remembered (tests pass a temporary one).
    interactive : bool
        False routes every message to :attr:`notifier` without dialogs (tests, scripts).
    """

    def __init__(self, settings: QSettings | None = None, interactive: bool = True):
        super().__init__()
        self.setWindowTitle("SAVO Studio")
        self.resize(1500, 950)
        self.notifier = Notifier(self, interactive=interactive)
        self.settings = AppSettings(settings)
        self.doc = Document(self)
        self.controller = AnnealController(self)
        self.recipe = MeshRecipe(radius_scale=2.0)
        #: the best tree shown (model VascularTree) and its per-node territory/order values
        self.tree = None
        self.tree_values: dict = {}
        self._origin: dict | None = None  # what the open run directory was started with
        self._warned: set[str] = set()
        self._inspect_stale = False
        self._still_tree = None  # the tree being refined for the still view
        self._still_request: MeshRequest | None = None  # its mesh being built, if any
        self._still_forced = False
        self._still_drawing = False  # a still level shown, its render awaited
        self._shown_level: int | None = None
        self._shown_fill = 0.0  # tree_fill_mm2 of the mesh shown
        #: why the still view stopped short of every vessel as a tube ("" once it shows all)
        self.detail_note = ""
        self._level_costs: dict[int, float] = {}  # live detail level -> last render ms
        self._n_live = 0
        self._pending_report = None
        # the progress line is refreshed a few times a second, not for every chunk (with the
        # "qopengl" 3-D view every repaint composites the whole window: ~20 ms on llvmpipe)
        self._progress_timer = QTimer(self)
        self._progress_timer.setInterval(300)
        self._progress_timer.timeout.connect(self._show_progress)
        self._progress_timer.start()
        self._stall_start = None
        self._closing = False  # set once a close is accepted: no new workers from then on

        self.slices = OrthoViewer(self.doc)
        # the live plots' thread draws between the 3-D view's renders (both on the same cores)
        self.render_gate = RenderGate()
        self.view3d = TreeView3D(gate=self.render_gate)
        self.form = ParamForm(self.doc.params)
        self.inlet_table = InletTable(self.doc)
        self.run_panel = RunPanel()
        self.tissue_label = TissueLabel(self.doc)  # the tissue a run anneals, as prepared
        self.run_panel.folder_edit.setText(self.settings.runs_folder())
        self.plots = LivePlots(gate=self.render_gate)
        self.inspect = InspectPanel(self.notifier)
        self.meshes = MeshBuilder(self.recipe, gate=self.render_gate, parent=self)
        self.runs_panel = RunsPanel(self.notifier, self._run_sources, self._run_in_use)
        self.resume_offer = ResumeOffer()
        self._offer_made = False  # the offer to resume a run is made once, at launch
        self.inputs = InputActions(self)
        self.exports = ExportActions(self)
        self.occlusion = OcclusionActions(self)  # Run > What if an inlet is blocked
        self._build_layout()
        build_menus(self)
        self._connect()
        self.setAcceptDrops(True)
        self._update_start()
        # the size, place and dock layout of the last window closed (saved by closeEvent);
        # the first time, wide enough for the docks' contents and the views, within the screen
        if not self.settings.restore_window(self):
            self._fit_to_contents()
        self.runs_panel.refresh()  # its first reading also decides the offer to resume

    # --- layout ---
    def _build_layout(self) -> None:
        split = QSplitter(Qt.Orientation.Horizontal)
        split.addWidget(self.slices)
        split.addWidget(self.view3d)
        split.setSizes([800, 700])
        central = QWidget()
        stack = QVBoxLayout(central)
        stack.setContentsMargins(0, 0, 0, 0)
        stack.addWidget(self.resume_offer)
        stack.addWidget(split, 1)
        self.setCentralWidget(central)
        left = QWidget()
        col = QVBoxLayout(left)
        col.setContentsMargins(0, 0, 0, 0)
        col.addWidget(self.tissue_label)
        col.addWidget(self.run_panel)
        col.addWidget(self.inlet_table)
        col.addWidget(self.form, 1)
        # the progress line grows as a run goes (steps, rate, ETA, temperature): it wraps
        # instead of widening the dock (and with it the window)
        self.run_panel.rate_label.setWordWrap(True)
        self.run_dock = self._dock("Run and parameters", left, Qt.DockWidgetArea.LeftDockWidgetArea)
        self.tabs = QTabWidget()
        self.tabs.addTab(self.plots, "Live plots")
        self.tabs.addTab(self.inspect, "Inspect")
        self.plots_dock = self._dock("Anneal", self.tabs, Qt.DockWidgetArea.RightDockWidgetArea)
        self.runs_dock = self._dock("Runs", self.runs_panel, Qt.DockWidgetArea.RightDockWidgetArea)
        self.tabifyDockWidget(self.plots_dock, self.runs_dock)
        self.plots_dock.raise_()
        # the docks open as wide as their contents need (the scroll areas would let them
        # open narrower); the user may narrow them later, and the contents then scroll
        bar = self.style().pixelMetric(QStyle.PixelMetric.PM_ScrollBarExtent)
        docks = (self.run_dock, self.plots_dock)
        widths = [d.widget().widget().minimumSizeHint().width() + bar + 4 for d in docks]
        self._dock_widths = widths
        self.resizeDocks(list(docks), widths, Qt.Orientation.Horizontal)
        self.statusBar().addPermanentWidget(self.view3d.detail_label)
        self.statusBar().showMessage("Open a tissue or the demo (File menu) to begin")

    def _fit_to_contents(self) -> None:
        """The first window: as wide as the docks' contents plus the views need (so no
        control is cut off and nothing scrolls), but never wider or taller than the screen."""
        want = sum(self._dock_widths) + self.centralWidget().minimumSizeHint().width() + 24
        w, h = max(self.width(), want), self.height()
        screen = self.screen()
        if screen is not None:
            avail = screen.availableGeometry()
            w, h = min(w, avail.width()), min(h, avail.height())
        self.resize(w, h)
        docks = [self.run_dock, self.plots_dock]
        self.resizeDocks(docks, self._dock_widths, Qt.Orientation.Horizontal)

    def _dock(self, title: str, widget: QWidget, area) -> QDockWidget:
        """A dock holding ``widget`` in a scroll area: what the dock shows (a progress line,
        a table, a tab opened for the first time) can never make the dock, and so the window,
        wider or taller than the user made it; content wider than the dock scrolls."""
        scroll = QScrollArea()
        scroll.setObjectName(f"{title.replace(' ', '_')}_scroll")
        scroll.setWidgetResizable(True)
        scroll.setFrameShape(QFrame.Shape.NoFrame)
        scroll.setWidget(widget)
        d = QDockWidget(title, self)
        d.setObjectName(title.replace(" ", "_"))
        d.setWidget(scroll)
        self.addDockWidget(area, d)
        return d

    def _connect(self) -> None:
        self.notifier.statusMessage.connect(self._show_status)
        self.slices.status.connect(self.notifier.status)
        self.slices.slicesMoved.connect(self.view3d.set_slice_planes)
        self.doc.tissueChanged.connect(self._on_tissue)
        self.doc.inletsChanged.connect(self._on_root)
        self.inlet_table.chosen.connect(self.slices.show_inlet)
        self.inlet_table.addRequested.connect(self.slices.arm_add)
        self.doc.runDirChanged.connect(self._update_start)
        self.form.paramsChanged.connect(self._on_params)
        self.form.paramsCommitted.connect(self.doc.push_params)
        self.doc.paramsChanged.connect(self._on_doc_params)
        self.form.validityChanged.connect(self._update_start)
        self.run_panel.startRequested.connect(self.start_run)
        self.run_panel.pauseRequested.connect(self.controller.pause)
        self.run_panel.resumeRequested.connect(self.controller.resume)
        self.run_panel.stopRequested.connect(self.controller.stop)
        self.run_panel.browseRequested.connect(self._browse_runs_folder)
        self.run_panel.seed_spin.valueChanged.connect(self._on_seed)
        self.controller.stateChanged.connect(self._on_state)
        self.controller.updated.connect(self._on_update)
        self.controller.failed.connect(self._on_failed)
        self.view3d.screenshotRequested.connect(self.exports.screenshot_dialog)
        self.view3d.radiusScaleChanged.connect(self._on_radius_scale)
        self.inspect.refreshRequested.connect(self.analyse_current_tree)
        self.tabs.currentChanged.connect(self._on_tab)
        self.meshes.built.connect(self._on_mesh)
        self.meshes.failed.connect(self.notifier.status)
        self.doc.runDirChanged.connect(self._remember_run)
        self.run_panel.folder_edit.editingFinished.connect(self.runs_panel.refresh_soon)
        self.runs_panel.openRequested.connect(self.inputs.open_run_dir)
        self.runs_panel.resumeRequested.connect(self.resume_run_dir)
        self.runs_panel.deleted.connect(self._on_runs_deleted)
        self.runs_panel.scanned.connect(self._on_runs_scanned)
        self.resume_offer.resumeRequested.connect(self.resume_run_dir)
        self.resume_offer.openRequested.connect(self.inputs.open_run_dir)
        self.resume_offer.declined.connect(self._on_offer_declined)
        self.controller.stateChanged.connect(self.occlusion.on_state)
        self.doc.runDirChanged.connect(self.occlusion.refresh)
        self.doc.tissueChanged.connect(self.occlusion.dismiss)
        self.runs_panel.table.selectionModel().selectionChanged.connect(self.occlusion.refresh)
        self.runs_panel.scanned.connect(self.occlusion.refresh)

    def _show_status(self, text: str) -> None:
        self.statusBar().showMessage(text, 15000)

    # --- document changes ---
    def _on_tissue(self) -> None:
        t = self.doc.tissue
        self.tree = None
        self.tree_values = {}
        self.slices.set_tree(None)
        self.plots.clear()
        self.inspect.clear()
        if t is not None:
            self.view3d.set_tissue(t)
            self.setWindowTitle(f"SAVO Studio - {t.name}")
            self.notifier.status(t.summary())
        self._update_start()

    def _on_root(self) -> None:
        # what the root's place means is the line under the slice views (OrthoViewer)
        self.view3d.set_inlets(self.doc.inlets, self.doc.selected)
        self._update_start()

    def _on_params(self, params) -> None:
        if params.to_dict() != self.doc.params.to_dict():
            self.doc.set_params(params)
        self._update_start()

    def _on_doc_params(self) -> None:
        """The document's parameters changed (an undo or redo among others): the form shows
        them."""
        shown = self.form.params()
        if shown is None or shown.to_dict() != self.doc.params.to_dict():
            self.form.set_params(self.doc.params)
        self._update_start()

    def _on_seed(self, seed: int) -> None:
        self.doc.seed = int(seed)
        self._update_start()

    def _on_radius_scale(self, scale: float) -> None:
        self.recipe.radius_scale = float(scale)
        if self.tree is not None and not self.controller.active:
            self._show_still(self.tree)

    # --- starting and resuming ---
    def resumable(self) -> bool:
        """Whether Start continues the open run directory (same tissue, root, params, seed)."""
        o = self._origin
        if o is None or self.doc.run_dir is None or o.get("finished"):
            return False
        return (
            o["params"] == self.doc.params.to_dict()
            and o["seed"] == self.doc.seed
            and o["inlets"] == self.doc.inlets
        )

    def _why_not(self) -> str:
        if self.doc.tissue is None:
            return "open a tissue or the demo (File menu)"
        if self.doc.root_mm is None:
            return "click in a slice view to set the root"
        why = self.doc.start_refusal()
        if why:
            return why
        if not self.form.valid:
            return "fix the marked parameters"
        return ""

    def _update_start(self, *_args) -> None:
        why = self._why_not()
        self.run_panel.set_state(
            self.controller.state,
            can_start=not why,
            why=why,
            resumable=self.resumable(),
            estimate=self._estimate(),
        )
        # the parameters of a run under way cannot change: the form waits for the next run
        self.form.setEnabled(not self.controller.active)
        self.inlet_table.set_locked(self.controller.active)  # nor its inlets
        self.slices.set_inlets_locked(self.controller.active)
        self.form.setToolTip(
            "The parameters of the run under way; stop it to change them for the next run"
            if self.controller.active
            else ""
        )
        # the Run menu is enabled as the buttons are, in every state
        panel = self.run_panel
        for key, button in (
            ("start", panel.start_button),
            ("pause", panel.pause_button),
            ("resume", panel.resume_button),
            ("stop", panel.stop_button),
        ):
            self.menu_actions[key].setEnabled(button.isEnabled())
        self.menu_actions["occlude"].setEnabled(not self.occlusion.available())

    def _estimate(self) -> str:
        """How long a new run of the form's parameters would take at the steps/s of the last
        run here (a rough guide: the rate depends on the terminals, the preset and the
        machine's load; the last run's terminal count is named)."""
        last = self.settings.last_rate()
        if last is None or last[0] <= 0:
            return ""
        rate, n_end = last
        seconds = self.doc.params.steps / rate
        return (
            f"About {format_duration(seconds)} for {self.doc.params.steps:,} steps at the last "
            f"run's {rate:,.0f} steps/s ({n_end:,} terminals)"
        )

    def start_run(self) -> None:
        why = self._why_not()
        if why:
            self.notifier.status(f"Cannot start: {why}")
            return
        if self.controller.active:
            return
        # every object alive now (Qt, VTK, matplotlib, numba and the volumes) to the permanent
        # generation: a full garbage collection during the run, which holds the GIL and so
        # every Python thread, then walks only what the run made (one of the whole heap took
        # 86 ms as the anneal started: docs/gui.md)
        gc.freeze()
        if self.resumable():
            path = Path(self.doc.run_dir)
            job = AnnealJob(make_run=_ResumeRun(path), live=self.recipe, gate=self.render_gate)
            self.notifier.status(f"Resuming {path}")
        else:
            folder = Path(self.run_panel.folder_edit.text() or self.settings.runs_folder())
            self.settings.set_runs_folder(folder)
            out = new_run_path(folder, self.doc.tissue.name, self.doc.params.n_end)
            self._origin = {
                "params": self.doc.params.to_dict(),
                "seed": self.doc.seed,
                "inlets": self.doc.inlets,
            }
            job = AnnealJob(
                make_run=NewRun(
                    out,
                    self.doc.tissue,
                    self.doc.inlets,
                    self.doc.params,
                    self.doc.seed,
                    run_source(
                        self.doc.tissue,
                        self.doc.angiogram,
                        self.doc.angiogram_path,
                        self.doc.tissue_source,
                    ),
                ),  # fmt: skip
                live=self.recipe,
                gate=self.render_gate,
            )
            self.plots.clear()
            self.notifier.status(f"Starting a run in {out}")
        self._start_job(job)

    def launch(self, make_run, status: str) -> None:
        """Start another kind of run (``make_run()`` -> (annealer, run directory), called in
        the worker: the what-if of an occlusion) in the window's run loop."""
        if self.controller.active:
            return
        gc.freeze()  # as start_run
        self._origin = None  # not the document's run: Start makes a new one
        self.plots.clear()
        self.notifier.status(status)
        self._start_job(AnnealJob(make_run=make_run, live=self.recipe, gate=self.render_gate))

    def _start_job(self, job: AnnealJob) -> None:
        self._warned.clear()
        # the Inspect tab held the previous tree's results: gone, and the tree with them
        self.tree, self.tree_values = None, {}
        self._inspect_stale = False
        self.inspect.clear(
            "A run is under way: its tree is analysed when it stops (or press Analyse current tree)"
        )
        # the live view starts at its coarsest detail and refines while renders stay within
        # budget: a first render of every vessel of a random tree would hold the window
        if self.recipe is not None:
            self.recipe.live_level = max_live_level(self.doc.params.n_end)
        self._shown_level = None
        self._level_costs.clear()
        self._n_live = 0
        self._still_tree = self._still_request = None
        self.meshes.cancel()
        self.resume_offer.withdraw()
        self.controller.start(job)

    def _browse_runs_folder(self) -> None:
        d = QFileDialog.getExistingDirectory(
            self, "Folder for run directories", self.run_panel.folder_edit.text()
        )
        if d:
            self.run_panel.folder_edit.setText(d)
            self.settings.set_runs_folder(d)

    # --- runs: the Runs panel, recent runs, the offer to resume at launch ---
    def _run_sources(self) -> tuple[str, list[str]]:
        """What the Runs panel lists: the runs folder and the recently opened runs."""
        return self.run_panel.folder_edit.text() or self.settings.runs_folder(), [
            *self.settings.recent_runs(),
            *([self.settings.last_run()] if self.settings.last_run() else []),
        ]

    def _run_in_use(self, path) -> bool:
        return (
            self.controller.active
            and self.doc.run_dir is not None
            and Path(path).resolve() == Path(self.doc.run_dir).resolve()
        )

    def _remember_run(self) -> None:
        """A run started or opened goes to File > Recent and is the last run (offered to
        resume at the next launch if it is left stopped)."""
        run = self.doc.run_dir
        if run is None:
            return
        self.settings.add_recent("run", [run], remember_folder=False)
        self.settings.set_last_run(run)
        offered = self.resume_offer.run
        if offered is not None and offered.path.resolve() == Path(run).resolve():
            self.resume_offer.withdraw()
        self.runs_panel.refresh_soon()

    def resume_run_dir(self, path) -> bool:
        """Reopen the run directory ``path`` and continue it from its last checkpoint."""
        if not self.inputs.open_run_dir(path):
            return False
        if not self.resumable():
            self.notifier.status(f"{Path(path).name} cannot be resumed: it is finished")
            return False
        self.start_run()
        return True

    def _on_runs_scanned(self, runs: list) -> None:
        if self._offer_made:
            return
        self._offer_made = True
        last = self.settings.last_run()
        run = resume_candidate(runs, last, self.settings.declined_offer())
        if run is None or self.controller.active or self.doc.run_dir is not None:
            return
        is_last = bool(last) and run.path.resolve() == Path(last).resolve()
        self.notifier.status(self.resume_offer.offer(run, last_session=is_last))

    def _on_offer_declined(self, run) -> None:
        self.settings.set_declined_offer(offer_key(run))

    def _on_runs_deleted(self, paths: list) -> None:
        gone = {Path(p).resolve() for p in paths}
        if self.doc.run_dir is not None and Path(self.doc.run_dir).resolve() in gone:
            self._origin = None
            self.doc.set_run_dir(None)

    # --- the running anneal ---
    def _on_state(self, state: str) -> None:
        rep = self.controller.last_report
        if state in ("stopped", "finished") and rep is not None and rep.steps_per_second > 0:
            n_end = int(getattr(rep, "n_end", 0) or self.doc.params.n_end)
            self.settings.set_last_rate(self.run_panel.rate or rep.steps_per_second, n_end)
        self._update_start()
        self.runs_panel.refresh_soon()
        if state == "paused":
            self.notifier.status("Paused")
            if self.tree is not None:
                self._show_still(self.tree)
        elif state == "stopped":
            self.notifier.status("Stopped; the run directory holds a checkpoint to resume from")
        elif state == "finished":
            self.notifier.status("Finished")
            if self._origin is not None:
                self._origin["finished"] = True
            self._update_start()

    def _on_update(self, upd) -> None:
        if upd.run_dir is not None and self.doc.run_dir != Path(upd.run_dir):
            self.doc.set_run_dir(upd.run_dir)
        if upd.report is not None:
            self.plots.append(upd.report)
            self._pending_report = upd.report  # shown by the progress timer
        if upd.tree is not None:
            self.tree = upd.tree
            if upd.phase == "running" and self.recipe is not None:
                # built on another core (MeshBuilder); shown by _on_mesh
                self.meshes.submit(MeshRequest(upd.tree, self.recipe.live_level, "live"))
        for note in upd.notes:
            key = note.split(" failed")[0]
            if key in self._warned:
                self.notifier.status(note)
            else:
                self._warned.add(key)
                self.notifier.warning("Saving the run", note)
        if upd.phase in ("stopped", "finished"):
            self._show_progress()
            self.plots.show_final(upd.cost, upd.tree)
            if upd.tree is not None:
                self._show_still(upd.tree)
            self._tree_settled()
            if not upd.saved:
                self.notifier.warning(
                    "The run is not saved",
                    "The last checkpoint could not be written, so the run directory may be "
                    "behind. The anneal is kept in memory: use File > Save run as... to "
                    "write it to another folder.",
                )

    # --- the tree's meshes (built by self.meshes, shown here) ---
    def _on_mesh(self, req: MeshRequest) -> None:
        if self._closing:
            return
        if req.purpose == "live":
            self._on_live_mesh(req)
        elif req is self._still_request:
            self._still_request = None
            self._on_still_mesh(req)

    def _on_live_mesh(self, req: MeshRequest) -> None:
        if self.controller.state != "running" or self._still_tree is not None:
            return  # the run paused or ended meanwhile: the still view has the tree now
        level = req.level
        if self._shown_level is not None and level is not None:
            # keep the live view within its render budget (the next request reads this)
            self._n_live += 1
            if self._n_live % 40 == 0:  # the tree has changed: costs measured anew
                self._level_costs.clear()
            self.recipe.live_level = next_live_level(
                self._shown_level,
                self.view3d.tree_render_ms,
                self.view3d.tree_budget_ms,
                max_live_level(self.doc.params.n_end),
                self._level_costs,
            )
            self.recipe.min_interval_s = max(LIVE_INTERVAL_S, 4e-3 * self.view3d.last_render_ms)
        self._show_mesh(req)

    def _show_mesh(self, req: MeshRequest, on_drawn=None) -> None:
        self._shown_level = req.level
        self._shown_fill = float(req.extras.get("fill_mm2", 0.0))
        self.tree_values = req.extras
        self.slices.set_tree(req.tree, req.extras.get("territory"))
        self.view3d.show_detail(req.level)
        self.view3d.set_tree_mesh(req.mesh, on_drawn=on_drawn)

    def _show_still(self, tree) -> None:
        """Show ``tree`` to stay (stopped, paused, finished, opened): from the detail on screen
        (or the coarsest) one level finer at a time, each built off the GUI thread and shown
        only if its render is predicted within :data:`STILL_BUDGET_MS`, down to every vessel
        as a tube."""
        self._still_tree = tree
        self.detail_note = ""
        if self._shown_level is None or self.view3d._tree.n_cells == 0:
            # nothing measured yet: the coarsest first
            self._request_still(max_live_level(max(tree.n_terminals_total, 1)))
        else:
            self._request_still(_finer(self._shown_level))

    def _request_still(self, level, forced: bool = False) -> None:
        self._still_forced = forced
        if isinstance(level, str):  # "none": every vessel is drawn as a tube already
            self._still_request = None
            self.detail_note = ""
            return
        self._still_request = MeshRequest(self._still_tree, level, "still")
        self.meshes.submit(self._still_request)

    def _predicted_ms(self, fill: float) -> float:
        base = self.view3d.base_render_ms or 0.0
        if self._shown_fill <= 0 or self.view3d._tree.n_cells == 0:
            return 0.0  # nothing shown to scale from: the coarsest level is always drawn
        return base + self.view3d.tree_render_ms * fill / self._shown_fill

    def _within_still_budget(self, predicted_ms: float) -> bool:
        """Whether a render predicted to take ``predicted_ms`` may be shown: within
        :data:`STILL_BUDGET_MS`, or its tree part within half of it where the bare scene
        alone takes more than half (a loaded machine: the tree still gets some detail)."""
        base = self.view3d.base_render_ms or 0.0
        return predicted_ms - base <= max(STILL_BUDGET_MS - base, 0.5 * STILL_BUDGET_MS)

    def _full_ms(self) -> float:
        """The predicted render time of the still tree with every vessel as a tube."""
        return self._predicted_ms(tree_fill_mm2(self._still_tree, self.recipe.radius_scale))

    def _on_still_mesh(self, req: MeshRequest) -> None:
        fill = float(req.extras.get("fill_mm2", 0.0))
        predicted = self._predicted_ms(fill)
        if not self._within_still_budget(predicted) and not self._still_forced:
            hide = live_detail(self._shown_level)[1] if self._shown_level is not None else 0
            self.detail_note = (
                f"3-D: vessels feeding more than {hide} terminals"
                if self._shown_level
                else "3-D: the thinnest vessels as lines"
            ) + (
                f" (every vessel as a tube would take about {self._full_ms() / 1e3:.1f} s a "
                "frame: View > Draw every vessel)"
            )
            self.view3d.detail_label.setText(self.detail_note)
            return
        self._still_drawing = True
        self._show_mesh(req, on_drawn=self._on_still_drawn)

    def _on_still_drawn(self) -> None:
        self._still_drawing = False
        if not self._closing and self._still_tree is not None and not self._still_forced:
            self._request_still(_finer(self._shown_level))

    def draw_every_vessel(self) -> None:
        """View > Draw every vessel: every vessel as a tube, however long it takes to draw."""
        if self.tree is None:
            self.notifier.status(NO_TREE)
            return
        if self.controller.state == "running":
            self.notifier.status("Pause or stop the anneal first (the live view draws less)")
            return
        self._still_tree = self.tree
        self._request_still(None, forced=True)

    @property
    def detail_settled(self) -> bool:
        """Whether the still view has stopped refining (tests, screenshots)."""
        return self._still_request is None and not self._still_drawing and self.meshes.idle

    def _show_progress(self) -> None:
        if self._pending_report is not None:
            self.run_panel.show_report(self._pending_report)
            self._pending_report = None

    def _on_failed(self, exc: Exception) -> None:
        self.notifier.user_error("The anneal could not run", exc)
        self._update_start()

    def save_run_as(self, folder) -> Path | None:
        """Write the kept annealer (after a failed save) to a new run directory."""
        ann: Annealer | None = self.controller.annealer
        if ann is None:
            self.notifier.status("No unsaved anneal to write")
            return None
        try:
            out = new_run_path(Path(folder), self.doc.tissue.name, ann.params.n_end)
            source = run_source(
                self.doc.tissue, self.doc.angiogram, self.doc.angiogram_path, self.doc.tissue_source
            )
            rd = create_run(out, ann.tissue, ann.params, ann.seed, source, inlets=ann.inlets)
            rd.finish(ann)
        except USER_ERRORS as e:
            self.notifier.user_error("Saving the run", e)
            return None
        self.doc.set_run_dir(out)
        self.notifier.status(f"Run saved to {out}")
        return out

    # --- tree shown without a run (opened run directories) ---
    def show_tree(self, tree) -> None:
        self.tree = tree
        self._shown_level = None
        self._shown_fill = 0.0  # another tree: its coarsest level is drawn, whatever the last cost
        self._show_still(tree)
        self._tree_settled()

    def _tree_settled(self) -> None:
        """A tree that will stay a while (stopped, finished, opened): inspect it, now if the
        Inspect tab is showing, else when it is next shown (the analysis takes seconds)."""
        self._inspect_stale = True
        if self.tabs.currentWidget() is self.inspect and not self._closing:
            self.analyse_current_tree()

    def _on_tab(self, index: int) -> None:
        if self.tabs.widget(index) is self.inspect and self._inspect_stale:
            self.analyse_current_tree()

    def analyse_current_tree(self) -> None:
        """Fill the Inspect tab for the tree shown (in a worker thread)."""
        if self.tree is None:
            self.notifier.status(NO_TREE)
            return
        self._inspect_stale = False
        tree = self.tree
        if isinstance(tree, Forest):  # the morphometry is per tree: the selected inlet's
            k = min(self.doc.selected or 0, tree.n_inlets - 1)
            if tree.n_inlets > 1:
                self.notifier.status(f"Inspect: the tree of inlet {tree.inlets[k].name}")
            tree = tree.trees[k]
        self.inspect.show_tree(tree, self.doc.tissue, self.doc.params, self.doc.seed)

    def set_origin(self, params: dict, seed: int, inlets, finished: bool) -> None:
        self._origin = {
            "params": params,
            "seed": seed,
            "inlets": tuple(inlets),
            "finished": finished,
        }
        self._update_start()

    # --- closing ---
    def grab_window(self):
        """The whole window as a QPixmap, the 3-D view included: ``QWidget.grab()`` paints the
        widgets, and the 3-D view's native window is drawn by VTK, not by Qt, so its picture
        is the view's own screenshot laid over its place."""
        pix = self.grab()
        plotter = self.view3d.plotter.interactor
        if plotter.isVisible():
            img = self.view3d.screenshot()
            h, w, _ = img.shape
            q = QImage(np.ascontiguousarray(img).data, w, h, 3 * w, QImage.Format.Format_RGB888)
            target = QRect(plotter.mapTo(self, QPoint(0, 0)), plotter.size())
            painter = QPainter(pix)
            painter.drawImage(target, q)
            painter.end()
        return pix

    def closeEvent(self, event):
        if self._closing:
            super().closeEvent(event)
            return
        if self.controller.active:
            if not self.notifier.ask(
                "Quit while annealing?",
                "An anneal is running. Stop it (a checkpoint is saved to the run directory, so "
                "reopening it resumes here) and quit?",
            ):
                event.ignore()
                return
        # from here on nothing new starts: the stopped run's last update must not start an
        # analysis of its tree (Inspect tab) or a full-detail mesh in a worker
        self._closing = True
        self.inspect.shutdown()
        self.exports.shutdown()  # Export all stops after its current file; POV-Ray is stopped
        self.runs_panel.shutdown()
        self.occlusion.shutdown()
        if self.controller.active:
            self.controller.stop()
            t0 = time.perf_counter()
            if not self.controller.wait(60.0):
                self.controller.abort()
                self.controller.wait(10.0)
            self.notifier.status(f"Stopped in {time.perf_counter() - t0:.1f} s")
        self._await_workers()
        self.meshes.stop()
        self._progress_timer.stop()
        self.settings.save_window(self)
        self.settings.sync()
        self.plots.shutdown()
        self.view3d.close_plotter()
        super().closeEvent(event)

    def _await_workers(self, timeout_s: float = 30.0) -> None:
        """Wait until no worker this window started still runs (the anneal's pool, and the
        analysis and mesh workers in Qt's global pool).

        A worker still running when the application ends emits from a deleted object: as the
        QApplication goes, PySide deletes every QObject Python owns (a superqt worker's
        signals among them) before it waits for the pools, and superqt then prints
        ``RuntimeError: Signal source has been deleted`` twice (``returned``, ``errored``).
        """
        self.controller.pool.waitForDone(int(1000 * timeout_s))
        QThreadPool.globalInstance().waitForDone(int(1000 * timeout_s))
        QCoreApplication.processEvents()  # their last queued signals, here and now

    # --- drag and drop ---
    def dragEnterEvent(self, e):
        if e.mimeData().hasUrls():
            e.acceptProposedAction()

    def dropEvent(self, e):
        paths = [u.toLocalFile() for u in e.mimeData().urls() if u.isLocalFile()]
        if paths:
            self.inputs.open_dropped(paths)
            e.acceptProposedAction()


def _finer(level):
    """The next finer detail: live levels down to 0 (the thinnest as lines), then None
    (every vessel as a tube), then "none" (nothing finer)."""
    if level is None:
        return "none"
    return None if level <= 0 else level - 1


class _ResumeRun:
    """Reopens a run directory and resumes its annealer (called in the worker thread)."""

    def __init__(self, path):
        self.path = Path(path)

    def __call__(self):
        return resume_run(self.path)
