"""``savo bench --quality`` (and ``bench/quality.py``): best cost against time, per method.

Anneals one tissue (by default the svVascularize baseline's own tissue,
``../shared/data/peers/svv_mni_left_2mm_4000/tissue.nii.gz``, or the demo hemisphere), root
and N_end under a time budget with the paper's method and with each improvement, and prints,
as a table and (``--json``) as JSON, the best tree's terms against time: A_wv (C_w + C_v),
C_s, uncovered voxels and A_o C_o. The baseline tree (``tree.csv``) is scored by the same cost
code (:func:`savo_gui.io.rundir.score_tree`), and so is the final best tree of every method.
Writes ``quality.json`` and ``quality.png`` (matplotlib, Agg) into ``--out``.

Terms are always compared one by one: A_s C_s (A_s = 1e30) swamps any float total.

Time: the ``wall`` clock is what a user waits; the ``cpu`` clock is the process's CPU time,
i.e. time on one core, which is what a shared machine can still measure honestly. Both are
recorded at every point; ``--clock`` chooses which one the budget applies to. Initialisation
(including a constructive tree) counts; numba compilation does not (it is cached on disk).
A run that finishes its schedule inside the budget is reproducible bit for bit from its seed.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import resource
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..core.annealer import Annealer
from ..core.atomic import atomic_path, atomic_write_text
from ..core.params import FAST_STEPS_PER_TERMINAL, PRESETS, Params

__all__ = [
    "METHODS",
    "Method",
    "add_quality_arguments",
    "cmd_quality",
    "run_method",
    "baseline_scores",
    "quality_benchmark",
]

REPO = Path(__file__).resolve().parents[2]
PEER = REPO.parent / "shared" / "data" / "peers" / "svv_mni_left_2mm_4000"
PEER_ROOT_MM = (-14.0, 3.0, -21.0)


@dataclass(frozen=True)
class Method:
    """A named set of parameter overrides and its schedule length (steps per terminal)."""

    name: str
    doc: str
    overrides: dict
    steps_per_terminal: float = 20_000.0


def _fast() -> dict:
    return {k: v for k, v in PRESETS["savo-fast"].items() if k not in ("n_end", "steps")}


#: steps per terminal of each method's schedule, chosen so that each takes 100-200 s of one
#: core at N_end 4000 here (docs/quality.md): the paper's 25,000 (1e8 steps, ~1.5 us each
#: while hot); the measured schedule with the paper's cheap moves 100,000; savo-fast 42,500
PAPER_STEPS_PER_TERMINAL = 25_000.0


def _fast_steps_per_terminal() -> float:
    return float(FAST_STEPS_PER_TERMINAL)


def _variant(name: str, doc: str, change: dict, scale: float = 1.0) -> Method:
    return Method(name, doc, {**_fast(), **change}, scale * _fast_steps_per_terminal())


#: the methods compared, in order: the paper's, the schedule alone, the fast preset, the fast
#: preset without each of its improvements (leave-one-out), and with each option it leaves out
#: (at equal time: a slower move kind gets fewer steps)
METHODS: dict[str, Method] = {
    m.name: m
    for m in (
        Method(
            "paper",
            "the paper's method: random tree, T 1e12 -> 1e-10, its five moves",
            {},
            PAPER_STEPS_PER_TERMINAL,
        ),
        Method(
            "measured-T",
            "the paper's moves and random tree, temperature schedule measured from the run",
            {"t_schedule": "measured", "t_init_accept": 0.5, "t_final_ratio": 1e-6},
            100_000.0,
        ),
        Method(
            "savo-fast",
            "the savo-fast preset: constructive tree, measured schedule, local swaps, aimed "
            "terminal moves",
            _fast(),
            _fast_steps_per_terminal(),
        ),
        _variant(
            "fast-no-aimed",
            "savo-fast without aimed terminal moves (the preset before they won: 50,000 steps "
            "per terminal)",
            {"w_term_aim": 0.0},
            50_000 / FAST_STEPS_PER_TERMINAL,
        ),
        _variant(
            "fast-random-tree",
            "savo-fast from the paper's random initial tree",
            {"init_tree": "random"},
        ),
        _variant(
            "fast-paper-T",
            "savo-fast with the paper's schedule, T 1e12 -> 1e-10",
            {"t_schedule": "paper"},
        ),
        _variant(
            "fast-no-local-swaps",
            "savo-fast without local swaps (the paper's swap weight back)",
            {"w_swap_local": 0.0, "w_swap": 0.2},
        ),
        _variant(
            "fast+relax",
            "savo-fast with relaxed swaps (about 2.5 times slower per step)",
            {"swap_relax": "fermat"},
            0.4,
        ),
        _variant(
            "fast+fermat",
            "savo-fast with Fermat moves of bifurcations",
            {"w_bif_opt": 0.2},
            0.9,
        ),
        _variant("fast-2x-steps", "savo-fast with a schedule twice as long", {}, 2.0),
    )
}

_TERMS = ("A_wv(C_w+C_v)", "C_s", "uncovered_voxels", "A_o C_o")


def _peak_rss_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _point(ann: Annealer, wall: float, cpu: float) -> dict:
    b = ann.best_costs()
    w = b.weighted()
    cov = ann.supply_coverage(best=True)
    return {
        "wall_s": wall,
        "cpu_s": cpu,
        "step": ann.step,
        "temperature": ann.temperature,
        "A_wv(C_w+C_v)": w["A_wv(C_w+C_v)"],
        "C_s": int(b.c_s),
        "uncovered_voxels": cov["uncovered_voxels"],
        "A_o C_o": w["A_o C_o"],
        "C_w": b.c_w,
        "C_v": b.c_v,
        "C_o": b.c_o,
    }


def run_method(
    tissue,
    root_mm,
    params: Params,
    seed: int,
    budget_s: float,
    clock: str = "cpu",
    n_points: int = 40,
    rescore: bool = True,
    tree_csv=None,
    initial=None,
) -> dict:
    """Anneal under a time budget; return the curve of the best tree's terms and the final
    figures (``rescore``: the final best tree is also scored by the reference cost code;
    ``tree_csv``: the final best tree is written there, as a run directory's tree.csv;
    ``initial``: a warm start's engine tree, :class:`~savo_gui.core.annealer.Annealer`).

    Points are taken about every ``horizon / n_points`` seconds, the horizon being the budget
    or, when the schedule will end sooner, the time it will take at the speed measured so far
    (so a short run gets as many points as a long one); the time spent measuring them (a
    from-scratch recount of the supply spheres) is left out of both clocks. The chunks do not
    change the anneal (a run is the same step for step however it is cut).
    """
    w0 = time.perf_counter()
    c0 = time.process_time()
    paused = 0.0
    ann = Annealer(tissue, root_mm, params, seed, initial=initial)
    init_wall = time.perf_counter() - w0
    init_cpu = time.process_time() - c0

    def now():
        return time.perf_counter() - w0 - paused, time.process_time() - c0 - paused

    def measure():
        nonlocal paused
        wall, cpu = now()
        t = time.perf_counter()
        pt = _point(ann, wall, cpu)
        paused += time.perf_counter() - t
        return pt

    curve = [measure()]
    chunk = 10_000
    cut = False
    while not ann.done:
        wall, cpu = now()
        used = cpu if clock == "cpu" else wall
        if used >= budget_s:
            cut = True
            break
        t = time.perf_counter()
        rep = ann.run(chunk)
        dt = time.perf_counter() - t
        sps = rep.steps_per_second if dt > 0 else 1e6
        left = budget_s - (used + dt)
        horizon = min(budget_s, used + dt + (ann.steps_total - ann.step) / max(sps, 1.0))
        target = min(horizon / max(n_points, 1), max(left, 0.05))
        chunk = int(min(max(sps * target, 10_000), 50_000_000))
        curve.append(measure())
    final = curve[-1]
    out = {
        "seed": seed,
        "n_end": params.n_end,
        "steps": params.steps,
        "steps_done": ann.step,
        "finished_schedule": bool(ann.done),
        "cut_by_budget": cut,
        "init_wall_s": init_wall,
        "init_cpu_s": init_cpu,
        "wall_s": final["wall_s"],
        "cpu_s": final["cpu_s"],
        "steps_per_second_cpu": ann.step / max(final["cpu_s"] - init_cpu, 1e-9),
        "steps_per_second_wall": ann.step / max(final["wall_s"] - init_wall, 1e-9),
        "t_init_measured": (ann.probe or {}).get("t_init"),
        "engine_state_mib": ann.state_nbytes() / 2**20,
        "peak_rss_mib": _peak_rss_mib(),
        "best": {k: final[k] for k in _TERMS},
        "curve": curve,
        "params": params.to_dict(),
    }
    if rescore:
        from ..io.rundir import score_tree

        ref = score_tree(ann.best_tree(), tissue, params)
        out["rescored"] = _score_summary(ref)
    if tree_csv is not None:
        from ..io.treecsv import write_tree_csv

        write_tree_csv(ann.best_tree(), tree_csv)
        out["tree_csv"] = str(tree_csv)
    return out


def _score_summary(s: dict) -> dict:
    return {
        "A_wv(C_w+C_v)": s["weighted"]["A_wv(C_w+C_v)"],
        "C_s": int(s["C_s"]),
        "uncovered_voxels": int(s["uncovered_voxels"]),
        "A_o C_o": s["weighted"]["A_o C_o"],
        "C_w": s["C_w"],
        "C_v": s["C_v"],
        "C_o": s["C_o"],
        "terminals_outside_tissue": int(s["terminals_outside_tissue"]),
        "n_tissue_voxels": int(s["n_tissue_voxels"]),
    }


def baseline_scores(tree_csv, tissue, params: Params) -> dict:
    """The svVascularize tree scored by the project's own cost code (reference twin)."""
    from ..io.rundir import score_tree
    from ..io.treecsv import read_tree_csv

    tree = read_tree_csv(tree_csv)
    n_end = int(tree.is_terminal.sum())
    out = _score_summary(score_tree(tree, tissue, params.replace(n_end=n_end)))
    out["n_end"] = n_end
    out["source"] = str(tree_csv)
    return out


def _load_tissue(args):
    """(tissue, root_mm, name, baseline tree.csv or None) from the arguments."""
    if args.tissue_file:
        from ..io.volumes import load_labels_nifti

        tis = load_labels_nifti(args.tissue_file)
        root = _parse_root(args.root) if args.root else np.asarray(PEER_ROOT_MM)
        csv = Path(args.baseline) if args.baseline else None
        return tis, root, str(args.tissue_file), csv
    if args.tissue == "demo" and (PEER / "tissue.nii.gz").exists() and not args.demo:
        from ..io.volumes import load_labels_nifti

        tis = load_labels_nifti(PEER / "tissue.nii.gz")
        root = _parse_root(args.root) if args.root else np.asarray(PEER_ROOT_MM)
        csv = Path(args.baseline) if args.baseline else PEER / "tree.csv"
        return tis, root, str(PEER / "tissue.nii.gz"), csv
    from ..io.demo import load_demo

    d = load_demo()
    root = _parse_root(args.root) if args.root else np.asarray(d.root_mm, float)
    csv = Path(args.baseline) if args.baseline else None
    return d.tissue, root, "demo", csv


def _parse_root(text: str) -> np.ndarray:
    vals = [float(v) for v in text.replace(" ", "").split(",")]
    if len(vals) != 3:
        raise ValueError(f"--root expects X,Y,Z in mm, got {text!r}")
    return np.asarray(vals)


def _compile(tissue, root):
    """Compile (or load from numba's cache) every kernel outside the timings."""
    small = Params(
        n_end=16,
        steps=3000,
        checkpoint_every_steps=1000,
        **{**_fast(), "t_schedule": "measured", "w_term_aim": 0.01, "t_probe_moves": 50},
    )
    for p in (small, small.replace(init_tree="random")):
        Annealer(tissue, root, p, 0).run(3000)
    Annealer(tissue, root, Params(n_end=16, steps=1000), 0).run(1000)


def quality_benchmark(
    tissue,
    root_mm,
    n_end: int,
    steps: int | None,
    methods: list[str],
    budget_s: float,
    clock: str,
    seed: int,
    baseline_csv=None,
    n_points: int = 40,
    rescore: bool = True,
    progress=None,
    tree_dir=None,
) -> dict:
    """Every method's curve and final figures, and the baseline's scores (see module)."""
    _compile(tissue, root_mm)
    out = {
        "benchmark": "savo quality: best tree's cost terms against time",
        "n_end": n_end,
        "steps": steps,  # None: each method's own schedule length
        "budget_s": budget_s,
        "clock": clock,
        "seed": seed,
        "root_mm": [float(v) for v in root_mm],
        "n_tissue_voxels": tissue.n_tissue_voxels,
        "load_average": list(_loadavg()),
        "methods": {},
    }
    if baseline_csv is not None and Path(baseline_csv).exists():
        out["baseline"] = baseline_scores(baseline_csv, tissue, Params(n_end=n_end))
    for name in methods:
        m = METHODS[name]
        s = int(steps) if steps else int(round(m.steps_per_terminal * n_end))
        p = Params.from_dict({**m.overrides, "n_end": n_end, "steps": s,
                              "checkpoint_every_steps": max(min(s, 10**7), 1)})  # fmt: skip
        if progress:
            progress(f"{name}: {m.doc} ...")
        load0 = _loadavg()
        csv = None if tree_dir is None else Path(tree_dir) / f"tree-{name}.csv"
        res = run_method(tissue, root_mm, p, seed, budget_s, clock, n_points, rescore, csv)
        res["doc"] = m.doc
        res["load_average_before"] = list(load0)
        res["load_average_after"] = list(_loadavg())
        out["methods"][name] = res
        if progress:
            progress("  " + _row(name, res["best"], res))
    return out


def _loadavg():
    try:
        import os

        return os.getloadavg()
    except OSError:  # pragma: no cover - platform without it
        return (float("nan"),) * 3


def _row(name, best, res=None) -> str:
    s = (
        f"{name:22s} {best['A_wv(C_w+C_v)']:10.2f} {best['C_s']:10d} "
        f"{best['uncovered_voxels']:9d} {best['A_o C_o']:12.4g}"
    )
    if res is not None:
        s += (
            f" {res['steps_done']:10.3g} {res['steps_per_second_cpu']:9.3g}"
            f" {res['wall_s']:7.1f} {res['cpu_s']:7.1f}"
        )
    return s


def print_table(res: dict, fh=None):
    fh = fh or sys.stdout
    print(
        f"quality benchmark: N_end {res['n_end']}, "
        f"budget {res['budget_s']:g} s ({res['clock']} clock), seed {res['seed']}, "
        f"load average {', '.join(f'{v:.2f}' for v in res['load_average'])}",
        file=fh,
    )
    print(
        f"{'method':22s} {'A_wv(Cw+Cv)':>10s} {'C_s':>10s} {'uncovered':>9s} {'A_o C_o':>12s}"
        f" {'steps':>10s} {'steps/s':>9s} {'wall_s':>7s} {'cpu_s':>7s}",
        file=fh,
    )
    if "baseline" in res:
        print(_row(f"svv baseline ({res['baseline']['n_end']})", res["baseline"]), file=fh)
    for name, r in res["methods"].items():
        print(_row(name, r["best"], r), file=fh)
    base = res.get("baseline")
    if base and base["n_end"] != res["n_end"]:
        print(f"  (the baseline has {base['n_end']} terminals: not compared)", file=fh)
    elif base:
        for name, r in res["methods"].items():
            b = r["best"]
            win = b["A_wv(C_w+C_v)"] < base["A_wv(C_w+C_v)"] and b["C_s"] < base["C_s"]
            tag = "beats" if win else "does not beat"
            how = "finished its schedule" if r["finished_schedule"] else "cut by the budget"
            print(f"  {name}: {tag} the baseline on both terms ({how})", file=fh)


def plot(res: dict, path) -> Path:
    """Six panels against time (the benchmark's clock): each term of the best tree, the
    pumping term again on a linear scale near the baseline, and the temperature."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    key = "cpu_s" if res["clock"] == "cpu" else "wall_s"
    fig, axes = plt.subplots(2, 3, figsize=(15, 8.5), constrained_layout=True)
    base = res.get("baseline")
    if base is not None and base["n_end"] != res["n_end"]:
        base = None
    panels = [
        ("A_wv(C_w+C_v)", "log"),
        ("A_wv(C_w+C_v)", "zoom"),
        ("temperature", "log"),
        ("C_s", "log"),
        ("uncovered_voxels", "log"),
        ("A_o C_o", "log"),
    ]
    lows = []
    for ax, (term, scale) in zip(axes.flat, panels):
        for name, r in res["methods"].items():
            t = [p[key] for p in r["curve"]]
            y = [max(p[term], 1e-3) if term == "A_o C_o" else p[term] for p in r["curve"]]
            wide = name in ("paper", "savo-fast")
            ax.plot(t, y, label=name, lw=2.0 if wide else 1.0)
            if term == "A_wv(C_w+C_v)":
                lows.append(min(y))
        if base is not None and term in base:
            ax.axhline(max(base[term], 1e-3), color="k", ls="--", lw=1, label="svv baseline")
        ax.axvline(res["budget_s"], color="grey", ls=":", lw=1)
        if scale == "zoom":
            ref = base["A_wv(C_w+C_v)"] if base is not None else min(lows)
            ax.set_ylim(0.85 * min(min(lows), ref), 1.6 * ref)
            ax.set_title("best tree: A_wv(C_w+C_v), near the baseline")
        else:
            ax.set_yscale("log")
            ax.set_title(f"{'best tree: ' if term != 'temperature' else ''}{term}")
        ax.set_xlabel("CPU time on one core, s" if key == "cpu_s" else "wall time, s")
        ax.grid(alpha=0.3, which="both")
    axes[0, 0].legend(fontsize=7)
    fig.suptitle(
        f"SAVO quality benchmark, N_end {res['n_end']}, seed {res['seed']} "
        f"(load average {res['load_average'][0]:.1f})"
    )
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=100)
    plt.close(fig)
    return path


def add_quality_arguments(p: argparse.ArgumentParser):
    g = p.add_argument_group("quality benchmark (--quality)")
    g.add_argument("--budget-s", type=float, default=271.0, help="time budget per method")
    g.add_argument(
        "--clock",
        choices=["cpu", "wall"],
        default="wall",
        help="what the budget counts: wall time, or this process's CPU time (one core)",
    )
    g.add_argument(
        "--methods",
        default="paper,measured-T,savo-fast",
        help=f"comma-separated, or 'all': {', '.join(METHODS)}",
    )
    g.add_argument("--tissue-file", help="a 0/1/2 label NIfTI instead of the baseline's tissue")
    g.add_argument("--demo", action="store_true", help="the embedded demo hemisphere")
    g.add_argument("--root", help="root X,Y,Z in world mm (default: the baseline's)")
    g.add_argument("--baseline", help="a tree.csv to score beside the methods")
    g.add_argument("--out", default="bench-quality", help="folder for quality.json/.png")
    g.add_argument("--points", type=int, default=40, help="curve points per method")
    g.add_argument("--no-rescore", action="store_true", help="skip the reference scoring")
    g.add_argument(
        "--save-trees", action="store_true", help="write each method's best tree-NAME.csv to --out"
    )
    g.add_argument(
        "--suite",
        action="store_true",
        help="the tissue suite (docs/quality.md): each tissue's svv CCO tree (cached under "
        "bench/results/suite/, grown by bench/svv_suite.sh) against savo-fast from its own "
        "start and from CCO's tree with its terminals fixed and free; writes suite.json and "
        "suite.md to --out",
    )
    g.add_argument("--suite-tissues", help="comma-separated suite tissues (default: all of them)")
    g.add_argument(
        "--suite-methods",
        help="comma-separated suite methods (default: all of them; docs/quality.md lists them)",
    )
    g.add_argument(
        "--grow-missing",
        action="store_true",
        help="grow a suite tissue's missing CCO baseline with svVascularize first "
        "(bench/svv_suite.sh: svv in bench/.svv-venv, installed the first time)",
    )
    g.add_argument(
        "--merge",
        action="store_true",
        help="lay this run's tissues and methods over --out's suite.json instead of replacing "
        "it (a suite run in parts, or on several cores at once)",
    )
    g.add_argument(
        "--suite-results", help="folder of the cached svv trees (default bench/results/suite)"
    )


def cmd_suite(args: argparse.Namespace) -> int:
    from .suite import (
        SUITE,
        BaselineError,
        merge_suite,
        suite_benchmark,
        suite_claims_table,
        suite_methods,
        suite_tissue_table,
    )

    names = args.suite_tissues.split(",") if args.suite_tissues else list(SUITE)
    unknown = [n for n in names if n not in SUITE]
    if unknown:
        print(f"savo: error: unknown suite tissue(s) {', '.join(unknown)}", file=sys.stderr)
        return 2
    methods = args.suite_methods.split(",") if args.suite_methods else None
    bad = [m for m in methods or () if m not in suite_methods()]
    if bad:
        print(
            f"savo: error: unknown suite method(s) {', '.join(bad)}; the methods are "
            f"{', '.join(suite_methods())}",
            file=sys.stderr,
        )
        return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    commit = _commit()  # the code that runs is the code at the start
    log = None if args.json else (lambda s: print(s, flush=True))
    n_end = int(args.n_end) if args.n_end else None
    steps = int(args.steps) if args.steps else None
    try:
        res = suite_benchmark(names, budget_s=args.budget_s, seed=args.seed, clock=args.clock,
                              n_end=n_end, steps=steps, n_points=args.points, methods=methods,
                              results=args.suite_results, progress=log,
                              tree_dir=out if args.save_trees else None,
                              grow_missing=args.grow_missing)  # fmt: skip
    except BaselineError as e:
        print(f"savo: error: {e}", file=sys.stderr)
        return 1
    res["load_average"] = list(_loadavg())
    for rec in res["tissues"].values():  # which code and load gave the figures (a merged
        rec["commit"] = commit  # tissue may hold methods of several parts: each says its own)
        rec["load_average"] = res["load_average"]
        for m in rec["methods"].values():
            m["commit"] = commit
            m["load_average"] = res["load_average"]
    with _suite_lock(out):  # parts on several cores merge one after the other
        if args.merge and (out / "suite.json").exists():
            res = merge_suite(json.loads((out / "suite.json").read_text()), res)
        atomic_write_text(out / "suite.json", json.dumps(res, indent=1))
        md = "\n\n".join(suite_tissue_table(n, r) for n, r in res["tissues"].items())
        md += "\n\n### The claims\n\n" + suite_claims_table(res)
        atomic_write_text(out / "suite.md", md + "\n")
    if args.json:
        print(json.dumps(res))
    else:
        print(f"wrote {out / 'suite.json'} and {out / 'suite.md'}")
    return 0


@contextlib.contextmanager
def _suite_lock(out: Path):
    """An exclusive lock on ``out``'s suite.json for its read-merge-write."""
    import fcntl

    with open(out / ".suite.lock", "w") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def _commit() -> str | None:
    """The source's git commit (and "+dirty" if changed), None outside a git checkout."""
    import subprocess

    repo = Path(__file__).resolve().parents[2]

    def git(*a):
        return subprocess.run(
            ["git", "-C", str(repo), *a], capture_output=True, text=True, check=True
        ).stdout.strip()

    try:
        rev = git("rev-parse", "--short", "HEAD")
        dirty = git("status", "--porcelain", "-uno")
    except (OSError, subprocess.CalledProcessError):
        return None
    return rev + ("+dirty" if dirty else "")


def cmd_quality(args: argparse.Namespace) -> int:
    if getattr(args, "suite", False):
        return cmd_suite(args)
    tissue, root, name, csv = _load_tissue(args)
    n_end = int(args.n_end) if args.n_end else 4000
    steps = int(args.steps) if args.steps else None
    methods = list(METHODS) if args.methods == "all" else args.methods.split(",")
    unknown = [m for m in methods if m not in METHODS]
    if unknown:
        print(f"savo: error: unknown method(s) {', '.join(unknown)}", file=sys.stderr)
        return 2
    log = None if args.json else (lambda s: print(s, flush=True))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    res = quality_benchmark(tissue, root, n_end, steps, methods, args.budget_s, args.clock,
                            args.seed, csv, args.points, not args.no_rescore, log,
                            out if args.save_trees else None)  # fmt: skip
    res["tissue"] = name
    atomic_write_text(out / "quality.json", json.dumps(res, indent=1))
    png = plot(res, out / "quality.png")
    if args.json:
        print(json.dumps(res))
    else:
        print_table(res)
        print(f"wrote {out / 'quality.json'} and {png}")
    return 0
