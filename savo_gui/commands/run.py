"""``savo run``: anneal one tree into a run directory (docs/run-directory.md)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from ..core.annealer import CheckpointError, RootError
from ..core.cco import check_terminals_fit
from ..core.forest import check_inlet_flows
from ..core.params import DEFAULT_PRESET, PRESETS, ParamError, Params, parameter_list, preset
from ..core.tissue import Tissue, TissueError
from ..core.warmstart import WarmStartError, check_initial
from ..io.demo import DEMO_NAMES
from ..io.errors import HemisphereError, InputError
from ..io.lock import DirectoryLock, LockHeld, LockOwner
from ..io.preparation import HEMISPHERES, TissuePreparation, tissue_facts
from ..io.rundir import (
    SIGNAL_EXIT,
    RunDirectory,
    RunDirError,
    default_chunk_steps,
    disk_error,
    execute,
)
from ..io.swc import SWCError
from ..io.treecsv import TreeCSVError
from ..io.trees import TreeInputError
from ..io.vtp import VTPError
from ..model.forest import ROOT_NAME, Inlet, InletError, check_inlets
from ..model.tree import TreeError

__all__ = [
    "register",
    "params_from_args",
    "add_param_arguments",
    "add_tissue_arguments",
    "preparation_from_args",
    "load_tissue_from_args",
    "tissue_and_root",
    "tissue_and_inlets",
    "inlets_from_args",
    "tissue_source",
]


def _count(text: str) -> int:
    """Accept 2e6, 2000000, 2_000_000 for step counts."""
    try:
        v = float(text.replace("_", ""))
    except ValueError as e:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from e
    if v != int(v) or v < 0:
        raise argparse.ArgumentTypeError(f"must be a whole non-negative number: {text!r}")
    return int(v)


class _ListParams(argparse.Action):
    """``--list-params``: print :func:`~savo_gui.core.params.parameter_list` and exit."""

    def __init__(self, option_strings, dest, help=None):
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS, help=help)

    def __call__(self, parser, namespace, values, option_string=None):
        sys.stdout.write(parameter_list())
        parser.exit(0)


def add_param_arguments(p: argparse.ArgumentParser):
    p.add_argument("--config", metavar="P.toml", help="parameter file (a [params] table)")
    p.add_argument(
        "--preset",
        choices=list(PRESETS),
        default=None,  # DEFAULT_PRESET; None tells "not given" (savo ensemble resumes a spec)
        help=f"start from a named preset (default {DEFAULT_PRESET}, the quality benchmark's "
        "winner; 'paper' for the paper's method exactly)",
    )
    p.add_argument("--n-end", type=_count, help="number of terminals N_end")
    p.add_argument("--steps", type=_count, help="annealing steps S (e.g. 2e6)")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="any parameter of the model by its name, in SI units as the name says "
        "(repeatable), e.g. gamma=3.0 or r_ex_m=150e-6 (the exclusion radius, 150 µm); "
        "--list-params lists every name with its display name and unit",
    )
    p.add_argument(
        "--list-params",
        action=_ListParams,
        help="list every parameter (name for --set, display name, SI unit, the unit the "
        "desktop application shows it in, the paper's value) and exit",
    )


def params_from_args(args) -> Params:
    # a preset asked for another N_end scales its schedule with it (savo-fast: 42,500 steps
    # per terminal), unless --steps says otherwise
    n_end = getattr(args, "n_end", None)
    base = preset(getattr(args, "preset", None) or DEFAULT_PRESET, n_end=n_end)
    if getattr(args, "config", None):
        base = Params.from_toml(args.config, base=base)
    over = {}
    if getattr(args, "n_end", None) is not None:
        over["n_end"] = args.n_end
    if getattr(args, "steps", None) is not None:
        over["steps"] = args.steps
    for item in getattr(args, "set", []) or []:
        if "=" not in item:
            raise ParamError(f"--set expects NAME=VALUE, got {item!r}")
        k, v = item.split("=", 1)
        v = v.strip()
        try:
            over[k.strip()] = float(v) if any(c in v for c in ".eE") else int(v)
        except ValueError:
            over[k.strip()] = v  # a named choice, e.g. init_topology=swaps
    return Params.from_dict(over, base=base)


def _labels(text: str) -> list[int]:
    """``3`` or ``2,41,255``: label values of a label map."""
    try:
        return [int(v) for v in text.replace(" ", "").split(",") if v]
    except ValueError as e:
        raise argparse.ArgumentTypeError(f"expected label values like 3 or 2,41: {text!r}") from e


def _midline(text: str) -> float | str:
    """``--midline``: an x position in mm, or ``estimate``."""
    if text.strip().lower() == "estimate":
        return "estimate"
    try:
        return float(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(
            f"expected an x position in mm or 'estimate': {text!r}"
        ) from e


#: the tissue sources: the flags each needs, as ``savo run`` names them
_SOURCES = {
    "--tissue": ("tissue",),
    "--grey with --white": ("grey", "white"),
    "--t1 with --mask": ("t1", "mask"),
    "--demo": ("demo",),
}


def add_tissue_arguments(p: argparse.ArgumentParser):
    """The tissue's source and preparation, --root and the label lists (shared by savo run
    and savo ensemble; read by :func:`load_tissue_from_args`)."""
    g = p.add_argument_group(
        "tissue",
        "one source (--tissue; --grey with --white; --t1 with --mask; or --demo), optionally "
        "prepared as the paper does (--hemisphere left --voxel-mm 2)",
    )
    g.add_argument(
        "--tissue",
        metavar="LABELS.nii.gz",
        help="label map: 0 outside, 1 grey, 2 white (or a FreeSurfer aseg/SynthSeg map)",
    )
    g.add_argument(
        "--grey",
        metavar="C1.nii.gz",
        help="grey matter probability map (SPM c1, FSL FAST pve_1), with --white",
    )
    g.add_argument("--white", metavar="C2.nii.gz", help="white matter probability map, with --grey")
    g.add_argument(
        "--threshold",
        type=float,
        metavar="T",
        help="with --grey/--white: a voxel is grey (white) where that probability is at least "
        "T and the larger of the two (default 0.5)",
    )
    g.add_argument(
        "--t1", metavar="T1.nii.gz", help="T1 image, segmented into grey and white in --mask"
    )
    g.add_argument("--mask", metavar="M.nii.gz", help="brain mask of --t1")
    g.add_argument(
        "--demo",
        nargs="?",
        const=DEMO_NAMES[0],
        choices=DEMO_NAMES,
        help="an embedded demo: the MNI left hemisphere (the default) or the whole brain "
        "(--demo whole-brain, with three inlets: ICA-L, ICA-R, BA)",
    )
    g.add_argument(
        "--voxel-mm",
        type=float,
        metavar="MM",
        help="downscale to MM voxels by majority vote, as the paper does (2); never finer "
        "than the file's voxels (default: keep them)",
    )
    g.add_argument(
        "--hemisphere",
        choices=HEMISPHERES,
        help="keep one hemisphere, cut at --midline before downscaling (default both)",
    )
    g.add_argument(
        "--midline",
        type=_midline,
        metavar="X|estimate",
        help="where --hemisphere cuts: world x in mm (default 0, the midline of MNI space), or "
        "'estimate' (the plane of the image's best left-right symmetry)",
    )
    p.add_argument(
        "--root",
        nargs=3,
        type=float,
        metavar=("X", "Y", "Z"),
        help="arterial root, world RAS mm: one inlet named root (default with --demo: the "
        "left ICA terminus)",
    )
    p.add_argument(
        "--inlet",
        nargs=4,
        action="append",
        metavar=("NAME", "X", "Y", "Z"),
        help="an arterial inlet, world RAS mm, one tree each (repeat: --inlet ICA-L X Y Z "
        "--inlet ICA-R X Y Z --inlet BA X Y Z); default with --demo: the demo's inlets",
    )
    p.add_argument(
        "--inlet-flow",
        nargs=2,
        action="append",
        metavar=("NAME", "ML_PER_MIN"),
        help="prescribe an inlet's flow in ml/min (e.g. measured by phase-contrast MRI; the "
        "anneal keeps its share of the terminals); the other inlets' flows are free",
    )
    p.add_argument(
        "--grey-labels",
        type=_labels,
        metavar="V[,V...]",
        help="values of --tissue that are grey matter (with --white-labels; every other value "
        "is outside); needed for maps that fit neither 0/1/2 nor FreeSurfer's labels",
    )
    p.add_argument(
        "--white-labels", type=_labels, metavar="V[,V...]", help="values that are white matter"
    )


def preparation_from_args(args) -> TissuePreparation | None:
    """The tissue the arguments ask for, as a recipe (None for ``--demo``); nothing is read.

    Raises ParamError, one line naming the fix, for no source, two sources, half a pair, or
    an option that does not fit the source."""

    def given(dest):
        return bool(getattr(args, dest, None))

    chosen = [flag for flag, dests in _SOURCES.items() if any(given(d) for d in dests)]
    if not chosen:
        raise ParamError(
            "give a tissue: --tissue LABELS.nii.gz, --grey C1.nii.gz --white C2.nii.gz, "
            "--t1 T1.nii.gz --mask M.nii.gz, or --demo"
        )
    if len(chosen) > 1:
        raise ParamError(
            f"give one tissue source, not {' and '.join(chosen)}: keep one of them "
            "(--tissue; --grey with --white; --t1 with --mask; --demo)"
        )
    for a, b in (("grey", "white"), ("t1", "mask")):
        if given(a) != given(b):
            have, miss = (a, b) if given(a) else (b, a)
            raise ParamError(f"--{have} needs --{miss} too ({_NEEDS[miss]})")
    grey, white = getattr(args, "grey_labels", None), getattr(args, "white_labels", None)
    if (grey is None) != (white is None):
        raise ParamError("give both --grey-labels and --white-labels, or neither")
    if grey is not None and not given("tissue"):
        raise ParamError("--grey-labels and --white-labels name values of a --tissue label map")
    threshold = getattr(args, "threshold", None)
    if threshold is not None and not given("grey"):
        raise ParamError("--threshold applies to --grey/--white probability maps only")
    hemisphere = getattr(args, "hemisphere", None) or "both"
    midline = getattr(args, "midline", None)
    if midline is not None and hemisphere == "both":
        raise ParamError("--midline says where --hemisphere left|right cuts: give --hemisphere")
    voxel_mm = getattr(args, "voxel_mm", None)
    if given("demo"):
        if voxel_mm is not None or hemisphere != "both":
            raise ParamError(
                "the embedded demo is prepared already (2 mm voxels): drop --voxel-mm and "
                "--hemisphere, or give the files to prepare with --tissue"
            )
        return None
    if given("tissue"):
        kind, paths = "labels", (args.tissue,)
    elif given("grey"):
        kind, paths = "probabilities", (args.grey, args.white)
    else:
        kind, paths = "t1", (args.t1, args.mask)
    try:
        return TissuePreparation(
            kind,
            paths,
            grey_labels=grey,
            white_labels=white,
            threshold=0.5 if threshold is None else threshold,
            voxel_mm=voxel_mm,
            hemisphere=hemisphere,
            midline=0.0 if midline is None else midline,
        )
    except InputError as e:
        raise ParamError(str(e)) from e


_NEEDS = {
    "white": "the white matter probability map",
    "grey": "the grey matter probability map",
    "mask": "the brain mask of the T1 image",
    "t1": "the T1 image the mask belongs to",
}


def load_tissue_from_args(args) -> Tissue:
    """The tissue the arguments ask for: the demo's, or the files read and prepared
    (:class:`~savo_gui.io.preparation.TissuePreparation`)."""
    prep = preparation_from_args(args)
    if prep is None:
        from ..io.demo import load_demo

        return load_demo(args.demo).tissue
    try:
        return prep.load()
    except HemisphereError as e:
        raise ParamError(f"{e} (--midline estimate, --midline X, or no --hemisphere)") from e


def tissue_source(args, tissue: Tissue) -> dict:
    """params.toml's ``[source]`` for the tissue the arguments gave: its name, its files and
    how it was prepared (docs/run-directory.md)."""
    prep = preparation_from_args(args)
    if prep is None:
        return {"tissue_name": tissue.name, "tissue_kind": "demo"}
    return {"tissue_name": tissue.name, **prep.as_source()}


def inlets_from_args(args, demo_inlets=None):
    """The inlets the arguments name (``--inlet``, ``--inlet-flow``, or ``--root``), else the
    demo's; ParamError naming the fix for a bad one."""
    given = getattr(args, "inlet", None) or []
    flows = getattr(args, "inlet_flow", None) or []
    if given and args.root is not None:
        raise ParamError(
            "give either --root X Y Z (one inlet) or --inlet NAME X Y Z (one per inlet), not both"
        )
    try:
        if given:
            inlets = []
            for name, *xyz in given:
                try:
                    pos = [float(v) for v in xyz]
                except ValueError:
                    raise ParamError(
                        f"--inlet {name} {' '.join(xyz)}: the position must be three numbers "
                        "in mm (X Y Z)"
                    ) from None
                inlets.append(Inlet(name, pos))
        elif args.root is not None:
            inlets = [Inlet(ROOT_NAME, args.root)]
        elif demo_inlets is not None:
            inlets = [Inlet(name, xyz) for name, xyz in demo_inlets]
        else:
            raise ParamError(
                "give --root X Y Z or --inlet NAME X Y Z (world mm) with a tissue file"
            )
        names = [i.name for i in inlets]
        for name, value in flows:
            if name not in names:
                raise ParamError(
                    f"--inlet-flow {name}: there is no inlet named {name} (the inlets are "
                    f"{', '.join(names)})"
                )
            try:
                flow = float(value)
            except ValueError:
                raise ParamError(
                    f"--inlet-flow {name} {value}: the flow must be a number of ml/min"
                ) from None
            k = names.index(name)
            inlets[k] = Inlet(name, inlets[k].xyz_mm, "prescribed", flow)
        return check_inlets(inlets)
    except InletError as e:
        raise ParamError(str(e)) from e


def describe_inlets(inlets) -> str:
    """``ICA-L (-14, 3, -21) mm free, BA (0, -20, -14) mm 150 ml/min``."""
    return ", ".join(
        f"{i.name} ({', '.join(f'{v:g}' for v in i.xyz_mm)}) mm "
        + (f"{i.flow_ml_per_min:g} ml/min" if i.prescribed else "free")
        for i in inlets
    )


def tissue_and_inlets(args):
    """The tissue and inlets a command asked for (``--demo [NAME]``, or a tissue with
    ``--root`` or ``--inlet``s)."""
    from ..io.root import check_root

    prep = preparation_from_args(args)  # a wrong choice of flags is told before any reading
    demo_inlets = None
    if prep is None:
        from ..io.demo import load_demo

        demo_inlets = load_demo(args.demo).inlets
    inlets = inlets_from_args(args, demo_inlets)  # before the tissue is read, too
    tissue = load_tissue_from_args(args)
    for inlet in inlets:
        check = check_root(tissue, inlet.xyz_mm, warn=False)
        if check.warning:
            what = "" if len(inlets) == 1 else f"inlet {inlet.name}: "
            print(f"savo: warning: {what}{check.warning}", file=sys.stderr)
    return tissue, inlets


def tissue_and_root(args):
    """The tissue and the first inlet's position (commands that take one root)."""
    tissue, inlets = tissue_and_inlets(args)
    return tissue, np.asarray(inlets[0].xyz_mm)


def register(sub):
    p = sub.add_parser(
        "run",
        help="anneal one tree into a run directory",
        description="Anneal one SAVO tree. Writes params.toml, tissue.nii.gz, "
        "tree.csv, cost.json, progress.csv and checkpoints into --out; "
        "rerunning the same command resumes from the last checkpoint.",
    )
    add_tissue_arguments(p)
    p.add_argument("--out", required=True, metavar="DIR", help="run directory")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    add_param_arguments(p)
    p.add_argument(
        "--init-tree",
        metavar="TREE",
        help="start from this tree instead of building one: a run directory, tree.csv, SWC or "
        "VTP (a CCO tree, a previous run); its terminals and topology are kept, made binary "
        "where they are not (docs/quality.md, warm starts); N_end is its terminal count and "
        "the root its root",
    )
    p.add_argument(
        "--fixed-terminals",
        action="store_true",
        help="terminals never move (terminal_positions=fixed): measured terminal positions, "
        "or a fair comparison with another tree's",
    )
    p.add_argument("--chunk", type=_count, help="steps per progress row")
    p.add_argument(
        "--resume-from-previous",
        action="store_true",
        help="when the latest checkpoint is refused (corrupt), resume from the one before it "
        "(checkpoint.prev.npz) instead",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_run)


def cmd_run(args) -> int:
    lock = None
    try:
        warm = _initial_tree(args)  # sets N_end and the root from the tree
        params = params_from_args(args)
        if args.fixed_terminals:
            params = params.replace(terminal_positions="fixed")
        tissue, inlets = tissue_and_inlets(args)
        source = tissue_source(args, tissue)
        print(f"savo: tissue {source['tissue_name']}: {tissue_facts(tissue)}", file=sys.stderr)
        if warm is not None:
            check_initial(warm[0], params.n_end, np.array([i.xyz_mm for i in inlets]) * 1e-3)
        else:
            check_terminals_fit(tissue, params.n_end)  # before anything is written
        check_inlet_flows(tissue, params, inlets)
        if len(inlets) > 1 or inlets[0].name != ROOT_NAME:
            print(f"savo: inlets {describe_inlets(inlets)}", file=sys.stderr)
        out = Path(args.out)
        # one writer per run directory: taken before anything in it is written
        lock = DirectoryLock(out, LockOwner.current(f"savo run --out {out}"))
        for note in lock.acquire():
            print(f"savo: {note}", file=sys.stderr)
        rd = RunDirectory.create(out, tissue, None, params, args.seed, source=source, inlets=inlets)
        if warm is not None:
            _keep_initial_tree(rd, warm, args.init_tree)
        print(
            f"savo: N_end {params.n_end}, {params.steps:.3g} steps, seed {args.seed} -> {rd.path}",
            file=sys.stderr,
        )
        return _run_with_progress(
            rd, args.chunk, lock, quiet=args.quiet, from_previous=args.resume_from_previous
        )
    except (*USER_ERRORS, *_TREE_ERRORS, OSError) as e:
        return user_error_exit(e, args.out)
    finally:
        if lock is not None:
            lock.release()


#: what a run-directory command reports in one line with exit status 2 (the user's input, a
#: held lock, a refused checkpoint: not a bug)
USER_ERRORS = (ParamError, TissueError, RootError, RunDirError, CheckpointError, LockHeld)


def user_error_exit(e: BaseException, out) -> int:
    """Print ``e`` in one line (a failed write as :func:`disk_error` words it): exit status 2."""
    if isinstance(e, OSError):
        e = disk_error(e, Path(e.filename or out))
    print(f"savo: error: {e}", file=sys.stderr)
    return 2


#: what a tree given to --init-tree can be refused with (a message for the user)
_TREE_ERRORS = (WarmStartError, TreeInputError, TreeCSVError, SWCError, VTPError, TreeError)


def _initial_tree(args):
    """The warm start (``--init-tree``): ``(engine tree, report)``, or None; sets
    ``args.n_end`` to its terminal count and ``args.root`` to its root where not given."""
    if not getattr(args, "init_tree", None):
        return None
    from ..io.initial_tree import warm_start

    tree, report = warm_start(args.init_tree, root_mm=args.root)
    n = tree.parent.size // 2
    if args.n_end is not None and args.n_end != n:
        raise ParamError(f"--n-end {args.n_end}: the initial tree has {n} terminals")
    args.n_end = n
    if args.root is None:
        args.root = [float(v) for v in tree.pos[0] * 1e3]
    print(f"savo: initial tree {args.init_tree}: {report.summary()}", file=sys.stderr)
    return tree, report


def _keep_initial_tree(rd, warm, source):
    """Write the warm start into the run directory; a rerun checks it is the same tree."""
    from ..io.initial_tree import (
        INIT_TREE_FILE,
        read_initial_tree,
        same_initial_tree,
        write_initial_tree,
    )

    tree, report = warm
    path = rd.path / INIT_TREE_FILE
    if path.exists():
        if not same_initial_tree(read_initial_tree(path), tree):
            raise RunDirError(
                f"{rd.path} was started from another initial tree; choose another --out folder"
            )
        return
    if rd.checkpoint_path.exists():
        raise RunDirError(f"{rd.path} already holds a run started without --init-tree")
    write_initial_tree(path, tree, report, source)


def _run_with_progress(rd: RunDirectory, chunk, lock, quiet=False, from_previous=False) -> int:
    from tqdm import tqdm

    bar = tqdm(
        total=rd.params.steps,
        unit="step",
        unit_scale=True,
        dynamic_ncols=True,
        disable=quiet or None,
        file=sys.stderr,
    )
    last = {"step": None}

    def on_report(rep, ann):
        bar.update(rep.step - (last["step"] if last["step"] is not None else bar.n))
        last["step"] = rep.step
        w = rep.best.weighted()
        bar.set_postfix_str(
            f"T={rep.temperature:.2e} wv={w['A_wv(C_w+C_v)']:.4g} "
            f"Cs={rep.best.c_s} Co={w['A_o C_o']:.3g}",
            refresh=False,
        )

    def notify(text):
        bar.write(f"savo: {text}", file=sys.stderr)

    try:
        res = execute(
            rd,
            chunk_steps=chunk or default_chunk_steps(rd.params),
            on_report=on_report,
            notify=notify,
            lock=lock,
            resume_from_previous=from_previous,
        )
    except KeyboardInterrupt:
        print(
            f"savo: stopped at once; the last checkpoint in {rd.path} is kept (rerun the "
            "command to resume from it)",
            file=sys.stderr,
        )
        return 130
    finally:
        bar.close()
    if res["state"] == "stopped" and res["signal"] is not None:
        print(
            f"savo: stopped at step {res['step']:,}; checkpoint saved in {rd.path} (rerun the "
            "command to resume)",
            file=sys.stderr,
        )
        return SIGNAL_EXIT[res["signal"]]
    c = res["cost"]
    print(
        f"savo: {res['state']} at step {res['step']}: A_wv(C_w+C_v) = "
        f"{c['weighted']['A_wv(C_w+C_v)']:.6g}, C_s = {c['C_s']} "
        f"({c['uncovered_voxels']} of {c['n_tissue_voxels']} voxels uncovered), A_o C_o = "
        f"{c['weighted']['A_o C_o']:.6g}; tree in {rd.path / 'tree.csv'}",
        file=sys.stderr,
    )
    return 0
