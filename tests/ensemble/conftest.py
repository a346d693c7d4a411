"""Fixtures for ensemble tests: a tiny ensemble, a LocalCluster of 2 workers, and a scheduler
plus workers started as separate processes on loopback (always cleaned up)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from savo_gui.core.params import Params
from savo_gui.ensemble import EnsembleSpec

ROOT = (-10.0, -6.0, -4.0)
DASK = Path(sys.executable).with_name("dask")
START_TIMEOUT_S = 60.0


def tiny_params(**kw) -> Params:
    """A small, fast anneal: 24 terminals, 1e5 steps, checkpoints every 2e4."""
    base = dict(
        n_end=24,
        steps=100_000,
        t_init=1e4,
        t_final=1e-6,
        init_swaps_per_node=100,
        checkpoint_every_steps=20_000,
    )
    base.update(kw)
    return Params(**base)


def tiny_spec(tissue, seeds=(0, 1), sweep=None, **kw) -> EnsembleSpec:
    return EnsembleSpec(
        tissue=tissue,
        root_mm=ROOT,
        base=tiny_params(**kw),
        seeds=list(seeds),
        sweep=sweep or {},
        tissue_source="test ellipsoid",
    )


@pytest.fixture(scope="module")
def local_client():
    """A LocalCluster of 2 single-threaded worker processes, for the whole module."""
    from savo_gui.ensemble import dask_client

    with dask_client(n_workers=2, dashboard_address=None) as client:
        client.wait_for_workers(2, timeout=START_TIMEOUT_S)
        yield client


def _stop(proc: subprocess.Popen):
    """End a process we started (its own session) by its id: TERM, then KILL."""
    if proc.poll() is not None:
        return
    try:
        os.killpg(proc.pid, signal.SIGTERM)
        proc.wait(timeout=15)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=15)
    except ProcessLookupError:
        pass


@pytest.fixture(scope="module")
def external_cluster(tmp_path_factory):
    """``dask scheduler`` and two ``dask worker`` processes on 127.0.0.1; yields the address."""
    tmp_path = tmp_path_factory.mktemp("cluster")
    procs: list[subprocess.Popen] = []
    logs = []
    sched_file = tmp_path / "scheduler.json"

    def start(args, name):
        log = open(tmp_path / f"{name}.log", "w")
        logs.append(log)
        p = subprocess.Popen(
            [str(DASK), *args],
            stdout=log,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            start_new_session=True,
        )
        procs.append(p)
        return p

    try:
        start(
            [
                "scheduler",
                "--host",
                "127.0.0.1",
                "--port",
                "0",
                "--dashboard-address",
                "127.0.0.1:0",
                "--scheduler-file",
                str(sched_file),
            ],
            "scheduler",
        )
        t0 = time.monotonic()
        address = None
        while address is None:
            if time.monotonic() - t0 > START_TIMEOUT_S:
                log = (tmp_path / "scheduler.log").read_text()
                pytest.fail(f"dask scheduler did not start: {log}")
            try:
                address = json.loads(sched_file.read_text())["address"]
            except (OSError, ValueError, KeyError):
                time.sleep(0.1)
        for k in range(2):
            start(
                [
                    "worker",
                    address,
                    "--nthreads",
                    "1",
                    "--host",
                    "127.0.0.1",
                    "--no-dashboard",
                    "--name",
                    f"w{k}",
                ],
                f"worker{k}",
            )
        from distributed import Client

        with Client(address, timeout=START_TIMEOUT_S) as c:
            c.wait_for_workers(2, timeout=START_TIMEOUT_S)
        yield address
    finally:
        for p in reversed(procs):
            _stop(p)
        for log in logs:
            log.close()
