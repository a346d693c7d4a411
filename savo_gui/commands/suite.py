"""The tissue suite of ``savo bench --quality --suite``: tissues varied in what matters.

Each :class:`SuiteTissue` is an analytic shape (an implicit function in world mm) voxelised on a
grid of its own affine (rotation and anisotropic voxels: an oblique acquisition), grey matter
the tissue within ``grey_mm`` of its surface (or of one face), white the rest, with a root
inside or outside the tissue and a number of terminals; ``mni-left-2mm`` is the shared MNI
hemisphere (``mni-left-2mm-16k`` the same with 16,384 terminals). :func:`make_tissue` builds
one (deterministic: no random numbers), and the svv baselines (``bench/svv_suite.sh``) are
grown in exactly these volumes; :func:`suite_table` lists them (docs/quality.md).
:func:`suite_benchmark` is ``savo bench --quality --suite``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy import ndimage

from ..core.params import Params
from ..core.tissue import GREY, WHITE, Tissue

__all__ = [
    "SuiteTissue",
    "SUITE",
    "make_tissue",
    "merge_suite",
    "suite_claims_table",
    "suite_table",
]

REPO = Path(__file__).resolve().parents[2]
PEER = REPO.parent / "shared" / "data" / "peers" / "svv_mni_left_2mm_4000"


def _rot(axis: str, deg: float) -> np.ndarray:
    a = np.deg2rad(deg)
    c, s = np.cos(a), np.sin(a)
    i, j = {"x": (1, 2), "y": (2, 0), "z": (0, 1)}[axis]
    r = np.eye(3)
    r[i, i] = r[j, j] = c
    r[i, j], r[j, i] = -s, s
    return r


@dataclass(frozen=True)
class SuiteTissue:
    """One tissue of the suite (world mm; see the module's table)."""

    name: str
    doc: str
    #: "ellipsoid" (its x < 0 half), "full-ellipsoid", "sphere", "torus", "slab", "bean" or
    #: "mni"
    shape: str
    #: shape parameters (mm)
    size: tuple = ()
    voxel_mm: tuple = (2.0, 2.0, 2.0)
    #: rotations applied to the voxel axes, in order: (axis, degrees)
    rotations: tuple = ()
    #: grey matter: tissue within this distance of the surface (mm)
    grey_mm: float = 3.0
    #: "surface" (a shell) or "top" (only the face z > 0 of the shape is grey)
    grey_from: str = "surface"
    root_mm: tuple = (0.0, 0.0, 0.0)
    root: str = "inside"
    n_end: int = 1024
    feature: str = ""
    #: a fissure: (centre z mm, half-width mm, from x below this mm) cut out of the shape
    fissure: tuple | None = None


SUITE: dict[str, SuiteTissue] = {
    t.name: t
    for t in (
        SuiteTissue(
            "oblique-hemisphere",
            "the issue's tissue: an ellipsoidal hemisphere on an oblique, anisotropic grid with "
            "a thin grey shell and a lateral fissure, root outside its inferior pole",
            "ellipsoid",
            (45.0, 62.0, 50.0),
            (1.5, 2.0, 2.5),
            (("z", 20.0), ("x", 15.0)),
            grey_mm=2.0,
            root_mm=(-12.0, 0.0, -55.0),
            root="outside",
            n_end=2048,
            feature="fissure",
            fissure=(8.0, 2.5, -22.0),
        ),
        SuiteTissue(
            "grey-sphere",
            "a sphere, grey matter dominant (an 11 mm shell over a small white core), root at "
            "its centre, deep in white matter",
            "sphere",
            (36.0,),
            (2.0, 2.0, 2.0),
            grey_mm=11.0,
            root_mm=(0.0, 0.0, 0.0),
            root="inside",
            n_end=1024,
        ),
        SuiteTissue(
            "torus",
            "a torus (a hole through the tissue) on a grid rotated 30 degrees, 1.5 mm voxels, root "
            "inside the tube",
            "torus",
            (32.0, 11.0),
            (1.5, 1.5, 1.5),
            (("y", 30.0),),
            grey_mm=3.0,
            root_mm=(32.0, 0.0, 0.0),
            root="inside",
            n_end=512,
            feature="hole",
        ),
        SuiteTissue(
            "white-slab",
            "a flat slab, white matter dominant (grey only a 3 mm layer on its top face), "
            "3 x 3 x 1.5 mm voxels, root outside one edge",
            "slab",
            (60.0, 45.0, 12.0),
            (3.0, 3.0, 1.5),
            grey_mm=3.0,
            grey_from="top",
            root_mm=(-66.0, 0.0, 0.0),
            root="outside",
            n_end=256,
        ),
        SuiteTissue(
            "oblique-bean",
            "a concave, kidney-like body on a grid rotated about two axes, 2.5 mm voxels, half "
            "grey, root outside at its hilum",
            "bean",
            (50.0, 28.0, 22.0),
            (2.5, 2.5, 2.5),
            (("x", 25.0), ("z", -35.0)),
            grey_mm=5.0,
            root_mm=(0.0, -10.0, 0.0),
            root="outside",
            n_end=1024,
            feature="concavity",
        ),
        SuiteTissue(
            "fine-ellipsoid",
            "a whole ellipsoid on an oblique 1 mm grid (the suite's finest voxels), a 2 mm grey "
            "shell over white matter, root inside the white matter off its centre",
            "full-ellipsoid",
            (30.0, 24.0, 18.0),
            (1.0, 1.0, 1.0),
            (("x", 10.0), ("y", -20.0)),
            grey_mm=2.0,
            root_mm=(8.0, -4.0, 3.0),
            root="inside",
            n_end=2048,
            feature="1 mm voxels",
        ),
        SuiteTissue(
            "mni-left-2mm",
            "the MNI ICBM152 left hemisphere at 2 mm (shared data), root at the left ICA "
            "terminus below its base; CCO baseline grown by bench/svv_suite.sh (until it is, "
            "the shared svv tree: ../shared/data/peers/svv_mni_left_2mm_4000/README.md)",
            "mni",
            root_mm=(-14.0, 3.0, -21.0),
            root="outside",
            n_end=4000,
            feature="real anatomy",
        ),
        SuiteTissue(
            "mni-left-2mm-16k",
            "the same MNI left hemisphere and root with 16,384 terminals (about 6.6 tissue "
            "voxels per terminal); CCO baseline grown by bench/svv_suite.sh",
            "mni",
            root_mm=(-14.0, 3.0, -21.0),
            root="outside",
            n_end=16384,
            feature="real anatomy, 16,384 terminals",
        ),
    )
}


def _inside(t: SuiteTissue, x, y, z) -> np.ndarray:
    s = t.size
    if t.shape == "ellipsoid":  # the x < 0 half
        a, b, c = s
        m = ((x / a) ** 2 + (y / b) ** 2 + (z / c) ** 2 <= 1.0) & (x <= 0)
    elif t.shape == "full-ellipsoid":
        a, b, c = s
        m = (x / a) ** 2 + (y / b) ** 2 + (z / c) ** 2 <= 1.0
    elif t.shape == "sphere":
        m = x**2 + y**2 + z**2 <= s[0] ** 2
    elif t.shape == "torus":
        big, small = s
        m = (np.sqrt(x**2 + y**2) - big) ** 2 + z**2 <= small**2
    elif t.shape == "slab":
        a, b, c = s
        m = (np.abs(x) <= a) & (np.abs(y) <= b) & (np.abs(z) <= c)
    elif t.shape == "bean":  # an ellipsoid with a bite taken out of its -y side
        a, b, c = s
        m = (x / a) ** 2 + (y / b) ** 2 + (z / c) ** 2 <= 1.0
        m &= (x / (0.45 * a)) ** 2 + ((y + b) / (0.75 * b)) ** 2 + (z / (1.2 * c)) ** 2 > 1.0
    else:
        raise ValueError(t.shape)
    if t.fissure is not None:
        zc, half, x_below = t.fissure
        m &= ~((np.abs(z - zc) <= half) & (x <= x_below))
    return m


def _extent(t: SuiteTissue) -> float:
    return float(max(t.size)) + 2.0 * max(t.voxel_mm)


def make_tissue(t: SuiteTissue | str) -> Tissue:
    """The suite tissue ``t`` (a name or a :class:`SuiteTissue`) as a Tissue."""
    t = SUITE[t] if isinstance(t, str) else t
    if t.shape == "mni":
        from ..io.volumes import load_labels_nifti

        return load_labels_nifti(PEER / "tissue.nii.gz", name=t.name)
    rot = np.eye(3)
    for axis, deg in t.rotations:
        rot = _rot(axis, deg) @ rot
    m = rot @ np.diag(t.voxel_mm)
    minv = np.linalg.inv(m)
    e = _extent(t)
    root = np.asarray(t.root_mm, float)
    pts = [np.array([sx, sy, sz]) * e for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]
    pts.append(root)
    idx = np.array([minv @ p for p in pts])
    lo = np.floor(idx.min(axis=0)) - 2
    hi = np.ceil(idx.max(axis=0)) + 2
    shape = tuple(int(v) for v in hi - lo + 1)
    ijk = np.indices(shape).reshape(3, -1).T + lo
    world = ijk @ m.T
    inside = _inside(t, *world.T).reshape(shape)
    # keep the largest connected piece (a fissure must not cut off an island)
    lab, n = ndimage.label(inside)
    if n > 1:
        sizes = ndimage.sum(inside, lab, range(1, n + 1))
        inside = lab == (1 + int(np.argmax(sizes)))
    labels = np.zeros(shape, np.int8)
    labels[inside] = WHITE
    if t.grey_from == "top":
        wz = world[:, 2].reshape(shape)
        labels[inside & (wz >= t.size[2] - t.grey_mm)] = GREY
    else:
        d = ndimage.distance_transform_edt(np.pad(inside, 1), sampling=t.voxel_mm)[1:-1, 1:-1, 1:-1]
        labels[inside & (d <= t.grey_mm)] = GREY
    # crop to the tissue and the root, two voxels of margin
    keep = np.argwhere(inside)
    r_idx = minv @ root - lo
    a = np.minimum(keep.min(axis=0), np.floor(r_idx)).astype(int) - 2
    b = np.maximum(keep.max(axis=0), np.ceil(r_idx)).astype(int) + 3
    a = np.maximum(a, 0)
    labels = np.ascontiguousarray(labels[a[0] : b[0], a[1] : b[1], a[2] : b[2]])
    aff = np.eye(4)
    aff[:3, :3] = m
    aff[:3, 3] = m @ (lo + a)
    return Tissue(labels, aff, name=t.name)


def suite_table(names=None) -> str:
    """The suite as a markdown table (docs/quality.md)."""
    rows = [
        "| tissue | what | voxels (mm) | tissue voxels | grey ml / white ml | root | N_end |",
        "|---|---|---|---|---|---|---|",
    ]
    for name in names or SUITE:
        t = SUITE[name]
        tis = make_tissue(t)
        vox = "x".join(f"{v:g}" for v in tis.voxel_size_mm)
        rows.append(
            f"| {t.name} | {t.doc} | {vox} | {tis.n_tissue_voxels:,} | "
            f"{tis.grey_ml:.0f} / {tis.white_ml:.0f} | {t.root} | {t.n_end:,} |"
        )
    return "\n".join(rows)


# ---------------------------------------------------------------------- the suite benchmark
#: where the suite's svv trees are cached (bench/svv_suite.sh grows them)
SUITE_RESULTS = REPO / "bench" / "results" / "suite"
#: the command that regrows the cached svv trees
SVV_COMMAND = "bash bench/svv_suite.sh [NAME ...]"


#: the script that grows the baselines (svv in a virtual environment of its own)
SVV_SCRIPT = REPO / "bench" / "svv_suite.sh"


class BaselineError(RuntimeError):
    """A CCO baseline could not be grown (the message has the script's last lines)."""


def grow_baseline(name: str, results=None) -> Path:
    """Grow tissue ``name``'s CCO tree with svVascularize (``bench/svv_suite.sh NAME``: it
    installs svv 0.0.57 in bench/.svv-venv the first time, then grows the tree, a few
    minutes); returns its tree.csv. Raises :class:`BaselineError` with the script's last
    lines when it fails."""
    import os
    import subprocess
    import sys

    env = {**os.environ, "SAVO_PYTHON": sys.executable}
    if results is not None:
        env["SAVO_SUITE_RESULTS"] = str(results)
    r = subprocess.run(["bash", str(SVV_SCRIPT), name], env=env, capture_output=True, text=True)
    path = Path(results or SUITE_RESULTS) / name / "svv-tree.csv"
    if r.returncode != 0 or not path.exists():
        tail = "\n".join((r.stdout + r.stderr).strip().splitlines()[-5:])
        raise BaselineError(f"growing {name}'s CCO baseline failed ({SVV_SCRIPT}):\n{tail}")
    return path


def baseline_path(name: str, results=None) -> Path:
    """The tissue's cached svv tree (for the MNI hemisphere, the shared one unless regrown)."""
    p = Path(results or SUITE_RESULTS) / name / "svv-tree.csv"
    if not p.exists() and SUITE[name].shape == "mni" and SUITE[name].n_end == 4000:
        return PEER / "tree.csv"
    return p


def suite_methods() -> dict[str, dict]:
    """The suite's methods: parameter overrides on savo-fast, and where each starts.

    ``savo-fast`` is the default preset from its own start (claims a and c);
    ``cco-fixed`` starts from the CCO tree with its terminals fixed (claim b: the same
    terminals, so the same supply); ``cco-free`` starts from the CCO tree with its terminals
    free (claim c: what covering the tissue costs from CCO's own topology). The
    ``-no-exclusion`` variants set A_o = 0: CCO does not keep its wide vessels out of the
    tissue's depth (its trees carry an A_o C_o far above their pumping term), and these say
    what the pumping term is when SAVO is let off that constraint too (claim c).
    ``cco-fixed-ceiling`` is claim (b) as a strict improvement on every term: CCO's terminals
    fixed (the same C_s), A_o = 0 and no move accepted that raises C_o above CCO's tree's
    (``exclusion_ceiling = "initial"``), so the pumping term is minimised among trees no
    worse than CCO's on the other two."""
    from .quality import _fast

    fast = _fast()
    fixed = {**fast, "terminal_positions": "fixed"}
    ceiling = {**fixed, "a_o": 0.0, "exclusion_ceiling": "initial"}
    return {
        "savo-fast": {"overrides": fast, "start": "own"},
        "savo-fast-no-exclusion": {"overrides": {**fast, "a_o": 0.0}, "start": "own"},
        "cco-fixed": {"overrides": fixed, "start": "cco"},
        "cco-fixed-no-exclusion": {"overrides": {**fixed, "a_o": 0.0}, "start": "cco"},
        "cco-fixed-ceiling": {"overrides": ceiling, "start": "cco"},
        "cco-free": {"overrides": fast, "start": "cco"},
    }


#: "below" the baseline means below by more than round-off (the engine's running sums and the
#: reference scorer agree to about 1e-12)
_BELOW = 1.0 - 1e-9


def _clock_key(clock: str) -> str:
    """The curve points' time key of a clock ("cpu" or "wall")."""
    return "cpu_s" if clock == "cpu" else "wall_s"


def _first_time(curve, key, ok) -> float | None:
    for p in curve:
        if ok(p):
            return p[key]
    return None


def suite_benchmark(
    names,
    *,
    budget_s: float,
    seed: int,
    clock: str = "cpu",
    methods=None,
    n_end: int | None = None,
    steps: int | None = None,
    n_points: int = 40,
    results=None,
    baselines: dict | None = None,
    progress=None,
    tree_dir=None,
    grow_missing: bool = False,
) -> dict:
    """Every suite tissue's CCO baseline, scored by the reference cost code, and each method's
    curve and final figures, with the claims (a), (b), (c) judged per tissue.

    ``methods``: names of :func:`suite_methods` (default all), or a dict of specs of the same
    form, name -> {"overrides": ..., "start": "own" | "cco"}. ``n_end`` / ``steps`` override
    every tissue's (a tiny run); ``baselines`` maps a tissue
    name to a tree.csv to use instead of the cached svv tree; ``grow_missing`` grows a
    missing baseline with svVascularize first (:func:`grow_baseline`)."""
    from ..core.params import FAST_STEPS_PER_TERMINAL, Params
    from ..core.warmstart import engine_tree
    from ..io.treecsv import read_tree_csv
    from .quality import _compile, baseline_scores, run_method

    if isinstance(methods, dict):  # specs of one's own (bench/warm_schedule.py)
        specs = methods
    else:
        every = suite_methods()
        specs = {m: every[m] for m in (methods or every)}
    key = _clock_key(clock)
    out = {"benchmark": "savo quality suite", "clock": clock, "budget_s": budget_s,
           "seed": seed, "svv_command": SVV_COMMAND, "tissues": {}}  # fmt: skip
    compiled = False
    for name in names:
        t = SUITE[name]
        tissue = make_tissue(t)
        root = np.asarray(t.root_mm, float)
        csv = Path((baselines or {}).get(name) or baseline_path(name, results))
        if not compiled:
            _compile(tissue, root)
            compiled = True
        rec = {"doc": t.doc, "root": t.root, "voxel_mm": [float(v) for v in tissue.voxel_size_mm],
               "n_tissue_voxels": tissue.n_tissue_voxels, "grey_ml": tissue.grey_ml,
               "white_ml": tissue.white_ml, "methods": {}}  # fmt: skip
        if not csv.exists() and grow_missing and not baselines:
            if progress:
                progress(f"{name}: no CCO baseline at {csv}; growing it: {SVV_SCRIPT} {name}")
            csv = grow_baseline(name, results)
        base_tree = read_tree_csv(csv) if csv.exists() else None
        if base_tree is None:
            if progress:
                progress(f"{name}: no CCO baseline at {csv} (grow it: {SVV_COMMAND}); skipped")
            continue
        nb = int(base_tree.is_terminal.sum())
        ne = int(n_end or nb)
        rec["baseline"] = baseline_scores(csv, tissue, Params(n_end=nb))
        meta = csv.with_suffix(".json")
        if meta.exists():
            import json

            rec["baseline"]["svv"] = json.loads(meta.read_text())
        initial, report = engine_tree(base_tree)
        rec["warm_start"] = report.__dict__
        # the tree as the engine's root must sit where the tissue's root is
        root_cco = initial.pos[0] * 1e3
        for m, spec in specs.items():
            warm = spec["start"] == "cco"
            n = nb if warm else ne
            s = int(steps) if steps else int(round(FAST_STEPS_PER_TERMINAL * n))
            p = Params.from_dict({**spec["overrides"], "n_end": n, "steps": s,
                                  "checkpoint_every_steps": max(min(s, 10**7), 1)})  # fmt: skip
            if progress:
                progress(f"{name} ({n} terminals): {m} ...")
            csv_out = None
            if tree_dir is not None:
                (Path(tree_dir) / name).mkdir(parents=True, exist_ok=True)
                csv_out = Path(tree_dir) / name / f"tree-{m}.csv"
            res = run_method(
                tissue, root_cco if warm else root, p, seed, budget_s, clock, n_points,
                True, csv_out, initial if warm else None,
            )  # fmt: skip
            rec["methods"][m] = res
        rec["claims"] = _claims(rec, key)
        out["tissues"][name] = rec
        if progress:
            progress(suite_tissue_table(name, rec))
    return out


def _claims(rec: dict, key: str) -> dict:
    """Per method: below CCO on each term at the end, and the first time it was (the curve's
    clock); then the issue's three claims for the tissue."""
    b = rec["baseline"]
    wv, cs = b["A_wv(C_w+C_v)"], b["C_s"]
    per = {}
    for m, r in rec["methods"].items():
        s = r["rescored"]
        per[m] = {
            "A_wv_below": s["A_wv(C_w+C_v)"] < wv * _BELOW,
            "C_s_below": s["C_s"] < cs,
            "A_wv_time_s": _first_time(r["curve"], key, lambda p: p["A_wv(C_w+C_v)"] < wv * _BELOW),
            "C_s_time_s": _first_time(r["curve"], key, lambda p: p["C_s"] < cs),
            "both_time_s": _first_time(
                r["curve"], key, lambda p: p["C_s"] < cs and p["A_wv(C_w+C_v)"] < wv * _BELOW
            ),
        }
    out = {"per_method": per}
    if "cco-fixed-ceiling" in rec["methods"]:
        s = rec["methods"]["cco-fixed-ceiling"]["rescored"]
        out["b_every_term"] = bool(
            per["cco-fixed-ceiling"]["A_wv_below"]
            and s["C_s"] == cs
            and s["C_o"] <= b["C_o"] * (1.0 + 1e-9)
        )
    if "savo-fast" in per:
        out["a"] = per["savo-fast"]["C_s_below"]
        out["c_savo_fast_pumping_below"] = per["savo-fast"]["A_wv_below"]
    if "cco-fixed" in per:
        out["b"] = per["cco-fixed"]["A_wv_below"]
    if "cco-fixed-no-exclusion" in per:
        out["b_no_exclusion"] = per["cco-fixed-no-exclusion"]["A_wv_below"]
    if "savo-fast-no-exclusion" in per:
        out["c_no_exclusion_pumping_below"] = per["savo-fast-no-exclusion"]["A_wv_below"]
    return out


def _fmt_t(v) -> str:
    return "never" if v is None else f"{v:.1f}"


#: how the tables name the methods
LABELS = {
    "savo-fast": "savo-fast (default), own start",
    "savo-fast-no-exclusion": "savo-fast, A_o = 0, own start",
    "cco-fixed": "from CCO's tree, terminals fixed",
    "cco-fixed-no-exclusion": "from CCO's tree, terminals fixed, A_o = 0",
    "cco-fixed-ceiling": "from CCO's tree, terminals fixed, A_o = 0, C_o no worse than CCO's",
    "cco-free": "from CCO's tree, terminals free",
}


#: the paper's exclusion weight: every tree's C_o is shown weighted by it, whatever A_o its run
#: used (an A_o = 0 run's tree still has an exclusion cost under the paper's)
_PAPER_A_O = Params().a_o


def suite_claims_table(res: dict) -> str:
    """The claims, one row per tissue (docs/quality.md, "The claims")."""
    rows = [
        "| tissue | N_end | (a) C_s: savo-fast / CCO | (b) from CCO's tree, its terminals fixed, "
        "A_o = 0, C_o no worse: A_wv / CCO's | its C_o / CCO's | (b) terminals fixed, "
        "paper's cost: A_wv + A_o C_o / CCO's | (c) A_wv: savo-fast / CCO | (c) A_wv: "
        "savo-fast with A_o = 0 / CCO |",
        "|---|---|---|---|---|---|---|---|",
    ]

    def term(rec, m, key, fmt):
        r = rec["methods"].get(m)
        return "–" if r is None else format(r["rescored"][key], fmt)

    for name, rec in res["tissues"].items():
        b = rec["baseline"]
        fixed = rec["methods"].get("cco-fixed")
        paper = (
            "–"
            if fixed is None
            else f"{fixed['rescored']['A_wv(C_w+C_v)'] + _PAPER_A_O * fixed['rescored']['C_o']:.3g}"
        )
        co = rec["methods"].get("cco-fixed-ceiling")
        co = "–" if co is None else f"{co['rescored']['C_o'] / b['C_o']:.4f}"
        rows.append(
            f"| {name} | {b['n_end']:,} | {term(rec, 'savo-fast', 'C_s', ',')} / {b['C_s']:,} | "
            f"{term(rec, 'cco-fixed-ceiling', 'A_wv(C_w+C_v)', '.2f')} / "
            f"{b['A_wv(C_w+C_v)']:.2f} | {co} | {paper} / "
            f"{b['A_wv(C_w+C_v)'] + _PAPER_A_O * b['C_o']:.3g} | "
            f"{term(rec, 'savo-fast', 'A_wv(C_w+C_v)', '.2f')} / {b['A_wv(C_w+C_v)']:.2f} | "
            f"{term(rec, 'savo-fast-no-exclusion', 'A_wv(C_w+C_v)', '.2f')} / "
            f"{b['A_wv(C_w+C_v)']:.2f} |"
        )
    return "\n".join(rows)


def merge_suite(old: dict, new: dict) -> dict:
    """``new``'s tissues and methods laid over ``old``'s (a suite run in parts: one tissue or
    method at a time, or on two cores); the claims are judged again on the merged methods."""
    out = {**old, **{k: v for k, v in new.items() if k != "tissues"}}
    tissues = dict(old.get("tissues", {}))
    for name, rec in new["tissues"].items():
        if name in tissues:
            methods = {**tissues[name]["methods"], **rec["methods"]}
            rec = {**tissues[name], **rec, "methods": methods}
        rec["claims"] = _claims(rec, _clock_key(out.get("clock", "cpu")))
        tissues[name] = rec
    order = {n: i for i, n in enumerate(SUITE)}  # the suite's order, unknown names last
    out["tissues"] = dict(sorted(tissues.items(), key=lambda kv: order.get(kv[0], len(order))))
    return out


def suite_tissue_table(name: str, rec: dict) -> str:
    """One tissue's markdown table (docs/quality.md)."""
    b = rec["baseline"]
    svv = b.get("svv", {})
    grow = svv.get("domain_s", 0) + svv.get("tree_s", 0) if svv else None
    rows = [
        f"**{name}**: {rec['doc']}; {rec['n_tissue_voxels']:,} tissue voxels "
        f"({'x'.join(f'{v:g}' for v in rec['voxel_mm'])} mm), grey {rec['grey_ml']:.0f} ml, "
        f"white {rec['white_ml']:.0f} ml, root {rec['root']}.",
        "",
        "| tree | terminals | A_wv (C_w + C_v) | C_s | uncovered voxels | A_o C_o (A_o = 1e15) | "
        "steps | CPU s | CPU s to C_s < CCO's | to A_wv < CCO's | to both |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
        f"| svv CCO | {b['n_end']:,} | {b['A_wv(C_w+C_v)']:.2f} | {b['C_s']:,} | "
        f"{b['uncovered_voxels']:,} | {_PAPER_A_O * b['C_o']:.3g} | | "
        f"{'' if grow is None else f'{grow:.0f} (grown, wall)'} | | | |",
    ]
    per = rec.get("claims", {}).get("per_method", {})
    for m, r in rec["methods"].items():
        s = r["rescored"]
        c = per.get(m, {})
        rows.append(
            f"| {LABELS.get(m, m)} | {r['n_end']:,} | {s['A_wv(C_w+C_v)']:.2f} | {s['C_s']:,} | "
            f"{s['uncovered_voxels']:,} | {_PAPER_A_O * s['C_o']:.3g} | {r['steps_done']:.3g} | "
            f"{r['cpu_s']:.1f} | {_fmt_t(c.get('C_s_time_s'))} | "
            f"{_fmt_t(c.get('A_wv_time_s'))} | {_fmt_t(c.get('both_time_s'))} |"
        )
    return "\n".join(rows)
