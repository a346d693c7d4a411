"""Where an ensemble runs: a local Dask cluster sized to the machine, or an existing scheduler.

The SAVO kernels are single-threaded numba code that releases the GIL, so the local cluster
is one *process* per core with one thread each. Any Dask deployment works the same way
through ``--scheduler``: ``dask scheduler`` / ``dask worker`` by hand, dask-jobqueue on
Slurm/PBS, or dask-kubernetes (docs/ensemble.md). The ensemble folder must then be on a file
system that every worker sees at the same path.
"""

from __future__ import annotations

import contextlib
import logging
import os
import signal
import threading
from pathlib import Path

from distributed.diagnostics.plugin import WorkerPlugin

__all__ = [
    "available_cores",
    "dask_client",
    "dashboard_link",
    "DEFAULT_DASHBOARD",
    "IgnoreInterrupt",
]

#: the local cluster's dashboard: loopback only (it has no authentication)
DEFAULT_DASHBOARD = "127.0.0.1:8787"
_FREE = "127.0.0.1:0"


def available_cores() -> int:
    """Cores this process may use (CPU affinity where the OS tells it)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # macOS, Windows
        return max(1, os.cpu_count() or 1)


class IgnoreInterrupt(WorkerPlugin):
    """Local workers ignore Ctrl-C (SIGINT): it reaches the whole terminal's process group,
    and the command, not each worker, handles it (closing the cluster). Registered for the
    local cluster only; also applied to workers that the nanny restarts."""

    name = "savo-ignore-interrupt"

    def setup(self, worker):
        if threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGINT, signal.SIG_IGN)


@contextlib.contextmanager
def _interrupts_ignored():
    """SIGINT ignored while local worker processes start (they inherit it through exec)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


@contextlib.contextmanager
def dask_client(
    scheduler: str | None = None,
    *,
    n_workers: int | None = None,
    dashboard_address: str | None = DEFAULT_DASHBOARD,
    timeout_s: float = 30.0,
):
    """A ``distributed.Client``: to ``scheduler`` (an address such as ``tcp://host:8786``,
    or a scheduler file written by ``dask scheduler --scheduler-file``), or else to a new
    ``LocalCluster`` of ``n_workers`` single-threaded processes (default: one per core).

    The local cluster (if any) is closed on exit; an external one is left running.
    """
    from distributed import Client, LocalCluster

    if scheduler:
        if Path(scheduler).is_file():
            client = Client(scheduler_file=scheduler, timeout=timeout_s)
        else:
            client = Client(scheduler, timeout=timeout_s)
        try:
            yield client
        finally:
            client.close()
        return
    # without a dashboard the scheduler still serves a few HTTP routes (health, metrics):
    # on a free loopback port, not on 8787, which another cluster may hold
    quiet_http = {} if dashboard_address else {"dashboard": False, "dashboard_address": _FREE}
    with _interrupts_ignored():
        cluster = LocalCluster(
            n_workers=n_workers or available_cores(),
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=dashboard_address,
            scheduler_kwargs=quiet_http,
            silence_logs=logging.ERROR,
        )
    try:
        client = Client(cluster, timeout=timeout_s)
        try:
            client.register_plugin(IgnoreInterrupt())
            yield client
        finally:
            client.close()
    finally:
        cluster.close()


def dashboard_link(client) -> str | None:
    """The Dask dashboard's address, or None when the scheduler serves none."""
    try:
        services = client.scheduler_info().get("services", {})
    except Exception:  # a scheduler that does not answer is reported elsewhere
        return None
    if "dashboard" not in services:
        return None
    return client.dashboard_link
