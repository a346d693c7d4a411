"""Does a warm start want a colder start? The suite's claim-(b) method (CCO's tree, its terminals
fixed, A_o = 0, C_o no worse than CCO's) with savo-fast's schedule started at several initial
acceptances (``t_init_accept``; savo-fast's is 0.7), at equal steps, on the suite's tissues.

    python bench/warm_schedule.py [--tissues a,b] [--accept 0.7,0.2,0.05,0.01] [--out DIR]

Prints per tissue and acceptance: the final A_wv (C_w + C_v), its ratio to CCO's, and the CPU
seconds to first beat CCO's A_wv; writes DIR/warm_schedule.json (default
bench/results/warm-schedule/).
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

import numpy as np

from savo_gui.commands.quality import _compile, baseline_scores, run_method
from savo_gui.commands.suite import (
    _BELOW,
    SUITE,
    _first_time,
    baseline_path,
    make_tissue,
    suite_methods,
)
from savo_gui.core.atomic import atomic_write_text
from savo_gui.core.params import FAST_STEPS_PER_TERMINAL, Params
from savo_gui.core.warmstart import engine_tree
from savo_gui.io.treecsv import read_tree_csv

HERE = Path(__file__).parent


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    small = [n for n, t in SUITE.items() if t.n_end <= 4000]
    ap.add_argument("--tissues", default=",".join(small))
    ap.add_argument("--accept", default="0.7,0.2,0.05,0.01")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", default=str(HERE / "results" / "warm-schedule"))
    args = ap.parse_args(argv)
    accepts = [float(a) for a in args.accept.split(",")]
    spec = suite_methods()["cco-fixed-ceiling"]["overrides"]
    out = {"method": "cco-fixed-ceiling", "seed": args.seed, "tissues": {}}
    compiled = False
    for name in args.tissues.split(","):
        tissue = make_tissue(name)
        csv = baseline_path(name)
        base = read_tree_csv(csv)
        nb = int(base.is_terminal.sum())
        b = baseline_scores(csv, tissue, Params(n_end=nb))
        initial, _ = engine_tree(base)
        root = initial.pos[0] * 1e3
        if not compiled:
            _compile(tissue, np.asarray(SUITE[name].root_mm, float))
            compiled = True
        steps = int(round(FAST_STEPS_PER_TERMINAL * nb))
        rows = {}
        for acc in accepts:
            p = Params.from_dict({**spec, "t_init_accept": acc, "n_end": nb, "steps": steps,
                                  "checkpoint_every_steps": min(steps, 10**7)})  # fmt: skip
            r = run_method(tissue, root, p, args.seed, 3600.0, "cpu", 40, True, None, initial)
            wv = r["rescored"]["A_wv(C_w+C_v)"]
            cco = b["A_wv(C_w+C_v)"] * _BELOW  # below by more than round-off, as the suite
            t = _first_time(r["curve"], "cpu_s", lambda q, cco=cco: q["A_wv(C_w+C_v)"] < cco)
            rows[str(acc)] = {"A_wv": wv, "ratio": wv / b["A_wv(C_w+C_v)"], "cpu_s": r["cpu_s"],
                              "cpu_s_to_beat": t, "C_o": r["rescored"]["C_o"]}  # fmt: skip
            print(f"{name:20s} accept {acc:<5g} A_wv {wv:8.3f} ({wv / b['A_wv(C_w+C_v)']:.4f} of "
                  f"CCO's) beat at {t if t is None else round(t, 1)} of {r['cpu_s']:.1f} CPU s",
                  flush=True)  # fmt: skip
        out["tissues"][name] = {"cco_A_wv": b["A_wv(C_w+C_v)"], "by_accept": rows}
    out["load_average"] = list(os.getloadavg())
    d = Path(args.out)
    d.mkdir(parents=True, exist_ok=True)
    atomic_write_text(d / "warm_schedule.json", json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
