"""``savo bench``: engine speed and memory, printed (a benchmark, never a timed test).

Measures steps/s of the incremental annealer over a whole schedule (T_init -> T_final) at
N_end terminals in the demo hemisphere at 2 mm (then, beside it, in the whole-brain demo with
its three inlets at 8192 terminals), the initialisation time, the peak memory, and
the same steps/s for a full-recomputation baseline on a small tree so the ratio is visible.
``bench/engine.py`` runs the same thing.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import sys
import time

import numpy as np

from ..core import kernels as K
from ..core.annealer import Annealer
from ..core.params import Params

__all__ = ["register", "engine_benchmark", "full_recompute_baseline"]


def _tissue(name: str):
    """(tissue, root mm, inlets or None): the demo hemisphere (one root), the whole-brain demo
    with its three inlets, or an ellipsoid."""
    if name in ("demo", "whole-brain"):
        from ..io.demo import load_demo
        from ..model.forest import Inlet

        d = load_demo("left-hemisphere" if name == "demo" else name)
        inlets = None if name == "demo" else tuple(Inlet(n, xyz) for n, xyz in d.inlets)
        return d.tissue, np.asarray(d.root_mm, float), inlets
    from ..core.tissue import ellipsoid_hemisphere

    t = ellipsoid_hemisphere(2.0)
    return t, np.array([-14.0, 0.0, -20.0]), None


def _peak_rss_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def full_recompute_baseline(tissue, root, n_end: int, steps: int, seed: int = 0) -> dict:
    """Steps/s of an annealer that recomputes the whole cost after every proposal.

    The same moves as the engine's (paper's weights), applied, then the cost recomputed from
    scratch (``kernels.rebuild_cache``), then reverted if Metropolis rejects. Temperature fixed
    at T_init so that the cost of a typical step is measured.
    """
    p = Params(n_end=n_end, steps=steps, init_swaps_per_node=100)
    ann = Annealer(tissue, root, p, seed)
    rng = np.random.default_rng(seed)
    cum = np.cumsum(p.move_weights)
    n = 2 * n_end
    tab, ps = ann.phys.tables, ann.phys.ps
    cw, cv, co, cs = K.rebuild_cache(ann.tree, ann.grid, ann.cache, tab, ps, n_end)
    t0 = time.perf_counter()
    for _ in range(steps):
        saved = ann.tree.copy()
        kind = int(np.searchsorted(cum, rng.random() * cum[-1], side="right"))
        if kind == 4:
            while True:
                a, b = rng.integers(1, n, size=2)
                if K.valid_pair(ann.tree.parent, ann.tree.nterm, a, b):
                    break
            K.apply_swap_topology(ann.tree, a, b)
        else:
            v = int(rng.integers(1, n_end)) if kind < 2 else int(rng.integers(n_end, n))
            d = p.d_small_m if kind in (0, 2) else p.d_large_m
            ann.tree.pos[v] += rng.uniform(-d, d, 3)
        new = K.rebuild_cache(ann.tree, ann.grid, ann.cache, tab, ps, n_end)
        dc = p.a_wv * (new[0] - cw + new[1] - cv) + p.a_o * (new[2] - co) + p.a_s * (new[3] - cs)
        if dc <= 0 or rng.random() < np.exp(-dc / p.t_init):
            cw, cv, co, cs = new
        else:
            for dst, src in zip(ann.tree, saved):
                dst[...] = src
    dt = time.perf_counter() - t0
    return {"n_end": n_end, "steps": steps, "seconds": dt, "steps_per_second": steps / dt}


def engine_benchmark(
    n_end: int = 4096,
    steps: int = 20_000_000,
    tissue: str = "demo",
    seed: int = 0,
    init_swaps_per_node: float | None = None,
    baseline: bool = True,
) -> dict:
    tis, root, inlets = _tissue(tissue)
    kw = {} if init_swaps_per_node is None else {"init_swaps_per_node": init_swaps_per_node}
    p = Params(n_end=n_end, steps=steps, checkpoint_every_steps=max(steps, 1), **kw)
    # compile the kernels outside the timings
    Annealer(tis, root, Params(n_end=8, steps=2000, init_swaps_per_node=10), 0, inlets=inlets).run(
        2000
    )
    t0 = time.perf_counter()
    ann = Annealer(tis, root, p, seed, inlets=inlets)
    t_init = time.perf_counter() - t0
    curve = []
    t1 = time.perf_counter()
    c1 = time.process_time()
    while not ann.done:
        rep = ann.run(max(steps // 20, 1))
        curve.append(
            {
                "step": rep.step,
                "temperature": rep.temperature,
                "steps_per_second": rep.steps_per_second,
                "best_wv": rep.best.weighted()["A_wv(C_w+C_v)"],
                "best_C_s": rep.best.c_s,
            }
        )
    dt = time.perf_counter() - t1
    dc = time.process_time() - c1
    out = {
        "benchmark": "savo engine, whole schedule T_init -> T_final",
        "tissue": tis.name,
        "inlets": [i.name for i in ann.inlets],
        "voxel_mm": float(tis.voxel_size_mm[0]),
        "n_end": n_end,
        "steps": steps,
        "seconds": dt,
        "steps_per_second": steps / dt,
        "cpu_seconds": dc,
        "steps_per_cpu_second": steps / dc if dc > 0 else float("nan"),
        "load_average_1min": os.getloadavg()[0],
        "init_seconds": t_init,
        "init_swaps_per_node": p.init_swaps_per_node,
        "init_fraction_of_1e8_steps": t_init / (t_init + 1e8 / (steps / dt)),
        "peak_rss_mib": _peak_rss_mib(),
        "paper_steps_per_second_estimate": 4e4,
        "speedup_vs_paper": (steps / dt) / 4e4,
        "best_A_wv(C_w+C_v)": ann.best_costs().weighted()["A_wv(C_w+C_v)"],
        "best_C_s": ann.best_costs().c_s,
        "curve": curve,
    }
    if baseline and inlets is None:
        small = 256
        base = full_recompute_baseline(tis, root, small, 300, seed)
        inc = Annealer(
            tis,
            root,
            Params(
                n_end=small, steps=2_000_000, t_init=1e12, t_final=1e12, init_swaps_per_node=100
            ),
            seed,
        )
        r = inc.run(2_000_000)
        out["baseline_full_recompute"] = base
        out["incremental_same_small_tree_steps_per_second"] = r.steps_per_second
        out["incremental_over_full_ratio"] = r.steps_per_second / base["steps_per_second"]
    return out


def register(sub):
    p = sub.add_parser(
        "bench",
        help="engine speed and memory benchmark",
        description="Anneal N_end terminals in the demo hemisphere over a whole "
        "schedule and print steps/s (and a full-recomputation baseline).",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--n-end", type=int, default=None, help="terminals (4096; --quality: 4000)")
    p.add_argument(
        "--steps", type=float, default=None, help="steps (2e7; --quality: per method, by N_end)"
    )
    p.add_argument(
        "--tissue",
        choices=["demo", "whole-brain", "ellipsoid"],
        default="demo",
        help="the demo hemisphere (one root; default), the whole-brain demo (three inlets) or "
        "an ellipsoid",
    )
    p.add_argument(
        "--whole-brain-n-end",
        type=int,
        default=8192,
        help="after the --tissue figure, the same benchmark on the whole-brain demo with its "
        "three inlets at this many terminals (default 8192; 0 skips it)",
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--init-swaps-per-node",
        type=float,
        default=None,
        help="override the paper's 1000 random swaps per node at initialisation",
    )
    p.add_argument("--no-baseline", action="store_true", help="skip the slow baseline")
    p.add_argument(
        "--quality",
        action="store_true",
        help="the quality benchmark (bench/quality): best cost against wall time",
    )
    from .quality import add_quality_arguments

    add_quality_arguments(p)
    p.set_defaults(func=cmd_bench)


def cmd_bench(args: argparse.Namespace) -> int:
    if args.quality or args.suite:  # the suite is a quality benchmark
        from .quality import cmd_quality

        return cmd_quality(args)
    res = engine_benchmark(
        args.n_end or 4096,
        int(args.steps or 2e7),
        args.tissue,
        args.seed,
        args.init_swaps_per_node,
        baseline=not args.no_baseline,
    )
    runs = [res]
    if args.tissue != "whole-brain" and args.whole_brain_n_end:
        runs.append(
            engine_benchmark(
                args.whole_brain_n_end,
                int(args.steps or 2e7),
                "whole-brain",
                args.seed,
                args.init_swaps_per_node,
                baseline=False,
            )
        )
    if args.json:
        print(json.dumps(res if len(runs) == 1 else {**res, "whole_brain": runs[1]}))
        return 0
    for r in runs:
        _print(r)
    sys.stdout.flush()
    return 0


def _print(res: dict) -> None:
    print(
        f"tissue {res['tissue']} at {res['voxel_mm']:g} mm, inlets {', '.join(res['inlets'])}, "
        f"N_end {res['n_end']}, {res['steps']:.3g} steps (whole schedule)"
    )
    print(
        f"  anneal: {res['seconds']:.1f} s, {res['steps_per_second']:.3g} steps/s "
        f"({res['speedup_vs_paper']:.0f}x the paper's ~4e4 steps/s); "
        f"{res['steps_per_cpu_second']:.3g} steps per CPU second "
        f"(load average {res['load_average_1min']:.1f}: on a busy machine, the CPU figure)"
    )
    print(
        f"  initialisation: {res['init_seconds']:.2f} s "
        f"({100 * res['init_fraction_of_1e8_steps']:.1f} % of a 1e8-step run)"
    )
    print(f"  peak memory: {res['peak_rss_mib']:.0f} MiB")
    if "baseline_full_recompute" in res:
        b = res["baseline_full_recompute"]
        print(
            f"  full-recomputation baseline, N_end {b['n_end']}: "
            f"{b['steps_per_second']:.3g} steps/s; incremental on the same tree: "
            f"{res['incremental_same_small_tree_steps_per_second']:.3g} steps/s "
            f"(ratio {res['incremental_over_full_ratio']:.0f}x)"
        )
