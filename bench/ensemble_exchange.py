"""Replica exchange (parallel tempering) against independent anneals at equal CPU time.

    python bench/ensemble_exchange.py [--replicas 4] [--trials 4] [--n-end 256] [--steps 2e6]
                                      [--ladder 10] [--every 1e5] [--json]

Each trial takes ``--replicas`` seeds. *Independent*: every seed anneals alone with the
paper's schedule (T_init -> T_final), as an ensemble does. *Exchange*: the same seeds anneal
side by side on a temperature ladder, replica k at T(t) * ladder^k (the same cooling factor
for all), and every ``--every`` steps neighbouring levels try to swap temperatures with the
parallel-tempering rule, accept with probability min(1, exp((1/T_i - 1/T_j)(E_i - E_j))),
alternating even and odd pairs. E differences are formed term by term before weighting (as
the engine does), so A_s C_s does not swallow the small terms. Both arms do replicas x steps
Metropolis steps, so their CPU time is equal up to the cost of the moves accepted.

The result of an arm is its best tree over all its replicas, compared per term: the supply
count C_s first, then A_o C_o + A_wv (C_w + C_v) (the exact objective, see
savo_gui.ensemble.summary.cost_key). The swap decisions depend only on the replicas' costs and
a seeded generator, so the result is the same however the replicas are distributed; this
script runs them in one process, one after another, to measure it.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time

import numpy as np

from savo_gui.core import kernels as K
from savo_gui.core.annealer import Annealer
from savo_gui.core.params import Params
from savo_gui.ensemble.summary import cost_key
from savo_gui.io.demo import load_demo


def _count(text: str) -> int:
    return int(float(text))


def _key(c):
    return cost_key(c.as_dict())


def _terms(c) -> dict:
    w = c.weighted()
    return {"C_s": c.c_s, "A_o C_o": w["A_o C_o"], "A_wv(C_w+C_v)": w["A_wv(C_w+C_v)"]}


def _delta(a, b) -> float:
    """E_a - E_b, term by term then weighted."""
    return (
        a.a_wv * ((a.c_w - b.c_w) + (a.c_v - b.c_v))
        + a.a_o * (a.c_o - b.c_o)
        + a.a_s * float(a.c_s - b.c_s)
    )


def independent(tissue, root, params, seeds) -> tuple:
    best, cpu = None, 0.0
    for s in seeds:
        t0 = time.process_time()
        ann = Annealer(tissue, root, params, s)
        ann.run(params.steps)
        cpu += time.process_time() - t0
        c = ann.best_costs()
        if best is None or _key(c) < _key(best):
            best = c
    return best, cpu


def exchange(tissue, root, params, seeds, ladder: float, every: int, rng_seed: int) -> tuple:
    t0 = time.process_time()
    anns = [
        Annealer(
            tissue,
            root,
            params.replace(t_init=params.t_init * ladder**k, t_final=params.t_final * ladder**k),
            s,
        )
        for k, s in enumerate(seeds)
    ]
    level_of = list(range(len(anns)))  # replica -> level
    holder = list(range(len(anns)))  # level -> replica
    rng = np.random.default_rng(rng_seed)
    tried = accepted = 0
    rnd = 0
    while not anns[0].done:
        for a in anns:
            a.run(every)
        for lo in range(rnd % 2, len(anns) - 1, 2):
            i, j = holder[lo], holder[lo + 1]  # i is the colder
            ti, tj = anns[i].temperature, anns[j].temperature
            x = (1.0 / ti - 1.0 / tj) * _delta(anns[i].current_costs(), anns[j].current_costs())
            tried += 1
            if x >= 0 or math.log(rng.random()) < x:
                accepted += 1
                anns[i].fs[K.F_T], anns[j].fs[K.F_T] = tj, ti
                holder[lo], holder[lo + 1] = j, i
                level_of[i], level_of[j] = lo + 1, lo
        rnd += 1
    cpu = time.process_time() - t0
    best = min((a.best_costs() for a in anns), key=_key)
    return best, cpu, accepted / max(tried, 1)


def _verdict(row) -> str:
    if row["tie"]:
        return "tie (the same best tree)"
    return "exchange wins" if row["exchange_wins"] else "independent wins"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--replicas", type=int, default=4)
    ap.add_argument("--trials", type=int, default=4)
    ap.add_argument("--n-end", type=_count, default=256)
    ap.add_argument("--steps", type=_count, default=2_000_000)
    ap.add_argument("--ladder", type=float, default=10.0, help="temperature ratio of levels")
    ap.add_argument("--every", type=_count, default=100_000, help="steps between exchanges")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    demo = load_demo()
    params = Params(n_end=args.n_end, steps=args.steps, checkpoint_every_steps=args.every)
    rows = []
    for t in range(args.trials):
        seeds = list(range(t * args.replicas, (t + 1) * args.replicas))
        ind, cpu_i = independent(demo.tissue, demo.root_mm, params, seeds)
        ex, cpu_x, acc = exchange(
            demo.tissue, demo.root_mm, params, seeds, args.ladder, args.every, 1000 + t
        )
        row = {
            "seeds": seeds,
            "independent": _terms(ind),
            "exchange": _terms(ex),
            "exchange_wins": _key(ex) < _key(ind),
            "tie": _key(ex) == _key(ind),
            "cpu_seconds": {"independent": cpu_i, "exchange": cpu_x},
            "swap_acceptance": acc,
        }
        rows.append(row)
        if not args.json:
            print(
                f"seeds {seeds[0]}-{seeds[-1]}: independent C_s {ind.c_s}, "
                f"A_o C_o {row['independent']['A_o C_o']:.6g}, A_wv(C_w+C_v) "
                f"{row['independent']['A_wv(C_w+C_v)']:.6g} ({cpu_i:.0f} s CPU) | exchange "
                f"C_s {ex.c_s}, A_o C_o {row['exchange']['A_o C_o']:.6g}, A_wv(C_w+C_v) "
                f"{row['exchange']['A_wv(C_w+C_v)']:.6g} ({cpu_x:.0f} s CPU, swaps accepted "
                f"{acc:.0%}) -> {_verdict(row)}",
                flush=True,
            )
    wins = sum(r["exchange_wins"] for r in rows)
    res = {
        "benchmark": "replica exchange vs independent anneals, equal steps, demo hemisphere",
        "n_end": args.n_end,
        "steps_per_replica": args.steps,
        "replicas": args.replicas,
        "ladder": args.ladder,
        "every": args.every,
        "trials": rows,
        "exchange_wins": wins,
        "ties": sum(r["tie"] for r in rows),
    }
    if args.json:
        print(json.dumps(res, indent=1))
    else:
        ties = sum(r["tie"] for r in rows)
        print(f"exchange wins {wins}, ties {ties}, loses {len(rows) - wins - ties} of {len(rows)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
