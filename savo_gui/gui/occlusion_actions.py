"""Run > What if an inlet is blocked... and Run > Show the territory shift: the window's side of
a what-if occlusion (issue 17).

The run it applies to is the one selected in the Runs panel, else the open one
(:meth:`OcclusionActions.target`). Starting asks :class:`~.occlusion_dialog.OcclusionDialog`,
then hands the window an ordinary :class:`~.anneal_worker.AnnealJob` whose ``make_run`` (in
the worker thread) is :func:`savo_gui.io.occlusion.prepare` and the run service's
:func:`~savo_gui.io.rundir.open_annealer`: the live 3-D view, the progress line, the plots,
Pause, Stop and Resume treat the new run as any run. When an occluded run finishes (started
here or resumed later) the territory shift is written and gathered in a worker
(:func:`~.occlusion_view.compute_shift`) and shown in :class:`~.occlusion_view.BeforeAfterView`,
the shifted tissue also in the 3-D view.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PySide6.QtCore import QObject, Signal
from superqt.utils import create_worker

from savo_gui.core.params import ParamError
from savo_gui.core.tissue import TissueError
from savo_gui.io.occlusion import prepare
from savo_gui.io.rundir import (
    RunDirectory,
    RunDirError,
    disk_error,
    open_annealer,
    read_run_inlets,
    read_run_params,
)
from savo_gui.model.forest import Inlet, InletError

from .anneal_worker import AnnealFailed
from .occlusion_dialog import OcclusionDialog, OcclusionRequest, occlusion_refusal
from .occlusion_view import BeforeAfterView, ShiftResult, compute_shift, shift_actors

__all__ = ["OcclusionActions", "OccludedRun", "occluded_source"]

#: the 3-D view's actors of a shown territory shift
SHIFT_ACTOR, FOREST_ACTOR = "territory_shift", "occlusion_forest"


def occluded_source(run) -> dict | None:
    """``[source]`` of ``run`` if it is a what-if occlusion of another run, else None."""
    if run is None:
        return None
    try:
        source = read_run_params(run)[2]
    except RunDirError:
        return None
    return source if source.get("occluded_from") else None


class OccludedRun:
    """Makes the occluded run directory and its annealer (called in the worker thread)."""

    def __init__(self, request: OcclusionRequest):
        self.request = request

    def __call__(self):
        r = self.request
        try:
            r.out.parent.mkdir(parents=True, exist_ok=True)
            run = RunDirectory.open(r.run)
            rd = prepare(run, r.inlet, r.out, r.flow_ml_per_min, r.steps)
            return open_annealer(rd), rd
        except (ParamError, RunDirError, TissueError, InletError) as e:
            raise AnnealFailed(f"the what-if run could not start: {e}") from e
        except OSError as e:
            raise AnnealFailed(str(disk_error(e, Path(e.filename or r.out)))) from e


class OcclusionActions(QObject):
    """The what-if occlusion's menu actions, worker and views, for ``window``."""

    #: the before/after view was shown (tests, screenshots)
    shown = Signal(object)  # BeforeAfterView

    def __init__(self, window):
        super().__init__(window)
        self.w = window
        self.dialog: OcclusionDialog | None = None
        self.view: BeforeAfterView | None = None
        self.result: ShiftResult | None = None
        self._worker = None
        self._closing = False

    @property
    def busy(self) -> bool:
        """Whether the territory shift is being gathered (its worker not yet done)."""
        return self._worker is not None

    # --- which run, and whether the menu offers it ---
    def available(self) -> str:
        """Why Run > What if an inlet is blocked cannot start now ("" when it can)."""
        if self.w.controller.active:
            return "Stop the anneal first"
        return occlusion_refusal(self.target())

    def target(self) -> Path | None:
        """The run selected in the Runs panel (one), else the open run directory."""
        sel = self.w.runs_panel.selected_paths()
        if len(sel) == 1:
            return sel[0]
        return None if self.w.doc.run_dir is None else Path(self.w.doc.run_dir)

    def refresh(self, *_args) -> None:
        """Enable the menu actions for :meth:`target`, their tooltips saying why not."""
        acts = getattr(self.w, "menu_actions", {})
        run = self.target()
        occlude = acts.get("occlude")
        if occlude is not None:
            why = self.available()
            occlude.setEnabled(not why)
            occlude.setToolTip(why or f"Block an inlet of {run.name} and anneal again")
            occlude.setStatusTip(occlude.toolTip())
        shift = acts.get("territory_shift")
        if shift is not None:
            source = occluded_source(run)
            ok = source is not None and not self.busy and not self.w.controller.active
            shift.setEnabled(ok)
            shift.setToolTip(
                f"The territories of {Path(source['occluded_from']).name} and of {run.name} "
                "side by side"
                if source is not None
                else "Select (Runs panel) or open a what-if run made by Run > What if an "
                "inlet is blocked"
            )

    # --- the dialog ---
    def open_dialog(self) -> OcclusionDialog | None:
        """Run > What if an inlet is blocked...: the dialog (non-blocking); OK starts."""
        run = self.target()
        if run is None:
            self.w.notifier.status(occlusion_refusal(None))
            return None
        if self.dialog is not None:
            self.dialog.close()
        self.dialog = OcclusionDialog(run, self.w.settings.last_rate(), self.w)
        self.dialog.accepted.connect(self._on_accepted)
        self.dialog.open()
        return self.dialog

    def _on_accepted(self) -> None:
        req = self.dialog.request() if self.dialog is not None else None
        if req is not None:
            self.start(req)

    # --- the run ---
    def start(self, req: OcclusionRequest) -> bool:
        """Anneal the occluded forest as the window's run (prepared in the worker)."""
        w = self.w
        if w.controller.active:
            w.notifier.status("Stop the anneal before starting a what-if run")
            return False
        why = occlusion_refusal(req.run)
        if why:
            w.notifier.error("What if an inlet is blocked", why)
            return False
        try:
            rd = RunDirectory.open(req.run)
            inlets = read_run_inlets(req.run)
        except (RunDirError, OSError, ValueError) as e:
            w.notifier.user_error("What if an inlet is blocked", e)
            return False
        # the inlets the new run will have (io.occlusion.occluded_start): the blocked one gone,
        # a reduced one prescribed at its new flow (rounded to terminals by the engine)
        left = [
            Inlet(i.name, i.xyz_mm, "prescribed", req.flow_ml_per_min) if i.name == req.inlet else i
            for i in inlets
            if i.name != req.inlet or req.flow_ml_per_min
        ]
        params = rd.params.replace(steps=int(req.steps))
        # the window shows the run's tissue, parameters and seed: Start resumes the new run
        # after a Stop, as any run
        same = w.doc.tissue is not None and (
            w.doc.tissue.shape == rd.tissue.shape
            and np.array_equal(w.doc.tissue.labels, rd.tissue.labels)
        )
        if not same:
            w.doc.set_tissue(rd.tissue, {"kind": "run", "paths": [str(req.out)]}, inlets=left)
            if rd.source.get("angiogram"):
                w.inputs._open_run_angiogram(rd.source["angiogram"])
        else:
            w.doc.set_inlets(left)
        w.form.set_params(params)
        w.doc.set_params(params)
        w.run_panel.seed_spin.setValue(int(rd.seed))
        w.doc.seed = int(rd.seed)
        what = "blocked" if not req.flow_ml_per_min else f"at {req.flow_ml_per_min:g} ml/min"
        w.launch(
            OccludedRun(req), f"What if {req.inlet} is {what}: annealing the forest in {req.out}"
        )
        # after a Stop, Start resumes the new run (its parameters, seed and inlets are shown)
        w.set_origin(params.to_dict(), int(rd.seed), left, finished=False)
        return True

    def dismiss(self, *_args) -> None:
        """Close the before/after view and take its overlay off the 3-D view (another tissue
        was opened, or another run started: the shift no longer belongs to what is shown)."""
        if self.view is not None:
            self.view.close()
            self.view = None
        if self.result is not None:
            self.show_in_3d(False)

    def on_state(self, state: str) -> None:
        """An occluded run that finishes (here or resumed later): its territory shift."""
        self.refresh()
        if state == "running" and occluded_source(self.w.doc.run_dir) is None:
            self.dismiss()  # an ordinary run started: the old shift is not about it
        if state == "finished" and not self._closing:
            run = self.w.doc.run_dir
            if occluded_source(run) is not None:
                self.show_shift(run)

    # --- the territory shift ---
    def show_target_shift(self) -> bool:
        """Run > Show the territory shift: of the selected (or open) what-if run."""
        return self.show_shift(self.target())

    def show_shift(self, after_run=None) -> bool:
        """Write and show the territory shift of the occluded run ``after_run`` (default
        :meth:`target`), gathered in a worker thread."""
        after_run = Path(after_run) if after_run is not None else self.target()
        source = occluded_source(after_run)
        if source is None:
            self.w.notifier.status(
                "Select or open a what-if run (Run > What if an inlet is blocked)"
            )
            return False
        if self._worker is not None:
            return False
        before = Path(source["occluded_from"])
        if not (before / "params.toml").is_file():
            self.w.notifier.error(
                "The territory shift",
                f"{after_run.name} was made from {before}, which is no longer there: the "
                "territories before cannot be compared",
            )
            return False
        self.w.notifier.status(
            f"Comparing the territories of {before.name} and {after_run.name}..."
        )
        wk = create_worker(
            compute_shift, before, after_run, _start_thread=False, _ignore_errors=True
        )
        wk.returned.connect(self._on_shift)
        wk.errored.connect(self._on_shift_failed)
        wk.finished.connect(self._on_shift_done)
        self._worker = wk
        self.refresh()
        wk.start()
        return True

    def _on_shift_done(self) -> None:
        self._worker = None
        self.refresh()

    def _on_shift_failed(self, exc: Exception) -> None:
        self.w.notifier.user_error("The territory shift", exc)

    def _on_shift(self, result: ShiftResult) -> None:
        if self._closing:
            return
        self.result = result
        if self.view is not None:
            self.view.close()
        self.view = BeforeAfterView(result, on_3d=self.show_in_3d, parent=self.w)
        self.view.show()
        self.view.show_3d_box.setChecked(True)
        self.w.notifier.status(
            f"What if {result.inlet} is {result.occlusion}: {result.changed_ml:.1f} ml of tissue "
            f"changed supplier; territory_shift.nii.gz and territory_shift.csv in "
            f"{result.after_run}"
        )
        self.shown.emit(self.view)

    def show_in_3d(self, on: bool) -> None:
        """The shifted tissue and the new forest in the 3-D view (or not)."""
        plotter = self.w.view3d.plotter
        for name in (SHIFT_ACTOR, FOREST_ACTOR):
            plotter.remove_actor(name, render=False)
        if on and self.result is not None:
            points, vessels = self.result.meshes or shift_actors(self.result)
            if points.n_points:
                plotter.add_mesh(
                    points, name=SHIFT_ACTOR, scalars="rgb", rgb=True, point_size=3.0,
                    opacity=0.35, pickable=False, render=False,
                )  # fmt: skip
            plotter.add_mesh(
                vessels, name=FOREST_ACTOR, scalars="rgb", rgb=True, line_width=2.0,
                pickable=False, render=False,
            )  # fmt: skip
        self.w.view3d.request_render()

    def shutdown(self) -> None:
        self._closing = True
        if self.view is not None:
            self.view.close()
        if self.dialog is not None:
            self.dialog.close()
