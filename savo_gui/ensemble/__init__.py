"""Ensembles: many SAVO anneals (seeds x parameter sets) on a Dask cluster.

A tour (docs/ensemble.md has the user's view):

- :mod:`.spec` — what an ensemble is (:class:`EnsembleSpec`: tissue, root, base parameters,
  seeds, swept values) and its file ``ensemble.toml``; member names and folders.
- :mod:`.lock` — the lock file that keeps two ensembles from writing one folder, with stale
  lock detection (host + pid + process start time).
- :mod:`.member` — the task a worker runs for one member: resume its run directory from the
  checkpoint, anneal with :func:`savo_gui.io.rundir.execute`, report progress as Dask events.
- :mod:`.runner` — the client side: prepare and lock the folder, skip finished members,
  submit the others, follow them, book failures and worker deaths.
- :mod:`.summary` — ``summary.csv``, ``best.csv`` and ``spread.csv`` from the members' files,
  ranking costs exactly (never by a float total).
- :mod:`.cluster` — a local cluster sized to the machine, or an existing scheduler.

Layering: this package builds on ``core`` and ``io`` and knows nothing of the command line or
the GUI; ``savo_gui.commands.ensemble`` is the thin ``savo ensemble`` front end.
"""

from ..io.lock import DirectoryLock, LockHeld, LockOwner
from .cluster import available_cores, dashboard_link, dask_client
from .runner import EnsembleOutcome, Progress, run_ensemble
from .spec import EnsembleError, EnsembleSpec, Member, parse_seeds, parse_sweeps
from .summary import cost_key, write_tables

__all__ = [
    "EnsembleSpec",
    "EnsembleError",
    "Member",
    "parse_seeds",
    "parse_sweeps",
    "DirectoryLock",
    "LockHeld",
    "LockOwner",
    "run_ensemble",
    "Progress",
    "EnsembleOutcome",
    "write_tables",
    "cost_key",
    "dask_client",
    "dashboard_link",
    "available_cores",
]
