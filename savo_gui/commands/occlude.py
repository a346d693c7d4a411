"""``savo occlude``: what if an inlet is blocked (or its flow reduced)?

    savo occlude RUN --inlet ICA-L --out RUN2 [--flow-ml-min F] [--steps S] [--quiet]

RUN2 starts from RUN's best forest without that inlet (its terminals re-hung on the other
trees), anneals it with RUN's parameters and seed, and writes the territory shift
(``territory_shift.nii.gz`` + label tables, ``feed_path_mm.nii.gz``, ``territory_shift.csv``;
:mod:`savo_gui.io.occlusion`). Rerunning the same command resumes RUN2.
"""

from __future__ import annotations

import sys
from pathlib import Path

from ..io.lock import DirectoryLock, LockOwner
from ..io.rundir import RunDirectory
from .run import USER_ERRORS, _count, _run_with_progress, user_error_exit


def register(sub):
    p = sub.add_parser(
        "occlude",
        help="what if an inlet is blocked: re-anneal a run's forest without it",
        description="Start a new run from RUN's best forest with one inlet blocked (or its "
        "flow reduced): its tissue is taken over by the other inlets' trees as the forest is "
        "annealed again. Writes a run directory (--out) with the territory shift: which "
        "voxels changed inlet (territory_shift.nii.gz, with label tables for ITK-SNAP, "
        "FSLeyes and 3D Slicer), how far along the vessels each voxel is now fed from "
        "(feed_path_mm.nii.gz) and a table (territory_shift.csv).",
    )
    p.add_argument("run", metavar="RUN", help="a finished or stopped run directory")
    p.add_argument("--inlet", required=True, metavar="NAME", help="the inlet to block")
    p.add_argument(
        "--flow-ml-min",
        type=float,
        metavar="F",
        help="reduce the inlet's flow to F ml/min instead of blocking it (a stenosis)",
    )
    p.add_argument("--out", required=True, metavar="DIR", help="the new run directory")
    p.add_argument("--steps", type=_count, help="annealing steps of the new run (default: RUN's)")
    p.add_argument(
        "--restart-temperature",
        choices=("low", "as-run"),
        default="as-run",
        help="start the re-anneal at the run's own starting temperature (as-run, the default) "
        "or cold (low: the measured schedule from an acceptance of 0.05)",
    )
    p.add_argument("--chunk", type=_count, help="steps per progress row")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_occlude)


def cmd_occlude(args) -> int:
    from ..io.occlusion import SHIFT_FILES, prepare, write_shift
    from ..io.rundir import default_chunk_steps

    lock = None
    try:
        run = RunDirectory.open(args.run)
        out = Path(args.out)
        lock = DirectoryLock(out, LockOwner.current(f"savo occlude --out {out}"))
        for note in lock.acquire():
            print(f"savo: {note}", file=sys.stderr)
        rd = prepare(run, args.inlet, out, args.flow_ml_min, args.steps, args.restart_temperature)
        left = ", ".join(i.name for i in rd.inlets)
        what = rd.source.get("occlusion", "blocked")
        print(f"savo: {args.inlet} {what}; the forest of {left} -> {rd.path}", file=sys.stderr)
        code = _run_with_progress(
            rd, args.chunk or default_chunk_steps(rd.params), lock, quiet=args.quiet
        )
        if code != 0 or rd.status().get("state") != "finished":
            return code
        shift = write_shift(run, rd)
        moved = shift.changed
        print(
            f"savo: {int(moved.sum()):,} of {moved.size:,} tissue voxels "
            f"({moved.sum() * shift.voxel_ml:.1f} ml) changed inlet; "
            f"{', '.join(SHIFT_FILES)} in {rd.path}",
            file=sys.stderr,
        )
        return 0
    except (*USER_ERRORS, OSError) as e:
        return user_error_exit(e, args.out)
    finally:
        if lock is not None:
            lock.release()
