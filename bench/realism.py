"""Realism study: ``python bench/realism.py [run|score|report|all] [--out bench/results/realism]``.

Grows SAVO trees in the embedded demo hemisphere with the paper's preset and the default preset
at 1024, 4096 and 16,384 terminals, three seeds each, and scores each tree against BraVa after
MRI-resolution emulation (``savo_gui.analysis.realism``, the score ``savo analyse`` prints).

* ``run``: grow the trees one after another (``savo run``), smallest first, into
  ``<out>/runs/<method>-n<N_end>-s<seed>/``. A finished run is skipped and an unfinished one
  resumes from its checkpoint, so a restart continues where the study stopped.
* ``score``: score every finished run not yet scored; one JSON line per run is appended to
  ``<out>/scores.jsonl`` (so scoring is incremental too).
* ``report``: the table (``<out>/realism.md``) and the figure (``<out>/realism.png``) of
  docs/analysis.md from ``scores.jsonl``.
* ``all`` (default): run, scoring each tree as soon as it is grown, then report.

Budgets. The default preset runs its own schedule (42,500 steps per terminal) at 1024 and 4096
terminals. The paper's preset asks for S = 1e10 steps whatever N_end; at the 2.4-5e5 steps/s
measured for it here that is 6-12 hours per tree, so the paper's method runs with
``--paper-steps-per-terminal`` (10,000: 1.0e7 and 4.1e7 steps at 1024 and 4096). At 16,384
terminals the machine (2 cores, load average 9 when the budget was chosen) gave 3.4e5 steps/s:
the default preset's own 7.0e8 steps would have taken some 35 minutes per tree and the paper's
at 10,000 per terminal 14, over two hours for the six trees (once the load fell, the one
``savo-fast42k`` tree took 255 s); both presets ran there with 5,000 steps per
terminal (8.2e7; ``--paper-steps-per-terminal 5000 --fast-steps-per-terminal 5000``), so the
16,384-terminal trees are less annealed than the smaller ones (docs/analysis.md says what
that does). Everything else is the presets'.
``--methods`` adds the variants of the study (``paper25k``: the paper's preset with 25,000 steps
per terminal, to show what the budget does; ``savo-fast42k``: the default preset with its own
schedule, where the study cut it; ``rex50``: the option of docs/analysis.md).

The study as run (``bench/results/realism/``)::

    python bench/realism.py run --sizes 1024,4096
    python bench/realism.py run --methods paper25k --sizes 1024
    python bench/realism.py run --sizes 16384 --paper-steps-per-terminal 5000 \\
        --fast-steps-per-terminal 5000
    python bench/realism.py run --methods rex50 --sizes 4096
    python bench/realism.py run --methods savo-fast42k --sizes 16384 --seeds 1
    python bench/realism.py score && python bench/realism.py report
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))  # this checkout's savo_gui, not an installed one
DEFAULT_OUT = HERE / "results" / "realism"
SIZES = (1024, 4096, 16384)
SEEDS = (1, 2, 3)


def method_args(method: str, n_end: int, paper_spt: int, fast_spt: int | None = None) -> list:
    """``savo run`` arguments of a study method at ``n_end`` terminals (``fast_spt``: the
    default preset's steps per terminal when not its own 42,500)."""
    if method == "savo-fast":
        steps = [] if fast_spt is None else ["--steps", str(fast_spt * n_end)]
        return ["--preset", "savo-fast", *steps]
    if method == "paper":
        return ["--preset", "paper", "--steps", str(paper_spt * n_end)]
    if method == "savo-fast42k":  # the default preset's own schedule where the study cut it
        return ["--preset", "savo-fast"]
    if method == "paper25k":
        return ["--preset", "paper", "--steps", str(25_000 * n_end)]
    if method in VARIANTS:
        return ["--preset", "savo-fast", *(a for kv in VARIANTS[method] for a in ("--set", kv))]
    raise SystemExit(f"unknown method {method!r}")


#: option variants of the default preset (method name -> --set NAME=VALUE list): the paper's
#: physiological exclusion radius (50 um; its text expects longer large vessels from it)
VARIANTS: dict[str, list[str]] = {"rex50": ["r_ex_m=50e-6"]}


def run_name(method: str, n_end: int, seed: int) -> str:
    return f"{method}-n{n_end}-s{seed}"


def is_finished(d: Path) -> bool:
    try:
        return json.loads((d / "status.json").read_text())["state"] == "finished"
    except (OSError, ValueError, KeyError):
        return False


def grow(out: Path, method: str, n_end: int, seed: int, paper_spt: int, fast_spt=None) -> Path:
    d = out / "runs" / run_name(method, n_end, seed)
    if is_finished(d):
        return d
    cmd = [sys.executable, "-m", "savo_gui.cli", "run", "--demo", "--n-end", str(n_end)]
    cmd += [*method_args(method, n_end, paper_spt, fast_spt), "--seed", str(seed), "--out", str(d)]
    cmd.append("--quiet")
    t0 = time.time()
    subprocess.run(cmd, check=True)
    (d / "wall_s.txt").write_text(f"{time.time() - t0:.1f}\n")
    return d


def scored_names(out: Path) -> set[str]:
    p = out / "scores.jsonl"
    if not p.exists():
        return set()
    return {json.loads(line)["run"] for line in p.read_text().splitlines() if line.strip()}


def load_reference():
    from savo_gui.analysis.compare import analyse_reference_set
    from savo_gui.io.trees import read_reference_trees

    return analyse_reference_set(read_reference_trees())


def comb_stats(m) -> dict:
    """How comb-like the tree is: per raw Strahler order of the parent, the mean r_p/r_d< and
    the share of branch points whose smaller daughter is under half the parent's radius."""
    import numpy as np

    b = m.bifurcations
    so = m.strahler[b.parent_segment]
    x = b.r_small_mm / b.r_parent_mm
    out = {}
    for o in np.unique(so):
        sel = so == o
        out[int(o)] = {
            "n": int(sel.sum()),
            "ratio_small_mean": float(np.mean(b.ratio_small[sel])),
            "small_under_half": float(np.mean(x[sel] < 0.5)),
            "length_mean_mm": float(np.mean(m.segments.length_mm[m.strahler == o])),
        }
    return out


def score_tree(tree, reference, *, r_c_mm=None, alias_fraction=0.2, seed=0) -> dict:
    """Realism of ``tree`` (MRI-emulated) and the diagnostics of the causes study."""
    import numpy as np

    from savo_gui.analysis.morphometry import morphometry
    from savo_gui.analysis.mri_emulation import R_C_MM, emulate_mri
    from savo_gui.analysis.realism import realism_score

    r_c = R_C_MM if r_c_mm is None else r_c_mm
    raw = morphometry(tree)
    emu_tree = emulate_mri(tree, r_c, alias_fraction=alias_fraction, rng=seed)
    emu = morphometry(emu_tree)
    sc = realism_score(emu, reference, r_c_mm=r_c, raw=raw)
    segs = raw.segments
    esegs = emu.segments
    return {
        "fraction_in_band": sc.fraction_in_band,
        "n_in_band": sc.n_in_band,
        "n_cells": len(sc.cells),
        "gamma_ks": sc.gamma_ks,
        "gamma_ks_raw": sc.gamma_ks_raw,
        "tree_orders": sc.tree_orders,
        "reference_orders": sc.reference_orders,
        "cells": [[c.order, c.quantity, c.value, c.inside] for c in sc.cells],
        "raw_segments": int(segs.n),
        "raw_contracted": int(segs.n_contracted),
        "raw_short_fraction": float(np.mean(segs.length_mm < 0.1)),
        "raw_mddso_orders": int(raw.n_orders),
        "raw_comb": comb_stats(raw),
        "emu_segments": int(esegs.n),
        # chain merging: raw vessels merged into each emulated vessel
        "emu_merged_mean": float(np.mean(esegs.n_compartments)),
        "emu_length_mean_mm": float(np.mean(esegs.length_mm)),
        "emu_max_radius_mm": float(emu_tree.radius_mm[1:].max()),
        "raw_max_radius_mm": float(tree.radius_mm[1:].max()),
        "raw_terminal_radius_mm": float(np.median(tree.radius_mm[tree.is_terminal])),
    }


def score_run_directory(d: Path, reference) -> dict:
    """One line of scores.jsonl: the run, its cost and time, its realism and diagnostics, and
    the realism under other emulations (R_C, aliasing: is it the emulation?)."""
    from savo_gui.io.trees import read_tree

    method, n, seed = d.name.rsplit("-n", 1)[0], *d.name.rsplit("-n", 1)[1].split("-s")
    tree = read_tree(d / "tree.csv")
    cost = json.loads((d / "cost.json").read_text())
    status = json.loads((d / "status.json").read_text())
    with open(d / "progress.csv", encoding="utf-8") as fh:
        rows = fh.read().strip().splitlines()
    col = rows[0].split(",").index("seconds")  # seconds of each chunk
    run_s = sum(float(r.split(",")[col]) for r in rows[1:])
    row = {
        "run": d.name,
        "method": method,
        "n_end": int(n),
        "seed": int(seed),
        "steps": int(status["steps"]),
        "run_s": run_s,
        "pumping": cost["weighted"]["A_wv(C_w+C_v)"],
        "C_s": cost["C_s"],
        "uncovered": cost["uncovered_voxels"],
    }
    row.update(score_tree(tree, reference))
    variants = {}
    for name, kw in {
        "no_alias": {"alias_fraction": 0.0},
        "r_c_0.31": {"r_c_mm": 0.31},
        "r_c_0.31_no_alias": {"r_c_mm": 0.31, "alias_fraction": 0.0},
        "seed_1": {"seed": 1},
    }.items():
        v = score_tree(tree, reference, **kw)
        variants[name] = {k: v[k] for k in ("fraction_in_band", "gamma_ks", "tree_orders")}
        variants[name]["emu_length_mean_mm"] = v["emu_length_mean_mm"]
    row["emulation_variants"] = variants
    return row


def score(out: Path, runs: list[Path] | None = None) -> None:
    """Score every finished run not yet in scores.jsonl (appending, one line per run)."""
    done = scored_names(out)
    todo = [d for d in sorted((out / "runs").glob("*")) if d.is_dir() and is_finished(d)]
    todo = [d for d in todo if d.name not in done and (runs is None or d in runs)]
    if not todo:
        return
    reference = load_reference()
    with open(out / "scores.jsonl", "a", encoding="utf-8") as fh:
        for d in todo:
            row = score_run_directory(d, reference)
            fh.write(json.dumps(row) + "\n")
            fh.flush()
            print(f"scored {d.name}: fraction in band {row['fraction_in_band']:.2f}", flush=True)


def brava_calibration(reference) -> dict:
    """Each kept 5-order BraVa tree scored, as it is, against the other kept trees: what the
    score of a real tree looks like."""
    import numpy as np

    from savo_gui.analysis.compare import ReferenceSet
    from savo_gui.analysis.realism import realism_score

    fib, ks = [], []
    for i, m in enumerate(reference.kept):
        if m.n_orders != 5:
            continue
        others = ReferenceSet.from_analyses(reference.kept[:i] + reference.kept[i + 1 :])
        sc = realism_score(m, others, emulated=False, group=5)
        fib.append(sc.fraction_in_band)
        ks.append(sc.gamma_ks)
    q = np.percentile(fib, [25, 50, 75])
    five = [m for m in reference.kept if m.n_orders == 5]
    return {
        "mean_segment_length_mm": float(
            np.mean(np.concatenate([m.segments.length_mm for m in five]))
        ),
        "n_trees": len(fib),
        "fraction_in_band_p25_median_p75": [float(v) for v in q],
        "gamma_ks_median": float(np.median(ks)),
    }


def _rows(out: Path) -> list[dict]:
    p = out / "scores.jsonl"
    rows = [json.loads(line) for line in p.read_text().splitlines() if line.strip()]
    last = {r["run"]: r for r in rows}  # a run scored twice: the later line wins
    return list(last.values())


def report(out: Path) -> None:
    """``realism.md`` (the table of docs/analysis.md) and ``realism.png`` from scores.jsonl."""
    import numpy as np
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    rows = _rows(out)
    cal_path = out / "brava_calibration.json"
    if not cal_path.exists():
        cal_path.write_text(json.dumps(brava_calibration(load_reference()), indent=1) + "\n")
    cal = json.loads(cal_path.read_text())
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault((r["method"], r["n_end"]), []).append(r)

    def ms(vals, p=2):
        v = np.asarray(vals, dtype=float)
        if v.size == 1:
            return f"{v[0]:.{p}f}"
        return f"{v.mean():.{p}f} ± {v.std(ddof=1):.{p}f}"

    head = (
        "| method | N_end | seeds | steps | run s | A_wv(C_w+C_v) | fraction in band | "
        "gamma KS | emulated segments | mean emulated length mm | raw vessels merged per "
        "emulated one | raw segments < 0.1 mm | coincident | in band, R_C 0.31 mm |\n"
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    )
    lines = [head]
    for (method, n), rs in sorted(groups.items(), key=lambda kv: (kv[0][1], kv[0][0])):
        lines.append(
            f"| {method} | {n} | {len(rs)} | {rs[0]['steps']:.3g} "
            f"| {ms([r['run_s'] for r in rs], 0)} "
            f"| {ms([r['pumping'] for r in rs], 1)} "
            f"| {ms([r['fraction_in_band'] for r in rs])} | {ms([r['gamma_ks'] for r in rs])} "
            f"| {ms([r['emu_segments'] for r in rs], 0)} "
            f"| {ms([r['emu_length_mean_mm'] for r in rs], 1)} "
            f"| {ms([r['emu_merged_mean'] for r in rs], 1)} "
            f"| {ms([100 * r['raw_short_fraction'] for r in rs], 1)} % "
            f"| {ms([r['raw_contracted'] for r in rs], 1)} "
            f"| {ms([r['emulation_variants']['r_c_0.31']['fraction_in_band'] for r in rs])} |"
        )
    cal_q = cal["fraction_in_band_p25_median_p75"]
    lines.append("")
    lines.append(
        f"BraVa itself (each of the {cal['n_trees']} kept 5-order trees against the others): "
        f"fraction in band {cal_q[1]:.2f} (25-75 %: {cal_q[0]:.2f}-{cal_q[2]:.2f}), gamma KS "
        f"median {cal['gamma_ks_median']:.2f}; mean segment length "
        f"{cal['mean_segment_length_mm']:.1f} mm."
    )
    # cells: how often each order x quantity is in band, per method and N_end
    lines.append("")
    qs = ("radius", "length", "ratio_large", "ratio_small")
    lines.append("| method | N_end | " + " | ".join(f"{q} in band by order" for q in qs) + " |")
    lines.append("|---|---|" + "---|" * len(qs))
    for (method, n), rs in sorted(groups.items(), key=lambda kv: (kv[0][1], kv[0][0])):
        cells = []
        for q in qs:
            by_o = {}
            for r in rs:
                for o, qq, _v, inside in r["cells"]:
                    if qq == q:
                        by_o.setdefault(o, []).append(inside)
            cells.append(" ".join(f"{o}:{sum(v)}/{len(v)}" for o, v in sorted(by_o.items())))
        lines.append(f"| {method} | {n} | " + " | ".join(cells) + " |")
    (out / "realism.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))

    fig = Figure(figsize=(11, 3.6), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 3)
    methods = [m for m in ("paper", "savo-fast") if any(g[0] == m for g in groups)]
    for k, method in enumerate(methods):
        ns = sorted(n for m, n in groups if m == method)
        for ax, key in zip(axes[:2], ("fraction_in_band", "gamma_ks")):
            xs = [n for n in ns for _ in groups[(method, n)]]
            ys = [r[key] for n in ns for r in groups[(method, n)]]
            ax.plot(xs, ys, "o", color=f"C{k}", alpha=0.5)
            mean = [np.mean([r[key] for r in groups[(method, n)]]) for n in ns]
            ax.plot(ns, mean, "-", color=f"C{k}", label=method)
        xs = [n for n in ns for _ in groups[(method, n)]]
        ys = [r["emu_length_mean_mm"] for n in ns for r in groups[(method, n)]]
        axes[2].plot(xs, ys, "o", color=f"C{k}", alpha=0.5)
        axes[2].plot(
            ns,
            [np.mean([r["emu_length_mean_mm"] for r in groups[(method, n)]]) for n in ns],
            "-",
            color=f"C{k}",
            label=method,
        )
    axes[0].axhspan(cal_q[0], cal_q[2], color="0.85", label="a BraVa tree vs the rest (25-75 %)")
    axes[0].set_ylim(0, 1)
    axes[0].set_ylabel("fraction of cells in BraVa's 25-75 % band")
    axes[1].axhline(cal["gamma_ks_median"], color="0.5", ls=":", label="BraVa tree vs the rest")
    axes[1].set_ylabel("gamma: Kolmogorov-Smirnov distance")
    axes[2].axhline(cal["mean_segment_length_mm"], color="0.5", ls=":", label="BraVa 5-order trees")
    axes[2].set_ylabel("mean emulated segment length (mm)")
    sizes = sorted({n for _, n in groups})
    for ax in axes:
        ax.set_xscale("log", base=2)
        ax.set_xticks(sizes, [str(n) for n in sizes])
        ax.minorticks_off()
        ax.set_xlabel("terminals N_end")
        ax.legend(fontsize="small")
    fig.savefig(out / "realism.png", dpi=110)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("what", nargs="?", default="all", choices=("run", "score", "report", "all"))
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    ap.add_argument("--methods", default="savo-fast,paper")
    ap.add_argument("--sizes", default=",".join(map(str, SIZES)))
    ap.add_argument("--seeds", default=",".join(map(str, SEEDS)))
    ap.add_argument("--paper-steps-per-terminal", type=int, default=10_000)
    ap.add_argument("--fast-steps-per-terminal", type=int, default=None)
    a = ap.parse_args(argv)
    methods = a.methods.split(",")
    sizes = [int(s) for s in a.sizes.split(",")]
    seeds = [int(s) for s in a.seeds.split(",")]
    if a.what in ("run", "all"):
        for n in sizes:  # smallest first: a study cut short still has whole sizes
            for seed in seeds:
                for m in methods:
                    spt = a.paper_steps_per_terminal
                    d = grow(a.out, m, n, seed, spt, a.fast_steps_per_terminal)
                    print(f"grown {d.name}", flush=True)
                    if a.what == "all":
                        try:
                            score(a.out, [d])
                        except Exception as e:
                            print(f"not scored yet ({e!r}): run `score` later", flush=True)
    if a.what == "score":
        score(a.out)
    if a.what in ("report", "all"):
        report(a.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
