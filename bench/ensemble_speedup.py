"""Ensemble speed-up: N members on a local Dask cluster against the same N one after another.

    python bench/ensemble_speedup.py [--members 8] [--steps 1e7] [--n-end 4096] [--workers N]

Both halves run in this one invocation, on the demo hemisphere, with the same members (seeds
0..N-1, paper parameters but ``--steps`` and ``--n-end``). One after another: each member in
this process with :func:`savo_gui.io.rundir.execute`, exactly as ``savo run`` does, without
the start-up of a new process per member (so the baseline is, if anything, flattered). On the
cluster: :func:`savo_gui.ensemble.run_ensemble` on a new ``LocalCluster`` (one single-threaded
process per core), timed from starting the cluster to the last table written. The trees of
the two halves are compared byte for byte. Prints the wall times and their ratio, and the CPU
time each half used (for the ensemble: this process plus every worker process), so that
CPU / wall shows how many cores each half actually obtained: on a machine shared with other
work that, not the code, bounds the ratio. The 1-minute load average before, between and
after is printed too.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import sys
import tempfile
import time
from pathlib import Path

from savo_gui.core.params import Params
from savo_gui.ensemble import EnsembleSpec, available_cores, dask_client, run_ensemble
from savo_gui.io.demo import load_demo
from savo_gui.io.rundir import RunDirectory, execute


def _count(text: str) -> int:
    return int(float(text))


def _cpu_seconds() -> float:
    """CPU time (user + system) of this process so far."""
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--members", type=int, default=8)
    ap.add_argument("--steps", type=_count, default=10**7)
    ap.add_argument("--n-end", type=_count, default=4096)
    ap.add_argument("--workers", type=int, default=None, help="default: one per core")
    ap.add_argument("--json", action="store_true", help="print the result as JSON")
    ap.add_argument("--keep", metavar="DIR", help="work in DIR (default: a temporary folder)")
    args = ap.parse_args(argv)

    demo = load_demo()
    params = Params(n_end=args.n_end, steps=args.steps)
    spec = EnsembleSpec(
        tissue=demo.tissue,
        root_mm=demo.root_mm,
        base=params,
        seeds=list(range(args.members)),
        tissue_source="demo",
        command="bench/ensemble_speedup.py",
    )
    workers = args.workers or available_cores()
    with tempfile.TemporaryDirectory(prefix="savo-ens-bench-") as tmp:
        work = Path(args.keep or tmp)
        load0 = os.getloadavg()
        t0, c0 = time.perf_counter(), _cpu_seconds()
        for m in spec.members():
            rd = RunDirectory.create(
                work / "sequential" / m.name, demo.tissue, demo.root_mm, m.params, m.seed
            )
            execute(rd)
        t_seq, cpu_seq = time.perf_counter() - t0, _cpu_seconds() - c0
        load1 = os.getloadavg()
        t0, c0 = time.perf_counter(), _cpu_seconds()
        with dask_client(n_workers=workers, dashboard_address=None) as client:
            outcome = run_ensemble(spec, work / "ensemble", client)
            cpu_workers = sum(client.run(_cpu_seconds).values())  # new processes: all theirs
        t_par, cpu_par = time.perf_counter() - t0, _cpu_seconds() - c0 + cpu_workers
        load2 = os.getloadavg()
        same = all(
            (work / "sequential" / m.name / "tree.csv").read_bytes()
            == (work / "ensemble" / m.relpath / "tree.csv").read_bytes()
            for m in spec.members()
        )
    res = {
        "benchmark": "savo ensemble speed-up, demo hemisphere",
        "members": args.members,
        "steps": args.steps,
        "n_end": args.n_end,
        "cores": available_cores(),
        "workers": workers,
        "sequential_seconds": t_seq,
        "ensemble_seconds": t_par,
        "speedup": t_seq / t_par,
        "sequential_cpu_seconds": cpu_seq,
        "ensemble_cpu_seconds": cpu_par,
        "cores_obtained": {"sequential": cpu_seq / t_seq, "ensemble": cpu_par / t_par},
        "all_finished": outcome.complete,
        "trees_identical": same,
        "load_average_1min": [load0[0], load1[0], load2[0]],
    }
    if args.json:
        print(json.dumps(res, indent=1))
    else:
        print(
            f"{args.members} members x {args.steps:.3g} steps, N_end {args.n_end}, demo: "
            f"one after another {t_seq:.1f} s, ensemble on {workers} workers {t_par:.1f} s; "
            f"speed-up {t_seq / t_par:.2f}x (trees identical: {same}). CPU time {cpu_seq:.0f} s "
            f"/ {cpu_par:.0f} s, i.e. {cpu_seq / t_seq:.2f} / {cpu_par / t_par:.2f} cores "
            f"obtained; 1-min load average {load0[0]:.1f} / {load1[0]:.1f} / {load2[0]:.1f} "
            "before / between / after"
        )
    return 0 if outcome.complete and same else 1


if __name__ == "__main__":
    sys.exit(main())
