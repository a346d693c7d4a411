"""``savo ensemble``: many anneals (seeds x swept parameters) on Dask (docs/ensemble.md)."""

from __future__ import annotations

import shlex
import signal
import sys
import threading
from pathlib import Path

from ..core.annealer import CheckpointError, RootError
from ..core.params import ParamError
from ..core.tissue import TissueError
from ..io.rundir import RunDirError
from .run import (
    _count,
    add_param_arguments,
    add_tissue_arguments,
    params_from_args,
    preparation_from_args,
    tissue_and_inlets,
)

__all__ = ["register", "cmd_ensemble"]


def register(sub):
    p = sub.add_parser(
        "ensemble",
        help="anneal many trees (seeds x parameter sets) on a Dask cluster",
        description="Anneal every combination of --seeds and --sweep values, one ordinary run "
        "directory per member under --out, on a local Dask cluster (one single-threaded "
        "process per core) or on an existing scheduler (--scheduler). Writes ensemble.toml, "
        "summary.csv, best.csv and spread.csv; rerunning the same command resumes.",
        epilog="example: savo ensemble --demo --n-end 256 --steps 2e6 --seeds 0-7 "
        "--sweep gamma=3.0,3.2 --out runs/ens",
    )
    add_tissue_arguments(p)
    p.add_argument(
        "--out",
        required=True,
        metavar="DIR",
        help="ensemble folder (alone, resumes the ensemble already in DIR)",
    )
    p.add_argument(
        "--seeds", metavar="LIST", help="seeds, e.g. 0-15 or 0,3,5-7 (both ends included)"
    )
    p.add_argument(
        "--sweep",
        action="append",
        default=[],
        metavar="NAME=V1,V2,...",
        help="a parameter and its values, SI units (repeatable; sets are all combinations)",
    )
    add_param_arguments(p)
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="an existing Dask scheduler (tcp://host:port, tls://host:port, or a "
        "--scheduler-file JSON); default: a local cluster",
    )
    p.add_argument(
        "--tls-ca-file",
        metavar="CA.pem",
        help="for a tls:// scheduler: the CA that signed the cluster's certificates "
        "(default: distributed.comm.tls.ca-file of the Dask configuration)",
    )
    p.add_argument(
        "--tls-cert",
        metavar="CERT.pem",
        help="for a tls:// scheduler: this client's certificate, signed by that CA "
        "(default: distributed.comm.tls.client.cert)",
    )
    p.add_argument(
        "--tls-key",
        metavar="KEY.pem",
        help="the key of --tls-cert, unless it is in that file "
        "(default: distributed.comm.tls.client.key)",
    )
    p.add_argument(
        "--connect-timeout",
        type=float,
        default=30.0,
        metavar="S",
        help="seconds to wait for the scheduler to answer (default 30)",
    )
    p.add_argument(
        "--workers", type=int, metavar="N", help="local cluster size (default: one per core)"
    )
    p.add_argument(
        "--dashboard",
        default="127.0.0.1:8787",
        metavar="HOST:PORT",
        help="local cluster dashboard address (default 127.0.0.1:8787; 'none': no dashboard "
        "and no HTTP server at all)",
    )
    p.add_argument("--chunk", type=_count, help="steps per progress row of each member")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_ensemble)


def spec_from_args(args):
    """The ensemble the arguments describe (or the one already in ``--out``)."""
    from ..ensemble.spec import SPEC_FILE, EnsembleError, EnsembleSpec, parse_seeds, parse_sweeps

    out = Path(args.out)
    given = any(
        getattr(args, k, None)
        for k in (
            *("demo", "tissue", "grey", "white", "t1", "mask", "voxel_mm", "hemisphere"),
            *("seeds", "sweep", "config", "preset", "n_end", "steps", "set"),
        )
    )
    if not given and (out / SPEC_FILE).exists():
        return EnsembleSpec.read_toml(out / SPEC_FILE)
    if not args.seeds:
        raise EnsembleError("give --seeds (e.g. 0-15)")
    params = params_from_args(args)
    tissue, inlets = tissue_and_inlets(args)
    return EnsembleSpec(
        tissue=tissue,
        root_mm=inlets[0].xyz_mm,
        inlets=inlets,
        base=params,
        seeds=parse_seeds(args.seeds),
        sweep=parse_sweeps(args.sweep),
        tissue_source=_described(args),
        command=shlex.join(["savo", *sys.argv[1:]]) if sys.argv else "",
    )


def _described(args) -> str:
    """ensemble.toml's ``tissue_source``: "demo", or the files and how they were prepared."""
    prep = preparation_from_args(args)
    return "demo" if prep is None else prep.describe()


class _Terminated(KeyboardInterrupt):
    """SIGTERM, handled as Ctrl-C is (the members stop at their next chunk, checkpointed)."""


def _raise_terminated(signum, frame):
    raise _Terminated


def cmd_ensemble(args) -> int:
    if threading.current_thread() is not threading.main_thread():
        return _cmd_ensemble(args)  # signal handlers belong to the main thread
    old = signal.signal(signal.SIGTERM, _raise_terminated)
    try:
        return _cmd_ensemble(args)
    finally:
        signal.signal(signal.SIGTERM, old)


def _cmd_ensemble(args) -> int:
    from ..ensemble import EnsembleError, LockHeld, dashboard_link, dask_client, run_ensemble
    from ..ensemble.cluster import tls_security

    try:
        spec = spec_from_args(args)
        members = spec.members()
        n_sets = len(spec.parameter_sets())
        print(
            f"savo: {spec.tissue.summary()}\nsavo: {len(members)} members "
            f"({n_sets} parameter set{'s' * (n_sets != 1)} x {len(spec.seeds)} seeds), "
            f"N_end {spec.base.n_end}, {spec.base.steps:.3g} steps each -> {args.out}",
            file=sys.stderr,
        )
        dash = None if str(args.dashboard).lower() == "none" else args.dashboard
        tls = (args.tls_ca_file, args.tls_cert, args.tls_key)
        with dask_client(
            args.scheduler,
            n_workers=args.workers,
            dashboard_address=dash,
            timeout_s=args.connect_timeout,
            security=tls_security(*tls) if any(tls) else None,
            on_note=lambda msg: print(f"savo: {msg}", file=sys.stderr),
        ) as client:
            n_workers = len(client.scheduler_info().get("workers", {}))
            where = args.scheduler or "a local cluster"
            print(f"savo: Dask: {where}, {n_workers} workers", file=sys.stderr)
            link = dashboard_link(client)
            if link:
                print(f"savo: Dask dashboard: {link}", file=sys.stderr)
            outcome = _run_with_progress(spec, args, client, run_ensemble)
    except KeyboardInterrupt as e:
        print(
            f"savo: stopped{' by SIGTERM' if isinstance(e, _Terminated) else ''}; the members' "
            f"checkpoints are kept in {args.out} (rerun the command to resume)",
            file=sys.stderr,
        )
        return 143 if isinstance(e, _Terminated) else 130
    except (
        EnsembleError,
        LockHeld,
        ParamError,
        TissueError,
        RootError,
        RunDirError,
        CheckpointError,
        OSError,
    ) as e:
        print(f"savo: error: {e}", file=sys.stderr)
        return 2
    _print_outcome(outcome, spec)
    return 0 if outcome.complete else 1


def _run_with_progress(spec, args, client, run_ensemble):
    from tqdm import tqdm

    members = spec.members()
    total = sum(m.params.steps for m in members if m.params is not None)
    bar = tqdm(
        total=total,
        unit="step",
        unit_scale=True,
        dynamic_ncols=True,
        disable=args.quiet or None,
        file=sys.stderr,
    )

    def on_progress(p):
        bar.n = p.steps_done
        bar.set_postfix_str(
            f"{p.finished}/{p.members} done, {p.running} running, {p.failed} failed, "
            f"{p.queued} queued, {p.steps_per_second:.3g} steps/s",
            refresh=False,
        )
        bar.refresh()

    def on_note(msg):
        bar.write(f"savo: {msg}", file=sys.stderr)

    try:
        return run_ensemble(
            spec,
            Path(args.out),
            client,
            chunk_steps=args.chunk,
            on_progress=on_progress,
            on_note=on_note,
        )
    finally:
        bar.close()


def _print_outcome(outcome, spec):
    from ..ensemble.summary import BEST_FILE, SPREAD_FILE, SUMMARY_FILE, best_table

    rows = outcome.rows
    fails = outcome.failed
    print(
        f"savo: {outcome.finished} of {len(rows)} members finished"
        f"{f' ({len(outcome.skipped)} already before this run)' if outcome.skipped else ''}"
        f", {len(fails)} failed, in {outcome.seconds:.1f} s",
        file=sys.stderr,
    )
    for r in fails:
        print(f"savo:   failed {r.member.name}: {r.message}", file=sys.stderr)
    header, body = best_table(spec, rows)
    ix = {h: i for i, h in enumerate(header)}
    for row in body:
        if row[ix["best_member"]] is None:
            print(f"savo: best of {row[0]}: none finished", file=sys.stderr)
            continue
        print(
            f"savo: best of {row[0]}: seed {row[ix['best_seed']]}, C_s = {row[ix['C_s']]}, "
            f"A_wv(C_w+C_v) = {row[ix['A_wv(C_w+C_v)']]:.6g}, "
            f"A_o C_o = {row[ix['A_o C_o']]:.6g}",
            file=sys.stderr,
        )
    out = outcome.out
    print(
        f"savo: tables: {out / SUMMARY_FILE}, {out / BEST_FILE}, {out / SPREAD_FILE}",
        file=sys.stderr,
    )
