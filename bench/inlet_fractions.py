"""Which inlet feeds how much of each hemisphere: a forest run's territories against the
published arterial territories (issue 17, "Realism, measured"; docs/analysis.md).

    python bench/inlet_fractions.py RUN [RUN ...] [--json]

For every run directory (a finished whole-brain forest, e.g. ``savo run --demo whole-brain``)
it reads ``territories.nii.gz`` (each tissue voxel labelled by the inlet feeding it) and
``tissue.nii.gz`` and prints, per hemisphere (world x < 0 left, x > 0 right; the voxels on
x = 0 are counted apart), the percentage of its tissue fed by each inlet, beside the published
figures: the anterior circulation (ICA: ACA + MCA) about 70 %, the posterior (PCA +
vertebrobasilar) about 30 % of each hemisphere (Johns Hopkins digital arterial territories
atlas, Liu et al. 2023: ACA 21 %, MCA 49 %, PCA 16 %, VB 13 % of the left hemisphere).
Also the share of each inlet's terminals and its inlet radius (cost.json ``per_inlet``).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import nibabel as nib
import numpy as np

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from savo_gui.io.rundir import RunDirectory  # noqa: E402

PUBLISHED = {"anterior (ICA)": 70.0, "posterior (BA)": 30.0}


def fractions(run: Path) -> dict:
    rd = RunDirectory.open(run)
    img = nib.load(run / "territories.nii.gz")
    lab = np.asarray(img.dataobj).astype(np.int64)
    tissue = rd.tissue.labels > 0
    ijk = np.argwhere(tissue)
    x = rd.tissue.voxel_to_world_mm(ijk)[:, 0]
    names = [i.name for i in rd.inlets]
    inlet = lab[tuple(ijk.T)] - 1
    out = {"run": str(run), "preset": rd.params.to_dict().get("t_schedule"), "inlets": names}
    for side, sel in (("left", x < 0), ("right", x > 0), ("midline", x == 0)):
        n = int(sel.sum())
        out[side] = {
            "voxels": n,
            **{nm: 100.0 * float(np.count_nonzero(inlet[sel] == k)) / max(n, 1)
               for k, nm in enumerate(names)},
        }  # fmt: skip
    cost = json.loads((run / "cost.json").read_text())
    out["per_inlet"] = {
        p["name"]: {
            "terminals_percent": 100.0 * p["n_terminals"] / rd.params.n_end,
            "flow_ml_per_min": p["flow_ml_per_min"],
            "inlet_radius_mm": p["inlet_radius_mm"],
        }
        for p in cost["per_inlet"]
    }
    out["steps"] = rd.params.steps
    out["n_end"] = rd.params.n_end
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="+", type=Path)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    res = [fractions(r) for r in args.runs]
    if args.json:
        print(json.dumps(res, indent=1))
        return 0
    for r in res:
        print(f"{r['run']}: N_end {r['n_end']}, {r['steps']:.3g} steps")
        for side, own in (("left", "ICA-L"), ("right", "ICA-R")):
            s = r[side]
            row = ", ".join(f"{n} {s[n]:.1f} %" for n in r["inlets"])
            print(f"  {side} hemisphere ({s['voxels']:,} voxels): {row}")
            if own in s and "BA" in s:
                print(
                    f"    its own ICA {s[own]:.1f} % (published ~70 %), the basilar "
                    f"{s['BA']:.1f} % (published ~30 %)"
                )
        for n, p in r["per_inlet"].items():
            print(
                f"  {n}: {p['terminals_percent']:.1f} % of the terminals, "
                f"{p['flow_ml_per_min']:.0f} ml/min, inlet radius {p['inlet_radius_mm']:.2f} mm"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
