"""Who may connect (docs/ensemble.md): ``--dashboard none`` serves no HTTP at all, a plain
``tcp://`` scheduler on a network address is warned about, and ``tls://`` schedulers work
with certificates (``--tls-ca-file``/``--tls-cert``/``--tls-key`` or the Dask configuration)
and fail clearly without them. The TLS cluster is a ``dask scheduler`` and one ``dask worker``
started as separate processes on loopback, with a throw-away CA made by ``openssl``."""

from __future__ import annotations

import json
import shutil
import socket
import subprocess
import time
from pathlib import Path

import dask
import psutil
import pytest
from conftest import DASK, ROOT, START_TIMEOUT_S, _stop

from savo_gui.cli import main
from savo_gui.io.volumes import save_labels_nifti

pytestmark = pytest.mark.timeout(240)

#: a name that never resolves (RFC 6761): no connection leaves this machine
UNRESOLVED = "tcp://savo-test.invalid:8786"
NETWORK_WARNING = "warning: the Dask scheduler"
TLS_CONFIG_KEYS = (
    "distributed.comm.tls.ca-file",
    "distributed.comm.tls.client.cert",
    "distributed.comm.tls.client.key",
)


def _tiny_argv(labels: Path, out: Path, seeds: str = "0-1") -> list[str]:
    argv = ["ensemble", "--tissue", str(labels), "--root", *map(str, ROOT)]
    argv += ["--seeds", seeds, "--n-end", "16", "--steps", "2e4"]
    argv += ["--set", "t_init=1e4", "--set", "t_final=1e-6", "--set", "init_swaps_per_node=50"]
    argv += ["--set", "checkpoint_every_steps=10000", "--out", str(out), "--quiet"]
    return argv


def _listening_ports() -> set[int]:
    """TCP ports this process listens on."""
    conns = psutil.Process().net_connections(kind="tcp")
    return {c.laddr.port for c in conns if c.status == psutil.CONN_LISTEN}


# --- ITEM 1: --dashboard none --------------------------------------------------------------


def test_a_local_cluster_without_dashboard_serves_no_http():
    from savo_gui.ensemble import dashboard_link, dask_client

    before = _listening_ports()
    with dask_client(n_workers=1, dashboard_address=None) as client:
        scheduler = client.cluster.scheduler
        assert client.scheduler_info()["services"] == {}
        assert "dashboard" not in scheduler.services
        assert dashboard_link(client) is None
        assert client.cluster.dashboard_link == ""
        nannies = [w.address for w in client.cluster.workers.values()]
        comm_ports = {int(a.rsplit(":", 1)[1]) for a in [scheduler.address, *nannies]}
        # no HTTP server (dashboard, /health, /metrics): only the scheduler's and the
        # nanny's comm ports (the worker processes are not this one)
        assert _listening_ports() - before == comm_ports
        assert client.submit(sum, [1, 2], pure=False).result(timeout=30) == 3


def test_savo_ensemble_dashboard_none_starts_and_prints_no_dashboard(
    small_tissue, tmp_path, capsys, monkeypatch
):
    import savo_gui.ensemble as ens_pkg

    seen = {}
    real = ens_pkg.dask_client

    def spy(*a, **kw):
        cm = real(*a, **kw)

        class _Spy:
            def __enter__(self):
                client = cm.__enter__()
                seen["services"] = dict(client.scheduler_info()["services"])
                seen["scheduler_services"] = dict(client.cluster.scheduler.services)
                return client

            def __exit__(self, *exc):
                return cm.__exit__(*exc)

        return _Spy()

    monkeypatch.setattr(ens_pkg, "dask_client", spy)
    labels = tmp_path / "labels.nii.gz"
    save_labels_nifti(small_tissue, labels)
    argv = _tiny_argv(labels, tmp_path / "ens", seeds="0") + ["--workers", "1"]
    assert main([*argv, "--dashboard", "none"]) == 0
    err = capsys.readouterr().err
    assert "1 of 1 members finished" in err
    assert "Dask dashboard" not in err and "http://" not in err
    assert seen["services"] == {} and seen["scheduler_services"] == {}
    assert NETWORK_WARNING not in err  # the local cluster is on loopback


# --- ITEM 2: who may connect ---------------------------------------------------------------


@pytest.mark.parametrize(
    "address",
    ["tcp://10.1.2.3:8786", "10.1.2.3:8786", "tcp://node7:8786", "tcp://[2001:db8::5]:8786"],
)
def test_a_plain_scheduler_on_a_network_address_is_warned_about(address):
    from savo_gui.ensemble.cluster import network_exposure_notice

    msg = network_exposure_notice(address)
    assert msg is not None
    assert "\n" not in msg
    assert "tls://" in msg and "anyone" in msg


@pytest.mark.parametrize(
    "address",
    [
        "tcp://127.0.0.1:8786",
        "tcp://127.4.5.6:8786",
        "tcp://localhost:8786",
        "tcp://LOCALHOST:8786",
        "tcp://[::1]:8786",
        "tls://10.1.2.3:8786",
        "inproc://10.1.2.3/1/2",
    ],
)
def test_loopback_and_tls_schedulers_are_not_warned_about(address):
    from savo_gui.ensemble.cluster import network_exposure_notice

    assert network_exposure_notice(address) is None


def _closed_port(ip: str) -> int:
    """A port on ``ip`` (an address of this machine) that nothing listens on."""
    with socket.socket(socket.AF_INET) as s:
        s.bind((ip, 0))
        return s.getsockname()[1]


def _own_network_ip() -> str | None:
    """A non-loopback IPv4 address of this machine (connections to it stay here)."""
    for addrs in psutil.net_if_addrs().values():
        for a in addrs:
            if a.family == socket.AF_INET and not a.address.startswith("127."):
                return a.address
    return None


def test_savo_ensemble_warns_once_about_a_plain_network_scheduler(small_tissue, tmp_path, capsys):
    labels = tmp_path / "labels.nii.gz"
    save_labels_nifti(small_tissue, labels)
    argv = _tiny_argv(labels, tmp_path / "ens") + ["--connect-timeout", "1"]
    own = _own_network_ip()
    network = [UNRESOLVED] + ([f"tcp://{own}:{_closed_port(own)}"] if own else [])
    for address in network:  # nothing answers: the warning, then a clear error, quickly
        t0 = time.monotonic()
        assert main([*argv, "--scheduler", address]) == 2
        assert time.monotonic() - t0 < 20
        err = capsys.readouterr().err
        lines = [ln for ln in err.splitlines() if NETWORK_WARNING in ln]
        assert len(lines) == 1, err
        assert lines[0].startswith(f"savo: {NETWORK_WARNING} {address} ")
        assert f"savo: error: cannot connect to the Dask scheduler {address}" in err

    # the same command on loopback (nothing listens there): no warning, a clear error
    address = f"tcp://127.0.0.1:{_closed_port('127.0.0.1')}"
    assert main([*argv, "--scheduler", address]) == 2
    err = capsys.readouterr().err
    assert NETWORK_WARNING not in err
    assert f"savo: error: cannot connect to the Dask scheduler {address}" in err


def test_a_tls_scheduler_without_tls_configuration_is_a_one_line_error(tmp_path, capsys):
    argv = ["ensemble", "--demo", "--seeds", "0", "--n-end", "16", "--steps", "2e4"]
    argv += ["--out", str(tmp_path / "ens"), "--quiet", "--scheduler", "tls://127.0.0.1:9"]
    with dask.config.set({k: None for k in TLS_CONFIG_KEYS}):
        t0 = time.monotonic()
        assert main(argv) == 2
        assert time.monotonic() - t0 < 10
    err = capsys.readouterr().err
    errors = [ln for ln in err.splitlines() if ln.startswith("savo: error:")]
    assert len(errors) == 1, err
    for what in ("--tls-ca-file", "--tls-cert", "--tls-key", "distributed.comm.tls"):
        assert what in errors[0]


def test_tls_options_need_a_tls_scheduler(tmp_path, capsys):
    ca = tmp_path / "ca.pem"
    ca.write_text("not used")
    argv = ["ensemble", "--demo", "--seeds", "0", "--n-end", "16", "--steps", "2e4"]
    argv += ["--out", str(tmp_path / "ens"), "--quiet", "--tls-ca-file", str(ca)]
    assert main([*argv, "--scheduler", "tcp://127.0.0.1:9"]) == 2
    assert "tls://" in capsys.readouterr().err
    assert main(argv) == 2  # the local cluster
    assert "tls://" in capsys.readouterr().err


# --- a real TLS cluster --------------------------------------------------------------------


def _openssl(*args, cwd):
    subprocess.run(["openssl", *args], cwd=cwd, check=True, capture_output=True, timeout=60)


def make_ca(d: Path, name: str) -> Path:
    """A self-signed CA (EC P-256) in ``d``: ``<name>.pem`` and ``<name>.key``."""
    d.mkdir(parents=True, exist_ok=True)
    _openssl(
        "req", "-x509", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1",
        "-nodes", "-keyout", f"{name}.key", "-out", f"{name}.pem", "-days", "2",
        "-subj", f"/CN={name}", "-addext", "basicConstraints=critical,CA:TRUE", cwd=d,
    )  # fmt: skip
    return d / f"{name}.pem"


def make_cert(d: Path, ca: str, name: str) -> tuple[Path, Path]:
    """A certificate and key ``<name>.pem``/``<name>.key`` signed by CA ``<ca>``."""
    ext = d / f"{name}.ext"
    ext.write_text(
        "basicConstraints=CA:FALSE\nkeyUsage=critical,digitalSignature,keyEncipherment\n"
        "extendedKeyUsage=serverAuth,clientAuth\nsubjectAltName=IP:127.0.0.1,DNS:localhost\n"
        "authorityKeyIdentifier=keyid\nsubjectKeyIdentifier=hash\n"
    )
    _openssl(
        "req", "-new", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1",
        "-nodes", "-keyout", f"{name}.key", "-out", f"{name}.csr", "-subj", f"/CN={name}",
        cwd=d,
    )  # fmt: skip
    _openssl(
        "x509", "-req", "-in", f"{name}.csr", "-CA", f"{ca}.pem", "-CAkey", f"{ca}.key",
        "-CAcreateserial", "-out", f"{name}.pem", "-days", "2", "-extfile", ext.name, cwd=d,
    )  # fmt: skip
    return d / f"{name}.pem", d / f"{name}.key"


@pytest.fixture(scope="module")
def tls_cluster(tmp_path_factory):
    """A TLS ``dask scheduler`` and one ``dask worker`` on loopback; yields a dict with the
    address and the CA, node and client certificate files (and a foreign CA's client)."""
    if shutil.which("openssl") is None:
        pytest.skip("needs the openssl command")
    d = tmp_path_factory.mktemp("tls")
    pki = d / "pki"
    ca = make_ca(pki, "ca")
    node_cert, node_key = make_cert(pki, "ca", "node")
    client_cert, client_key = make_cert(pki, "ca", "client")
    make_ca(pki, "other")
    rogue_cert, rogue_key = make_cert(pki, "other", "rogue")
    tls_args = ["--tls-ca-file", str(ca), "--tls-cert", str(node_cert), "--tls-key", str(node_key)]
    procs, logs = [], []
    sched_file = d / "scheduler.json"

    def start(args, name):
        log = open(d / f"{name}.log", "w")
        logs.append(log)
        procs.append(
            subprocess.Popen(
                [str(DASK), *args],
                stdout=log,
                stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL,
                start_new_session=True,
            )
        )

    try:
        start(
            ["scheduler", "--protocol", "tls", "--host", "127.0.0.1", "--port", "0"]
            + ["--dashboard-address", "127.0.0.1:0", "--scheduler-file", str(sched_file)]
            + tls_args,
            "scheduler",
        )
        t0 = time.monotonic()
        address = None
        while address is None:
            if time.monotonic() - t0 > START_TIMEOUT_S:
                pytest.fail(f"dask scheduler did not start: {(d / 'scheduler.log').read_text()}")
            try:
                address = json.loads(sched_file.read_text())["address"]
            except (OSError, ValueError, KeyError):
                time.sleep(0.1)
        assert address.startswith("tls://127.0.0.1:")
        start(
            ["worker", address, "--nthreads", "1", "--host", "127.0.0.1", "--no-dashboard"]
            + ["--name", "tls-w0", *tls_args],
            "worker",
        )
        from distributed import Client
        from distributed.security import Security

        sec = Security(
            tls_ca_file=str(ca),
            tls_client_cert=str(client_cert),
            tls_client_key=str(client_key),
            require_encryption=True,
        )
        with Client(address, security=sec, timeout=START_TIMEOUT_S) as c:
            c.wait_for_workers(1, timeout=START_TIMEOUT_S)
        yield {
            "address": address,
            "scheduler_file": sched_file,
            "ca": ca,
            "cert": client_cert,
            "key": client_key,
            "rogue_cert": rogue_cert,
            "rogue_key": rogue_key,
        }
    finally:
        for p in reversed(procs):
            _stop(p)
        for log in logs:
            log.close()


def test_savo_ensemble_runs_on_a_tls_scheduler(small_tissue, tmp_path, capsys, tls_cluster):
    labels = tmp_path / "labels.nii.gz"
    save_labels_nifti(small_tissue, labels)
    ens = tmp_path / "ens"
    argv = _tiny_argv(labels, ens) + ["--scheduler", tls_cluster["address"]]
    argv += ["--tls-ca-file", str(tls_cluster["ca"]), "--tls-cert", str(tls_cluster["cert"])]
    argv += ["--tls-key", str(tls_cluster["key"])]
    with dask.config.set({k: None for k in TLS_CONFIG_KEYS}):
        assert main(argv) == 0
    err = capsys.readouterr().err
    assert f"Dask: {tls_cluster['address']}, 1 workers" in err
    assert "2 of 2 members finished, 0 failed" in err
    assert NETWORK_WARNING not in err
    assert (ens / "summary.csv").read_text().count(",finished,") == 2


def test_wrong_certificates_fail_clearly_and_quickly(small_tissue, tmp_path, capsys, tls_cluster):
    labels = tmp_path / "labels.nii.gz"
    save_labels_nifti(small_tissue, labels)
    argv = _tiny_argv(labels, tmp_path / "ens") + ["--scheduler", tls_cluster["address"]]
    argv += ["--connect-timeout", "3", "--tls-ca-file", str(tls_cluster["ca"])]
    argv += [
        "--tls-cert",
        str(tls_cluster["rogue_cert"]),
        "--tls-key",
        str(tls_cluster["rogue_key"]),
    ]
    with dask.config.set({k: None for k in TLS_CONFIG_KEYS}):
        t0 = time.monotonic()
        assert main(argv) == 2
        assert time.monotonic() - t0 < 30
    err = capsys.readouterr().err
    errors = [ln for ln in err.splitlines() if ln.startswith("savo: error:")]
    assert len(errors) == 1, err
    assert f"cannot connect to the Dask scheduler {tls_cluster['address']}" in errors[0]
    assert "--tls-ca-file" in errors[0] and "--tls-cert" in errors[0]


def test_dask_config_tls_settings_work_and_the_options_win(tls_cluster):
    from savo_gui.ensemble import dask_client
    from savo_gui.ensemble.cluster import tls_security

    good = {
        "distributed.comm.tls.ca-file": str(tls_cluster["ca"]),
        "distributed.comm.tls.client.cert": str(tls_cluster["cert"]),
        "distributed.comm.tls.client.key": str(tls_cluster["key"]),
    }
    with dask.config.set(good):  # the Dask configuration alone, by address or scheduler file
        for where in (tls_cluster["address"], str(tls_cluster["scheduler_file"])):
            with dask_client(where) as client:
                assert len(client.scheduler_info()["workers"]) == 1
    bad = {
        **good,
        "distributed.comm.tls.client.cert": str(tls_cluster["rogue_cert"]),
        "distributed.comm.tls.client.key": str(tls_cluster["rogue_key"]),
    }
    with dask.config.set(bad):  # the options override the configuration, field by field
        sec = tls_security(cert=str(tls_cluster["cert"]), key=str(tls_cluster["key"]))
        assert sec.tls_ca_file == str(tls_cluster["ca"])
        with dask_client(tls_cluster["address"], security=sec) as client:
            assert len(client.scheduler_info()["workers"]) == 1


def test_dask_client_without_on_note_warns_in_python():
    from savo_gui.ensemble import EnsembleError, dask_client

    with pytest.warns(UserWarning, match="anyone who can reach it"):
        with pytest.raises(EnsembleError, match="cannot connect to the Dask scheduler"):
            with dask_client(UNRESOLVED, timeout_s=1):
                pass
