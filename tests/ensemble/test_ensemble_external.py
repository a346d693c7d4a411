"""Against a scheduler and workers started as separate processes (``dask scheduler`` /
``dask worker`` on loopback): the command line, and a worker killed mid-member."""

from __future__ import annotations

import os
import signal
import threading
import time

import pytest
from conftest import ROOT, tiny_spec

from savo_gui.cli import main
from savo_gui.ensemble import run_ensemble
from savo_gui.io.rundir import RunDirectory, execute
from savo_gui.io.volumes import save_labels_nifti

pytestmark = pytest.mark.timeout(240)


def test_savo_ensemble_runs_on_an_existing_scheduler(
    small_tissue, tmp_path, capsys, external_cluster
):
    labels = tmp_path / "labels.nii.gz"
    save_labels_nifti(small_tissue, labels)
    ens = tmp_path / "ens"
    argv = ["ensemble", "--tissue", str(labels), "--root", *map(str, ROOT)]
    argv += ["--seeds", "0-2", "--sweep", "gamma=3.0,3.3", "--n-end", "24", "--steps", "6e4"]
    argv += ["--set", "t_init=1e4", "--set", "t_final=1e-6", "--set", "init_swaps_per_node=100"]
    argv += ["--set", "checkpoint_every_steps=20000", "--out", str(ens)]
    argv += ["--scheduler", external_cluster, "--quiet"]
    assert main(argv) == 0
    err = capsys.readouterr().err
    assert f"Dask: {external_cluster}, 2 workers" in err
    assert "Dask dashboard: http://127.0.0.1:" in err
    assert "6 of 6 members finished, 0 failed" in err
    assert "best of gamma=3.0: seed" in err and "best of gamma=3.3: seed" in err
    assert (ens / "summary.csv").read_text().count(",finished,") == 6

    assert main(["ensemble", "--out", str(ens), "--scheduler", external_cluster, "--quiet"]) == 0
    assert "(6 already before this run)" in capsys.readouterr().err


def _victim(client, name):
    """The pid of the worker running member ``name`` (None if none runs it now)."""
    for addr, keys in client.processing().items():
        if any(name in str(k) for k in keys):
            return addr, client.run(os.getpid, workers=[addr])[addr]
    return None


def test_a_worker_killed_mid_member_does_not_lose_the_ensemble(
    small_tissue, tmp_path, external_cluster
):
    from distributed import Client

    spec = tiny_spec(
        small_tissue, seeds=[3, 4], n_end=32, steps=2_000_000, checkpoint_every_steps=100_000
    )
    ens = tmp_path / "ens"
    result, notes = {}, []
    with Client(external_cluster, timeout=30) as client:
        th = threading.Thread(
            target=lambda: result.update(out=run_ensemble(spec, ens, client, on_note=notes.append))
        )
        th.start()
        killed = None
        t0 = time.monotonic()
        try:
            while killed is None and time.monotonic() - t0 < 120 and th.is_alive():
                for m in spec.members():
                    rd_status = ens / m.relpath / "status.json"
                    if not rd_status.exists():
                        continue
                    st = RunDirectory.open(ens / m.relpath).status()
                    if st["state"] == "running" and 200_000 <= st["step"] <= 1_200_000:
                        victim = _victim(client, m.name)
                        if victim:
                            os.kill(victim[1], signal.SIGKILL)
                            killed = (m, st["step"])
                            break
                time.sleep(0.05)
        finally:
            th.join(timeout=180)
    assert killed, "no member was caught mid-run"
    out = result["out"]
    assert out.complete
    name = killed[0].name
    assert any(n.startswith(f"{name}: restarted from step") for n in notes), notes

    ref = {}
    for m in spec.members():
        rd = RunDirectory.create(tmp_path / "ref" / m.name, small_tissue, ROOT, m.params, m.seed)
        execute(rd)
        ref[m.name] = (rd.path / "tree.csv").read_bytes()
    for m in spec.members():
        assert (ens / m.relpath / "tree.csv").read_bytes() == ref[m.name]
    best = (ens / "best.csv").read_text().splitlines()[1].split(",")
    assert (ens / best[3] / "tree.csv").read_bytes() == ref[best[3].split("/", 1)[1]]
