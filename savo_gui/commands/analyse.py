"""``savo analyse RUN_DIR|TREE.swc|TREE.csv|SWC_FOLDER ... --out DIR``: the paper's analysis.

For every tree: segments, Strahler / DDSO / MDDSO orders, the per-order table, asymmetry
ratios, bifurcation exponents, k territories (a label volume too when the run directory has
its tissue), CSV and VTP files, and - when reference trees are available - the comparison with
BraVa (raw and MRI-emulated) as tables and figures, with the realism score (per-order means in
BraVa's 25-75 % band, the gamma distance; ``realism`` in summary.json). With two or more trees,
a cohort summary: the paper's filter, the 5-/6-order groups, their per-order tables and the
gamma fit.

Every input is read as a forest (a tree is one inlet): the territories are reported per inlet
and per named territory (named by anatomy on MNI-aligned tissue, else by inlet and flow rank,
or as ``--name-territory`` says): volume (ml, % of tissue), flow (ml/min), grey/white share, in
the printed table, ``summary.json`` (``inlets``, ``named_territories``) and two CSV files. A
forest of several inlets gets one folder, with each inlet's tree analysed in a sub-folder.

Output layout (``DIR``)::

    <tree>/summary.json, segments.csv, orders.csv, orders_strahler.csv, bifurcations.csv,
           tree.vtp, inlet_territories.csv, named_territories.csv, [territories.csv,
           territories.nii.gz, named_territories.nii.gz + label tables],
           [compare_orders.csv, compare_<quantity>.png]
    <forest>/summary.json, inlet_territories.csv, named_territories.csv, [territories.nii.gz
           (by inlet), named_territories.nii.gz, each with its label tables],
           <inlet>/ (that tree's files, as <tree>/ above but without territory volumes)
    cohort/trees.csv, orders_<n>order.csv, gamma.csv, gamma.png, <quantity>.png, summary.json
"""

from __future__ import annotations

import argparse
import csv
import errno
import json
import shutil
import sys
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from savo_gui.analysis.compare import (
    BRAVA_ENV,
    ReferenceSet,
    compare,
    default_reference_dir,
)
from savo_gui.analysis.figures import (
    QUANTITIES,
    comparison_figures,
    gamma_figure,
    order_figure,
    save_figure,
)
from savo_gui.analysis.morphometry import (
    ORDER_TABLE_COLUMNS,
    Morphometry,
    fit_lognormal,
    morphometry,
)
from savo_gui.analysis.mri_emulation import R_C_MM, emulate_mri
from savo_gui.analysis.territories import (
    Q_GREY_PER_S,
    Q_WHITE_PER_S,
    Territories,
    TerritoryMap,
    label_tissue,
    split_territories,
)
from savo_gui.analysis.territories_forest import (
    NAMING_RULES,
    ForestTerritories,
    forest_territories,
)
from savo_gui.io.export import naming, safe_stem
from savo_gui.io.morphometry_csv import write_orders_csv, write_segments_csv
from savo_gui.io.swc import read_swc
from savo_gui.io.territories import TERRITORIES_FILE, write_forest_territories
from savo_gui.io.treecsv import read_forest
from savo_gui.io.trees import (
    expand_tree_inputs,
    is_run_directory,
    read_run_directory,
    read_tree,
    write_label_nifti,
)
from savo_gui.io.vtp import write_vtp
from savo_gui.model.forest import ROOT_NAME, Forest, Inlet
from savo_gui.model.tree import VascularTree

from ..core.atomic import atomic_open, atomic_write_text

__all__ = [
    "register",
    "run",
    "TreeJob",
    "load_job",
    "analyse_tree",
    "OutputError",
    "output_error",
    "prepare_out",
    "naming",
    "writing",
    "estimate_output_bytes",
    "analyse_forest_territories",
    "write_forest_territory_outputs",
    "parse_territory_names",
]


@dataclass
class TreeJob:
    """One input: its tree (the first inlet's of a forest), the tissue and q values if it came
    from a run directory, and the forest it belongs to (one inlet: the tree alone)."""

    path: Path
    tree: VascularTree
    tissue: object | None = None
    q_grey_per_s: float = Q_GREY_PER_S
    q_white_per_s: float = Q_WHITE_PER_S
    forest: Forest | None = None

    def __post_init__(self):
        if self.forest is None:
            self.forest = Forest.single(self.tree, _inlet_of(self.tree))

    @property
    def several_inlets(self) -> bool:
        return self.forest.n_inlets > 1

    @property
    def generated(self) -> bool:
        """A tree.csv (engine output) rather than a traced SWC."""
        return self.tree.meta.get("format") == "tree.csv"


def _inlet_of(tree: VascularTree) -> Inlet:
    return Inlet(tree.meta.get("inlet", ROOT_NAME), tree.xyz_mm[0])


def load_job(path: Path, q_grey: float | None = None, q_white: float | None = None) -> TreeJob:
    """Read one input (run directory, tree.csv of one or several inlets, SWC)."""
    if is_run_directory(path):
        rd = read_run_directory(path)
        qg, qw = rd.q_per_s()
        f = rd.forest
        return TreeJob(path, f.trees[0], rd.tissue, q_grey or qg, q_white or qw, forest=f)
    qg, qw = q_grey or Q_GREY_PER_S, q_white or Q_WHITE_PER_S
    if path.suffix.lower() == ".csv":
        f = read_forest(path)
        return TreeJob(path, f.trees[0], None, qg, qw, forest=f)
    return TreeJob(path, read_tree(path), None, qg, qw)


# ---------------------------------------------------------------------------------------------
# output errors: one line naming the path and the fix (shared with ``savo export``)
# ---------------------------------------------------------------------------------------------


class OutputError(Exception):
    """An output could not be written; ``str(err)`` is the one line to show."""


#: bytes per tree node of each output (the larger of a 4000-terminal tree.csv and a BraVa SWC),
#: for the space a full disk is missing; ``bifurcations`` is analyse's bifurcations.csv
_BYTES_PER_NODE = {
    "swc": 60,
    "treecsv": 110,
    "vtp": 240,
    "csv": 130,
    "pov": 200,
    "bifurcations": 50,
}
_FIGURE_BYTES = 60_000  # a PNG figure (46-52 kB measured)
_SMALL_FILES_BYTES = 20_000  # orders tables, summary.json, .ini


def estimate_output_bytes(job: TreeJob, formats, *, n_figures: int = 0, copies: int = 1) -> int:
    """Rough size of one tree's outputs (for the message of a full disk): per-node sizes of
    the text/XML formats, the territory volume (``nifti``, gzip: a quarter of a byte per
    voxel, generous: 0.06 on the demo), ``n_figures`` PNGs; ``copies`` = 2 with a mirror."""
    n = sum(int(t.n_nodes) for t in job.forest.trees)
    b = copies * n * sum(_BYTES_PER_NODE.get(f, 0) for f in formats)
    labels = getattr(job.tissue, "labels", None)
    if "nifti" in formats and labels is not None:
        b += copies * (int(np.size(labels)) // 4 + 352)
    return b + n_figures * _FIGURE_BYTES + _SMALL_FILES_BYTES


def _existing_file_in(path: Path) -> Path | None:
    """The first of ``path`` and its parents that exists and is not a folder."""
    for p in (path, *path.parents):
        try:
            if p.exists():
                return None if p.is_dir() else p
        except OSError:
            return None
    return None


def output_error(e: OSError, path, need_bytes: int | None = None) -> str:
    """One line for a failed write of ``path`` (or of ``e.filename``): which path, why, and
    what to do; a full disk says how much is free and about how much is needed."""
    p = Path(e.filename) if e.filename else Path(path)
    if e.errno in (errno.ENOSPC, errno.EDQUOT):
        where = p.parent
        try:
            have = f" ({shutil.disk_usage(_existing_dir(where)).free / 1e6:.1f} MB free)"
        except OSError:
            have = ""
        need = ""
        if need_bytes:
            need = f"; the outputs need about {max(need_bytes / 1e6, 0.1):.1f} MB"
        what = "full" if e.errno == errno.ENOSPC else "over your quota"
        return (
            f"the disk holding {where} is {what}{have} writing {p}{need}: free some space (or "
            "choose an --out folder on another disk) and run the command again"
        )
    if e.errno in (errno.EEXIST, errno.ENOTDIR) or isinstance(e, FileExistsError):
        blocker = _existing_file_in(p)
        if blocker is not None:
            what = f"{p} is an existing file" if blocker == p else f"{blocker} is a file"
            return (
                f"{what}, not a folder{'' if blocker == p else f', so {p} cannot be made'}: "
                "give --out a folder (a new name or an existing folder), or move the file away"
            )
    if e.errno in (errno.EACCES, errno.EPERM, errno.EROFS):
        return f"cannot write {p} ({e.strerror}): choose an --out folder you can write to"
    return f"cannot write {p} ({e.strerror or e}): choose an --out folder you can write to"


def _existing_dir(path: Path) -> Path:
    for p in (path, *path.parents):
        if p.is_dir():
            return p
    return Path(".")


@contextmanager
def writing(path, need_bytes: int | None = None):
    """Turn an OSError raised inside the block into an :class:`OutputError` (one line)."""
    try:
        yield
    except OSError as e:
        raise OutputError(output_error(e, path, need_bytes)) from e


def prepare_out(out: Path) -> None:
    """Create the output folder and check that a file can be written in it.

    Raises
    ------
    OutputError
        ``out`` (or a folder above it) is a file, or it cannot be created or written.
    """
    with writing(out):
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".savo-write-test"
        try:
            probe.write_bytes(b"")
            probe.unlink()
        except OSError as e:
            e.filename = str(out)  # the folder is what the user named
            raise


def _unique_dir(out: Path, name: str, used: set[str]) -> Path:
    base = "".join(c if c.isalnum() or c in "._-" else "_" for c in name) or "tree"
    cand, k = base, 2
    while cand in used:
        cand, k = f"{base}_{k}", k + 1
    used.add(cand)
    return out / cand


def _jsonable(o):
    if isinstance(o, dict):
        return {str(k): _jsonable(v) for k, v in o.items()}
    if isinstance(o, list | tuple):
        return [_jsonable(v) for v in o]
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.floating | float):
        return float(o) if np.isfinite(o) else None
    if isinstance(o, np.ndarray):
        return _jsonable(o.tolist())
    return o


def _gamma_summary(g: np.ndarray) -> dict:
    fin = g[np.isfinite(g)]
    out = {"n_branch_points": int(g.size), "n_with_root": int(fin.size)}
    if fin.size:
        out.update(mean=float(fin.mean()), median=float(np.median(fin)))
    if fin.size >= 10:
        for method in ("histogram", "mle"):
            f = fit_lognormal(g, method=method)
            out[f"lognormal_{method}"] = {
                "mu": f.mu,
                "sigma": f.sigma,
                "mean": f.mean,
                "median": f.median,
            }
    return out


def analyse_tree(
    job: TreeJob, *, k: int, radius: str, percentiles
) -> tuple[Morphometry, Territories, TerritoryMap | None]:
    """Morphometry and territories of one input (the label volume only with a tissue)."""
    m = morphometry(job.tree, radius=radius, percentiles=percentiles)
    terr = split_territories(m.segments, k)
    tmap = None
    if job.tissue is not None:
        tmap = label_tissue(
            terr, job.tissue, q_grey_per_s=job.q_grey_per_s, q_white_per_s=job.q_white_per_s
        )
    return m, terr, tmap


def write_bifurcations_csv(path: Path, m: Morphometry) -> None:
    b = m.bifurcations
    with atomic_open(path, newline="") as fh:
        fh.write(
            f"# branch points of {m.tree.name}: radii in mm; gamma solves r_p^g = sum r_d^g "
            "(empty: no positive root); orders of the parent segment\n"
        )
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(
            [
                "parent_segment",
                "n_daughters",
                "r_parent_mm",
                "r_large_mm",
                "r_small_mm",
                "ratio_large",
                "ratio_small",
                "gamma",
                "strahler",
                "mddso",
            ]
        )
        rl, rs = b.ratio_large, b.ratio_small
        for i, s in enumerate(b.parent_segment):
            vals = [b.r_parent_mm[i], b.r_large_mm[i], b.r_small_mm[i], rl[i], rs[i], m.gamma[i]]
            w.writerow(
                [int(s), int(b.n_daughters[i])]
                + ["" if not np.isfinite(v) else f"{v:.10g}" for v in vals]
                + [int(m.strahler[s]), int(m.mddso.order[s])]
            )


def write_tree_outputs(
    d: Path,
    job: TreeJob,
    m: Morphometry,
    terr: Territories,
    tmap: TerritoryMap | None,
    emulated: Morphometry | None = None,
    emulation: str = "",
) -> dict:
    """Write a tree's files into ``d``; returns its summary (also written as summary.json).
    ``emulated`` (the MRI-emulated tree's morphometry, ``emulation`` its settings in words)
    adds its table to orders.csv."""
    with naming(d):
        d.mkdir(parents=True, exist_ok=True)
    segs = m.segments
    with naming(d / "segments.csv"):
        write_segments_csv(
            d / "segments.csv",
            segs,
            strahler=m.strahler,
            ddso=m.ddso.order,
            mddso=m.mddso.order,
            territory=terr.segment_label,
        )
    with naming(d / "orders.csv"):
        write_orders_csv(
            d / "orders.csv",
            m.table,
            source=m.tree.name,
            emulated=None if emulated is None else emulated.table,
            emulation=emulation,
        )
    with naming(d / "orders_strahler.csv"):
        write_orders_csv(d / "orders_strahler.csv", m.table_for("strahler"), source=m.tree.name)
    with naming(d / "bifurcations.csv"):
        write_bifurcations_csv(d / "bifurcations.csv", m)
    with naming(d / "tree.vtp"):
        write_vtp(
            d / "tree.vtp",
            segs,
            {
                "strahler": m.strahler,
                "ddso": m.ddso.order,
                "mddso": m.mddso.order,
                "territory": terr.segment_label,
            },
        )
    kept, why = m.kept_for_comparison
    summary = {
        "name": m.tree.name,
        "source": str(job.path),
        "n_points": m.tree.n_nodes,
        "n_segments": segs.n,
        "n_terminals": m.tree.n_terminals_total,
        "n_zero_radius": m.tree.n_zero_radius,
        "defects": m.tree.meta.get("defects", []),
        "radius_method": segs.radius_method,
        "strahler_orders": int(m.strahler.max()),
        "ddso": {
            "orders": m.ddso.n_orders,
            "converged": m.ddso.converged,
            "scans": m.ddso.iterations,
            "message": m.ddso.message,
        },
        "mddso": {
            "orders": m.mddso.n_orders,
            "converged": m.mddso.converged,
            "scans": m.mddso.iterations,
            "message": m.mddso.message,
        },
        "kept_for_comparison": kept,
        "reason": why,
        "gamma": _gamma_summary(m.gamma),
        "territories": {
            "k": terr.k,
            "key": terr.key,
            "top_segments": terr.top_segment.tolist(),
        },
        "notes": m.notes,
    }
    if tmap is not None:
        with naming(d / "territories.nii.gz"):
            write_label_nifti(d / "territories.nii.gz", tmap.labels, tmap.affine)
        with (
            naming(d / "territories.csv"),
            atomic_open(d / "territories.csv", newline="") as fh,
        ):
            fh.write(
                "# territories: flow = tree flow into the territory (ml/min), volume in ml, "
                "demand = q_grey V_grey + q_white V_white (ml/min)\n"
            )
            w = csv.DictWriter(fh, fieldnames=list(tmap.table[0]), lineterminator="\n")
            w.writeheader()
            w.writerows(tmap.table)
        summary["territories"]["table"] = tmap.table
        summary["territories"]["uncovered_voxels"] = int(
            np.count_nonzero((tmap.labels > 0) & ~tmap.covered)
        )
    write_summary(d, summary)
    return summary


def parse_territory_names(items) -> dict[str, str]:
    """``--name-territory INLET:LABEL=NAME`` values as a mapping for ``name_territories``
    (a bare ``LABEL=NAME`` names the one inlet's territory)."""
    out: dict = {}
    for item in items or ():
        key, eq, name = str(item).partition("=")
        if not eq or not name.strip():
            raise ValueError(
                f"--name-territory {item!r}: write INLET:LABEL=NAME (e.g. ICA-L:2=MCA-L)"
            )
        key = key.strip()
        if ":" not in key:
            if not key.isdigit():
                raise ValueError(f"--name-territory {item!r}: the label must be a number")
            out[int(key)] = name.strip()
        else:
            out[key] = name.strip()
    return out


def analyse_forest_territories(
    job: TreeJob, *, k: int, radius: str, naming_rule: str = "auto", names=None
) -> ForestTerritories:
    """The job's forest's territories, per inlet and named (voxels when it has a tissue)."""
    return forest_territories(
        job.forest,
        job.tissue,
        k=k,
        radius=radius,
        q_grey_per_s=job.q_grey_per_s,
        q_white_per_s=job.q_white_per_s,
        naming=naming_rule,
        names=names,
    )


def _write_rows_csv(path: Path, comment: str, rows: list[dict]) -> None:
    flat = [
        {c: (" ".join(str(x) for x in v) if isinstance(v, list) else v) for c, v in r.items()}
        for r in rows
    ]
    with naming(path), atomic_open(path, newline="") as fh:
        fh.write(f"# {comment}\n")
        w = csv.DictWriter(fh, fieldnames=list(flat[0]), lineterminator="\n")
        w.writeheader()
        w.writerows(_jsonable(flat))


def write_forest_territory_outputs(d: Path, ft: ForestTerritories, *, inlet_volume: bool) -> dict:
    """Write the per-inlet and per-named-territory tables (CSV) and, with a tissue, the named
    territory volume (and, ``inlet_volume``, ``territories.nii.gz`` by inlet), each with its
    label tables; returns the block for summary.json."""
    units = (
        "flow in ml/min, volume in ml, percent_of_tissue of the tissue's volume, grey_share "
        "and white_share of the territory's own volume (0..1); empty without a tissue"
    )
    _write_rows_csv(
        d / "inlet_territories.csv", f"territories per inlet: {units}", ft.inlet_table()
    )
    _write_rows_csv(
        d / "named_territories.csv",
        f"named territories ({ft.naming}; centroid_mm x y z in world mm): {units}",
        ft.territory_table(),
    )
    if ft.has_tissue:
        if inlet_volume:
            with naming(d / TERRITORIES_FILE):
                write_forest_territories(d / TERRITORIES_FILE, ft)
        with naming(d / "named_territories.nii.gz"):
            write_forest_territories(d / "named_territories.nii.gz", ft, named=True)
    return {
        "inlets": ft.inlet_table(),
        "named_territories": ft.territory_table(),
        "territory_naming": {
            "rule": ft.naming,
            "notes": ft.notes,
            "sub_territories": [
                {
                    "inlet": s.inlet_name,
                    "label": s.label,
                    "name": s.name,
                    "n_terminals": s.n_terminals,
                    "flow_ml_per_min": s.flow_ml_per_min,
                    "volume_ml": s.volume_ml if ft.has_tissue else None,
                    "centroid_mm": [float(v) for v in s.centroid_mm],
                }
                for s in ft.subs
            ],
        },
        "uncovered_voxels": ft.uncovered_voxels,
    }


def write_summary(d: Path, summary: dict) -> None:
    with naming(d / "summary.json"):
        atomic_write_text(d / "summary.json", json.dumps(_jsonable(summary), indent=2) + "\n")


def _write_stacked_tables(path: Path, tables: dict) -> None:
    with atomic_open(path, newline="") as fh:
        fh.write("# per-MDDSO-order tables of each series; units as orders.csv\n")
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(["series", *ORDER_TABLE_COLUMNS])
        for label, tab in tables.items():
            for k in range(tab.orders.size):
                row = [tab.columns[c][k] for c in ORDER_TABLE_COLUMNS]
                w.writerow(
                    [label]
                    + [
                        str(int(v))
                        if isinstance(v, np.integer)
                        else ("" if not np.isfinite(v) else f"{v:.10g}")
                        for v in row
                    ]
                )


def _emulates(job: TreeJob, args) -> bool:
    """MRI-emulate this input: ``--mri-emulation on``, or ``auto`` for a generated tree."""
    return args.mri_emulation == "on" or (args.mri_emulation == "auto" and job.generated)


def _reference_from_args(args, analysed: dict[str, Morphometry]) -> ReferenceSet | None:
    """The reference set named by --reference (default: all BraVa trees), reusing the
    morphometry of inputs that are reference trees too."""
    ref = args.reference
    if ref is not None and len(ref) == 1 and ref[0].lower() == "none":
        return None
    if not ref:
        d = default_reference_dir()
        if d is None or not d.is_dir():
            return None
        ref = [str(d)]
    analyses = []
    for p in expand_tree_inputs(ref):
        key = str(Path(p).resolve())
        if key not in analysed:
            analysed[key] = morphometry(
                read_swc(p), radius=args.radius, percentiles=args.percentiles
            )
        analyses.append(analysed[key])
    return ReferenceSet.from_analyses(analyses, args.percentiles)


def _cohort(out: Path, analyses: list[Morphometry], groups, percentiles, figures: bool) -> str:
    """Cohort files and the printed summary for two or more trees."""
    d = out / "cohort"
    d.mkdir(parents=True, exist_ok=True)
    refset = ReferenceSet.from_analyses(analyses, percentiles)
    with atomic_open(d / "trees.csv", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(
            [
                "tree",
                "n_points",
                "n_segments",
                "n_zero_radius",
                "strahler_orders",
                "mddso_orders",
                "mddso_converged",
                "mddso_scans",
                "kept",
                "reason",
            ]
        )
        for m in analyses:
            ok, why = m.kept_for_comparison
            w.writerow(
                [
                    m.tree.name,
                    m.tree.n_nodes,
                    m.segments.n,
                    m.tree.n_zero_radius,
                    int(m.strahler.max()),
                    m.n_orders,
                    m.mddso.converged,
                    m.mddso.iterations,
                    ok,
                    why,
                ]
            )
    lines = [refset.summary()]
    tables = {}
    for n in groups:
        if refset.group(n):
            tab = refset.table(n)
            tables[f"{n}-order trees"] = tab
            write_orders_csv(d / f"orders_{n}order.csv", tab, source=f"{n}-order trees")
            lines.append(tab.format(f"per-MDDSO-order table, {n}-order trees ({tab.n_trees})"))
    gsum = {}
    g = refset.gamma("kept")
    with atomic_open(d / "gamma.csv", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(["tree", "parent_segment", "gamma"])
        for m in refset.kept:
            for s, v in zip(m.bifurcations.parent_segment, m.gamma):
                w.writerow([m.tree.name, int(s), "" if not np.isfinite(v) else f"{v:.10g}"])
    if np.count_nonzero(np.isfinite(g)) >= 10:
        fh_fit = refset.gamma_fit("kept", "histogram")
        mle = refset.gamma_fit("kept", "mle")
        gsum = _gamma_summary(g)
        lines.append(
            f"bifurcation exponent over the {len(refset.kept)} kept trees: {fh_fit.n} branch "
            f"points with a root, {fh_fit.n_excluded} without; log-normal fitted to the "
            f"histogram: mean {fh_fit.mean:.2f} (median {fh_fit.median:.2f}); maximum "
            f"likelihood: mean {mle.mean:.2f} (median {mle.median:.2f}); sample mean "
            f"{fh_fit.sample_mean:.2f}, median {fh_fit.sample_median:.2f}"
        )
        if figures:
            save_figure(gamma_figure({"kept trees": g}, fh_fit), d / "gamma.png")
    if figures and tables:
        for q in QUANTITIES:
            save_figure(order_figure(tables, q), d / f"{q}.png")
    summary = {
        "n_read": refset.n_read,
        "n_kept": len(refset.kept),
        "order_counts": refset.order_counts,
        "discarded": refset.discarded,
        "gamma": gsum,
    }
    atomic_write_text(d / "summary.json", json.dumps(_jsonable(summary), indent=2) + "\n")
    return "\n\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """Entry point of ``savo analyse``; returns the exit code (2 when an output cannot be
    written: one line names the path and the fix)."""
    try:
        return _run(args)
    except OutputError as e:
        print(f"savo analyse: error: {e}", file=sys.stderr)
        return 2


def _run(args: argparse.Namespace) -> int:
    out = Path(args.out)
    try:
        paths = expand_tree_inputs(args.inputs)
    except (ValueError, OSError) as e:
        print(f"savo analyse: {e}", file=sys.stderr)
        return 2
    prepare_out(out)
    used: set[str] = set()
    analysed: dict[str, Morphometry] = {}
    jobs: list[tuple[TreeJob, Morphometry, Path, dict]] = []
    failed = 0
    try:
        user_names = parse_territory_names(args.name_territory)
        if user_names and len(paths) > 1:
            raise ValueError("--name-territory names the territories of one input: give one input")
    except ValueError as e:
        print(f"savo analyse: {e}", file=sys.stderr)
        return 2
    for p in paths:
        try:
            job = load_job(p, args.q_grey_per_s, args.q_white_per_s)
            ft = analyse_forest_territories(
                job,
                k=args.territories,
                radius=args.radius,
                naming_rule=args.territory_naming,
                names=user_names or None,
            )
            if job.several_inlets:  # each inlet's tree is analysed as a tree of its own
                tree_jobs = [
                    TreeJob(p, t, None, job.q_grey_per_s, job.q_white_per_s)
                    for t in job.forest.trees
                ]
            else:
                tree_jobs = [job]
            results = [
                (tj, *analyse_tree(tj, k=args.territories, radius=args.radius,
                                   percentiles=args.percentiles))
                for tj in tree_jobs
            ]  # fmt: skip
        except (ValueError, OSError) as e:
            print(f"savo analyse: {p}: {e}", file=sys.stderr)
            failed += 1
            continue
        if job.several_inlets:
            fd = _unique_dir(out, job.forest.name, used)
            inner: set[str] = set()
            dirs = [_unique_dir(fd, inl.name, inner) for inl in job.forest.inlets]
        else:
            dirs = [_unique_dir(out, job.tree.name, used)]
        for (tj, m, terr, tmap), d in zip(results, dirs):
            need = estimate_output_bytes(tj, ("csv", "vtp", "bifurcations", "nifti"))
            emu, how = None, ""
            if _emulates(tj, args):
                emu_tree = emulate_mri(
                    tj.tree, args.r_c_mm, alias_fraction=args.alias_fraction, rng=args.seed
                )
                emu = morphometry(emu_tree, radius=args.radius, percentiles=args.percentiles)
                how = (
                    f"R_C {args.r_c_mm:g} mm, alias fraction {args.alias_fraction:g}, "
                    f"seed {args.seed}"
                )
            with writing(d, need):
                summary = write_tree_outputs(d, tj, m, terr, tmap, emu, how)
                if not job.several_inlets:
                    summary.update(write_forest_territory_outputs(d, ft, inlet_volume=False))
                    write_summary(d, summary)
            key = str(Path(p).resolve())
            analysed[key + f"#{tj.tree.name}" if job.several_inlets else key] = m
            jobs.append((tj, m, d, summary))
            status = "" if m.mddso.converged else "  [MDDSO did not converge]"
            print(
                f"{tj.tree.name}: {m.segments.n} segments, Strahler {int(m.strahler.max())}, "
                f"MDDSO {m.n_orders} orders ({m.mddso.iterations} scans){status}"
            )
            if len(paths) == 1 and not job.several_inlets:
                print(m.table.format(f"per-MDDSO-order table of {tj.tree.name}"))
                if tmap is not None:
                    print(tmap.format())
        if job.several_inlets:
            with writing(fd, estimate_output_bytes(job, ("nifti",), copies=2)):
                block = write_forest_territory_outputs(fd, ft, inlet_volume=True)
                write_summary(
                    fd,
                    {
                        "name": job.forest.name,
                        "source": str(job.path),
                        "n_inlets": job.forest.n_inlets,
                        "trees": {
                            inl.name: safe_stem(d.name) for inl, d in zip(job.forest.inlets, dirs)
                        },
                        "n_terminals": job.forest.n_terminals_total,
                        **block,
                    },
                )
        if len(paths) == 1 or job.several_inlets:
            print(ft.format())
    if not jobs:
        return 1
    try:
        reference = _reference_from_args(args, analysed)
    except (ValueError, OSError) as e:
        print(f"savo analyse: reference trees: {e}", file=sys.stderr)
        return 2
    if reference is not None and reference.kept:
        for job, _m, d, summary in jobs:
            if not job.generated and args.mri_emulation == "auto":
                continue  # a traced tree is already "MRI"; it belongs to the cohort instead
            emulate = _emulates(job, args)
            cmp = compare(
                job.tree,
                reference,
                r_c_mm=args.r_c_mm,
                alias_fraction=args.alias_fraction,
                rng=args.seed,
                emulate=emulate,
                groups=args.groups,
                radius=args.radius,
                percentiles=args.percentiles,
                label=job.tree.name,
            )
            n_figures = 0 if args.no_figures else len(QUANTITIES) + 1
            with writing(d, estimate_output_bytes(job, (), n_figures=n_figures)):
                with naming(d / "compare_orders.csv"):
                    _write_stacked_tables(d / "compare_orders.csv", cmp.tables)
                if not args.no_figures:
                    for q, fig in comparison_figures(cmp).items():
                        with naming(d / f"compare_{q}.png"):
                            save_figure(fig, d / f"compare_{q}.png")
            if cmp.realism is not None:
                summary["realism"] = cmp.realism.to_dict()
                with writing(d):
                    write_summary(d, summary)
            print(cmp.format())
    elif reference is None and any(j.generated for j, _, _, _ in jobs):
        print(f"(no reference trees: set {BRAVA_ENV} or pass --reference to compare with BraVa)")
    if len(jobs) >= 2:
        print()
        n_figures = 0 if args.no_figures else len(QUANTITIES) + 1
        with writing(out / "cohort", len(jobs) * 20_000 + n_figures * _FIGURE_BYTES):
            text = _cohort(
                out, [m for _, m, _, _ in jobs], args.groups, args.percentiles, not args.no_figures
            )
        print(text)
    return 1 if failed else 0


def add_territory_naming_args(p: argparse.ArgumentParser) -> None:
    """``--territory-naming`` and ``--name-territory`` (shared with ``savo export``)."""
    p.add_argument(
        "--territory-naming",
        choices=NAMING_RULES,
        default="auto",
        help="name sub-territories by anatomy (MNI-aligned tissue; 'auto' checks it), or by "
        "inlet and flow rank",
    )
    p.add_argument(
        "--name-territory",
        action="append",
        default=[],
        metavar="INLET:LABEL=NAME",
        help="name a sub-territory yourself (label = its flow rank in the inlet's tree, as "
        "the table shows; e.g. ICA-L:1=MCA-L); repeatable; one input only",
    )


def register(subparsers) -> argparse.ArgumentParser:
    """Add ``analyse`` to an argparse subparsers object."""
    p = subparsers.add_parser(
        "analyse",
        help="morphometry, territories and the BraVa comparison of trees (headless)",
        description=__doc__.split("\n\n")[0],
    )
    p.add_argument(
        "inputs",
        nargs="+",
        metavar="RUN_DIR|TREE",
        help="run directories, tree.csv or .swc files, or folders of .swc files",
    )
    p.add_argument("--out", required=True, help="output directory (created)")
    p.add_argument(
        "--reference",
        nargs="*",
        default=None,
        metavar="SWC",
        help=f"reference trees (.swc files or folders); default ${BRAVA_ENV} or the BraVa CNG "
        "folder beside a checkout; 'none' to skip the comparison",
    )
    p.add_argument("--r-c-mm", type=float, default=R_C_MM, help="MRI cutoff R_C (mm)")
    p.add_argument(
        "--alias-fraction", type=float, default=0.2, help="share of radii widened by R_C"
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the MRI emulation")
    p.add_argument(
        "--mri-emulation",
        choices=("auto", "on", "off"),
        default="auto",
        help="compare the MRI-emulated tree too (auto: for engine trees, not for SWC)",
    )
    p.add_argument("--territories", type=int, default=3, help="number of territories k")
    add_territory_naming_args(p)
    p.add_argument("--q-grey-per-s", type=float, default=None, help="grey matter q (1/s)")
    p.add_argument("--q-white-per-s", type=float, default=None, help="white matter q (1/s)")
    p.add_argument(
        "--radius",
        choices=("mean", "median"),
        default="mean",
        help="radius of a merged chain of points",
    )
    p.add_argument(
        "--percentiles",
        nargs=2,
        type=float,
        default=(25.0, 75.0),
        metavar=("LO", "HI"),
        help="MDDSO bins and table spread",
    )
    p.add_argument(
        "--groups",
        nargs="*",
        type=int,
        default=(5, 6),
        help="reference groups by number of MDDSO orders",
    )
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.set_defaults(func=run)
    return p


if __name__ == "__main__":  # pragma: no cover - convenience for development
    ap = argparse.ArgumentParser(prog="savo")
    register(ap.add_subparsers(dest="command", required=True))
    a = ap.parse_args()
    sys.exit(a.func(a))
