"""Does a warm start want a colder start? The suite's claim-(b) method (CCO's tree, its terminals
fixed, A_o = 0, C_o no worse than CCO's) with savo-fast's schedule started at several initial
acceptances (``t_init_accept``; savo-fast's is 0.7), at equal steps, on the suite's tissues.

    python bench/warm_schedule.py [--tissues a,b] [--accept 0.7,0.2,0.05,0.01] [--out DIR]

Prints per tissue and acceptance: the final A_wv (C_w + C_v), its ratio to CCO's, and the CPU
seconds to first beat CCO's A_wv; writes DIR/warm_schedule.json (default
bench/results/warm-schedule/). The runs are the suite's own (``suite_benchmark`` with these
methods), so a run at 0.7 is the suite's ``cco-fixed-ceiling`` run, to the bit.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

from savo_gui.commands.suite import SUITE, suite_benchmark, suite_methods
from savo_gui.core.atomic import atomic_write_text

HERE = Path(__file__).parent


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    small = [n for n, t in SUITE.items() if t.n_end <= 4000]
    ap.add_argument("--tissues", default=",".join(small))
    ap.add_argument("--accept", default="0.7,0.2,0.05,0.01")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", default=str(HERE / "results" / "warm-schedule"))
    args = ap.parse_args(argv)
    ceiling = suite_methods()["cco-fixed-ceiling"]["overrides"]
    specs = {
        acc: {"overrides": {**ceiling, "t_init_accept": float(acc)}, "start": "cco"}
        for acc in args.accept.split(",")
    }
    out = {"method": "cco-fixed-ceiling", "seed": args.seed, "tissues": {}}
    for name in args.tissues.split(","):
        res = suite_benchmark([name], budget_s=3600.0, seed=args.seed, methods=specs)
        rec = res["tissues"][name]
        cco = rec["baseline"]["A_wv(C_w+C_v)"]
        rows = {}
        for acc, r in rec["methods"].items():
            wv = r["rescored"]["A_wv(C_w+C_v)"]
            t = rec["claims"]["per_method"][acc]["A_wv_time_s"]
            rows[acc] = {"A_wv": wv, "ratio": wv / cco, "cpu_s": r["cpu_s"],
                         "cpu_s_to_beat": t, "C_o": r["rescored"]["C_o"]}  # fmt: skip
            print(f"{name:20s} accept {acc:<5s} A_wv {wv:8.3f} ({wv / cco:.4f} of CCO's) beat "
                  f"at {t if t is None else round(t, 1)} of {r['cpu_s']:.1f} CPU s",
                  flush=True)  # fmt: skip
        out["tissues"][name] = {"cco_A_wv": cco, "by_accept": rows}
    out["load_average"] = list(os.getloadavg())
    d = Path(args.out)
    d.mkdir(parents=True, exist_ok=True)
    atomic_write_text(d / "warm_schedule.json", json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
