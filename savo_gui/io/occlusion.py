"""What if an inlet is blocked: the forest without it (or with less flow), re-annealed.

``savo occlude RUN --inlet ICA-L --out RUN2`` and the desktop application's *Run > What if an
inlet is blocked* both come here:

1. :func:`occluded_start` takes RUN's best forest (its checkpoint's engine arrays, exactly)
   and makes the new start: the blocked inlet's terminals, nearest the other trees first, are
   re-hung one by one on the nearest segment of another tree
   (:func:`savo_gui.core.forest.rehang_terminals`; only on trees of free inlets: a
   prescribed inlet keeps its terminal count); for a full occlusion the last one goes
   with the inlet (:func:`savo_gui.core.forest.drop_inlet`), for a reduced flow the inlet
   keeps the terminals of its new flow and becomes *prescribed* at it.
2. :func:`prepare` makes RUN2 a run directory of its own: the remaining inlets, RUN's tissue,
   parameters and seed, the new start as its ``init-tree.npz`` (so it resumes and reproduces
   like any run) and a ``[source]`` naming RUN and the occlusion.
3. When RUN2's anneal ends (:func:`savo_gui.io.rundir.execute`), :func:`write_shift` compares
   the territories before and after and writes, into RUN2:

   - ``territory_shift.nii.gz`` (+ its ITK-SNAP, FSLeyes and Slicer label tables): 0 where a
     voxel's inlet did not change (or outside tissue), else the label of the inlet now feeding
     it (label k + 1 = RUN2's k-th inlet);
   - ``feed_path_mm.nii.gz`` (float32): for every tissue voxel, the length in mm along the
     vessels from the inlet now feeding it to the terminal that does (0 outside tissue);
   - ``territory_shift.csv``: one row per (inlet before, inlet after) pair: voxels, ml, and
     the mean and largest vessel path before and after, in mm.
"""

from __future__ import annotations

import csv
import io
import types
from dataclasses import dataclass
from pathlib import Path

import nibabel as nib
import numpy as np

from ..analysis.territories_forest import forest_territories
from ..core import kernels as K
from ..core.atomic import atomic_path, atomic_write_text
from ..core.forest import drop_inlet, rehang_terminals
from ..core.params import ParamError
from ..model.forest import Forest, Inlet, inlet_colour
from ..model.tree import VascularTree
from .initial_tree import INIT_TREE_FILE, write_initial_tree
from .rundir import RunDirectory, RunDirError
from .territories import write_labelled_volume

__all__ = [
    "occluded_start",
    "prepare",
    "territory_shift",
    "write_shift",
    "TerritoryShift",
    "SHIFT_FILES",
    "RESTARTS",
    "restart_params",
]

#: what write_shift adds to the new run directory
SHIFT_FILES = ("territory_shift.nii.gz", "feed_path_mm.nii.gz", "territory_shift.csv")


def occluded_start(ann, name: str, flow_ml_per_min: float | None = None):
    """``(engine arrays, inlets)`` of the new start for ``ann``'s best forest with inlet
    ``name`` blocked (``flow_ml_per_min`` None or 0) or reduced to that flow."""
    names = [i.name for i in ann.inlets]
    if name not in names:
        raise ParamError(f"no inlet named {name!r} in this run (its inlets: {', '.join(names)})")
    k = names.index(name)
    # a prescribed inlet keeps its terminal count: only free inlets take the tissue over
    free = np.array([not i.prescribed for i in ann.inlets])
    free[k] = False
    if ann.n_inlets > 1 and not free.any():
        raise ParamError(
            f"every other inlet's flow is prescribed: none can take over {name}'s tissue; make "
            "one of them free (a new run) first"
        )
    best = ann.best_arrays()
    n_k = int(best.nterm[k])
    f_term = ann.phys.f_term * 6e7
    if flow_ml_per_min is None or flow_ml_per_min <= 0:
        if ann.n_inlets < 2:
            raise ParamError(
                f"{name} is the run's only inlet: blocking it leaves nothing to feed the tissue"
            )
        tree = rehang_terminals(best, ann.n_inlets, k, n_k - 1, free)
        tree = drop_inlet(tree, ann.n_inlets, k, free)
        inlets = tuple(i for i in ann.inlets if i.name != name)
    else:
        keep = int(round(flow_ml_per_min / f_term))
        if keep < 1:
            raise ParamError(
                f"{flow_ml_per_min:g} ml/min is less than one terminal's flow "
                f"({f_term:.3g} ml/min): block the inlet instead (no --flow-ml-min)"
            )
        have = n_k * f_term
        if keep >= n_k:
            raise ParamError(
                f"{name} carries {have:.4g} ml/min now: a reduced flow must be less than that"
            )
        if ann.n_inlets < 2:
            raise ParamError(f"{name} is the run's only inlet: no other tree can take its tissue")
        tree = rehang_terminals(best, ann.n_inlets, k, n_k - keep, free)
        inlets = tuple(
            Inlet(i.name, i.xyz_mm, "prescribed", keep * f_term) if i.name == name else i
            for i in ann.inlets
        )
    if not K.recount_nterm(tree.parent, tree.child, tree.nterm):
        raise RuntimeError("the occluded forest is not connected: internal error")
    return tree, inlets


#: the measured schedule's acceptance of the median uphill pumping change at the start of an
#: occlusion's re-anneal with ``restart="low"`` (docs/choices.md #18: measured, it did not keep
#: the other trees any better than the run's own schedule, so it is an option, not the default)
RESTART_ACCEPT = 0.05
RESTARTS = ("low", "as-run")


def restart_params(params, restart: str = "as-run"):
    """The parameters of an occlusion's re-anneal: the run's, started cold (``"low"``: the
    measured schedule from acceptance :data:`RESTART_ACCEPT`) or as the run was (``"as-run"``)."""
    if restart not in RESTARTS:
        raise ParamError(f"restart {restart!r}: choose one of {', '.join(RESTARTS)}")
    if restart == "as-run":
        return params
    return params.replace(t_schedule="measured", t_init_accept=RESTART_ACCEPT)


def prepare(
    run: RunDirectory,
    name: str,
    out,
    flow_ml_per_min: float | None = None,
    steps=None,
    restart: str = "as-run",
) -> RunDirectory:
    """RUN2 (``out``): a run directory starting from ``run``'s best forest with inlet
    ``name`` blocked or reduced (see the module), re-annealed with the run's schedule, or
    from a low temperature (``restart="low"``, :func:`restart_params`). Reusing ``out``
    resumes it."""
    out = Path(out)
    if out.resolve() == run.path.resolve():
        raise RunDirError("give another --out folder: the occluded run is a run of its own")
    ann = run.resume()
    tree, inlets = occluded_start(ann, name, flow_ml_per_min)
    params = restart_params(run.params, restart)
    if steps is not None:
        params = params.replace(steps=int(steps))
    what = "blocked" if not flow_ml_per_min else f"reduced to {flow_ml_per_min:g} ml/min"
    source = {
        **run.source,
        "occluded_from": str(run.path),
        "occluded_inlet": name,
        "occlusion": what,
    }
    rd = RunDirectory.create(out, run.tissue, None, params, run.seed, source=source, inlets=inlets)
    init = rd.path / INIT_TREE_FILE
    if not init.exists():
        note = types.SimpleNamespace(occluded_inlet=name, occlusion=what, step=ann.step)
        write_initial_tree(init, tree, note, f"{run.path} at step {ann.step}")
    return rd


@dataclass
class TerritoryShift:
    """Territories before and after, voxel by voxel (tissue voxels in ``ijk`` order)."""

    ijk: np.ndarray  # (v, 3) tissue voxels
    before: np.ndarray  # (v,) inlet name index into ``before_names``
    after: np.ndarray  # (v,) into ``after_names``
    before_names: tuple
    after_names: tuple
    path_before_mm: np.ndarray  # (v,) vessel path from the feeding inlet to the terminal
    path_after_mm: np.ndarray
    voxel_ml: float

    @property
    def changed(self) -> np.ndarray:
        b = np.asarray(self.before_names, dtype=object)[self.before]
        a = np.asarray(self.after_names, dtype=object)[self.after]
        return b != a

    def rows(self) -> list[dict]:
        """One row per (inlet before, inlet after) pair with voxels (changed or not)."""
        out = []
        for i, bn in enumerate(self.before_names):
            for j, an in enumerate(self.after_names):
                sel = (self.before == i) & (self.after == j)
                if not sel.any():
                    continue
                out.append(
                    {
                        "inlet_before": bn,
                        "inlet_after": an,
                        "changed": bn != an,
                        "voxels": int(sel.sum()),
                        "volume_ml": float(sel.sum() * self.voxel_ml),
                        "mean_path_before_mm": float(self.path_before_mm[sel].mean()),
                        "mean_path_after_mm": float(self.path_after_mm[sel].mean()),
                        "max_path_after_mm": float(self.path_after_mm[sel].max()),
                    }
                )
        return out


def _path_length_mm(tree: VascularTree) -> np.ndarray:
    """Length along the vessels from the root to every node (nodes in topological order)."""
    out = np.zeros(tree.n_nodes)
    seg = tree.compartment_length_mm
    for i in range(1, tree.n_nodes):
        out[i] = out[tree.parent[i]] + seg[i]
    return out


def _labels_and_paths(forest: Forest, tissue, params):
    ft = forest_territories(
        forest, tissue, q_grey_per_s=params.q_grey_per_s, q_white_per_s=params.q_white_per_s
    )
    ijk = np.argwhere(tissue.mask)
    lab = ft.inlet_labels[tuple(ijk.T)] - 1
    term = ft.voxel_terminal[tuple(ijk.T)]
    path_of = {}
    for tree in forest.trees:
        for node, d in zip(tree.ids, _path_length_mm(tree)):
            path_of[int(node)] = d
    paths = np.array([path_of[int(t)] for t in term])
    return ijk, lab, paths


def territory_shift(before: Forest, after: Forest, tissue, params) -> TerritoryShift:
    ijk, lb, pb = _labels_and_paths(before, tissue, params)
    ijk2, la, pa = _labels_and_paths(after, tissue, params)
    assert np.array_equal(ijk, ijk2)
    return TerritoryShift(
        ijk, lb, la, before.names, after.names, pb, pa, tissue.voxel_volume_m3 * 1e6
    )


def write_shift(before_run: RunDirectory, after_run: RunDirectory) -> TerritoryShift:
    """Compare the two runs' best forests; write :data:`SHIFT_FILES` into ``after_run``."""
    before = before_run.read_forest()
    after = after_run.read_forest()
    tissue = after_run.tissue
    shift = territory_shift(before, after, tissue, after_run.params)
    vol = np.zeros(tissue.shape, np.int16)
    ch = shift.changed
    vol[tuple(shift.ijk[ch].T)] = shift.after[ch] + 1
    names = list(after.names)
    write_labelled_volume(
        after_run.path / SHIFT_FILES[0],
        vol,
        tissue.affine,
        names,
        # each artery keeps its colour of the run before (ICA-R stays blue with ICA-L gone)
        [inlet_colour(before.index(n) if n in before.names else after.index(n), n) for n in names],
    )
    path = np.zeros(tissue.shape, np.float32)
    path[tuple(shift.ijk.T)] = shift.path_after_mm
    img = nib.Nifti1Image(path, np.asarray(tissue.affine, dtype=np.float64))
    img.set_qform(img.affine, code=1)
    img.set_sform(img.affine, code=1)
    img.header.set_xyzt_units("mm")
    with atomic_path(after_run.path / SHIFT_FILES[1]) as tmp:
        nib.save(img, str(tmp))
    buf = io.StringIO()
    rows = shift.rows()
    w = csv.DictWriter(buf, fieldnames=list(rows[0]) if rows else ["inlet_before"])
    w.writeheader()
    for r in rows:
        w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})
    atomic_write_text(after_run.path / SHIFT_FILES[2], buf.getvalue())
    return shift
