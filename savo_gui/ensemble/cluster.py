"""Where an ensemble runs: a local Dask cluster sized to the machine, or an existing scheduler.

The SAVO kernels are single-threaded numba code that releases the GIL, so the local cluster
is one *process* per core with one thread each. Any Dask deployment works the same way
through ``--scheduler``: ``dask scheduler`` / ``dask worker`` by hand, dask-jobqueue on
Slurm/PBS, or dask-kubernetes (docs/ensemble.md). The ensemble folder must then be on a file
system that every worker sees at the same path.

Who may connect (docs/ensemble.md): the local cluster listens on loopback only. Anyone who
reaches a scheduler can run code on its workers, so a plain ``tcp://`` scheduler on a network
address gets a notice, and ``tls://`` schedulers are reached with a
``distributed.security.Security`` (:func:`tls_security`: files given, else the Dask
configuration's ``distributed.comm.tls.*``).
"""

from __future__ import annotations

import contextlib
import ipaddress
import json
import logging
import os
import signal
import threading
import warnings
from pathlib import Path

from distributed.diagnostics.plugin import SchedulerPlugin, WorkerPlugin

from .spec import EnsembleError

__all__ = [
    "available_cores",
    "dask_client",
    "dashboard_link",
    "DEFAULT_DASHBOARD",
    "IgnoreInterrupt",
    "network_exposure_notice",
    "tls_security",
]

#: the local cluster's dashboard: loopback only (it has no authentication)
DEFAULT_DASHBOARD = "127.0.0.1:8787"
_FREE = "127.0.0.1:0"
#: Dask protocols that send everything in the clear / over TLS (``distributed.comm``)
_PLAIN = ("tcp", "ws")
_TLS = ("tls", "wss")
_TLS_HOWTO = (
    "--tls-ca-file CA.pem (the CA that signed the cluster's certificates), --tls-cert "
    "CERT.pem and --tls-key KEY.pem (this client's certificate and key, signed by that CA), "
    "or set distributed.comm.tls.ca-file, distributed.comm.tls.client.cert and "
    "distributed.comm.tls.client.key in the Dask configuration"
)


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


class NoHTTPServer(SchedulerPlugin):
    """Closes the scheduler's HTTP server as it starts: a local cluster without dashboard
    serves no HTTP at all (no dashboard, no ``/info`` pages, ``/health`` or ``/metrics``).
    distributed always opens one; it listens on a free loopback port until then."""

    name = "savo-no-http"

    async def start(self, scheduler):
        server = scheduler.services.pop("dashboard", None)
        if server is not None:
            server.stop()


def _is_loopback(host: str) -> bool:
    """127.0.0.0/8, ::1 (also IPv4-mapped) and ``localhost``; host names are not resolved
    (DNS may be slow, and a name is taken for what it usually is: a network address)."""
    h = host.strip("[]").rstrip(".").lower()
    if h == "localhost" or h.endswith(".localhost"):  # RFC 6761
        return True
    try:
        ip = ipaddress.ip_address(h.split("%", 1)[0])
    except ValueError:
        return False
    mapped = getattr(ip, "ipv4_mapped", None)
    return ip.is_loopback or bool(mapped and mapped.is_loopback)


def _scheme_host(address: str) -> tuple[str, str | None]:
    """Protocol and host of a Dask address (``host:port`` alone means the default, tcp)."""
    from distributed.comm.addressing import parse_address, parse_host_port

    try:
        scheme, loc = parse_address(address, strict=False)
    except ValueError:
        return "", None
    try:
        host = parse_host_port(loc, default_port=8786)[0]
    except ValueError:
        host = None
    return scheme, host


def network_exposure_notice(address: str) -> str | None:
    """A one-line warning when ``address`` is a plain (unencrypted, unauthenticated)
    scheduler on a non-loopback address, else None."""
    scheme, host = _scheme_host(address)
    if scheme not in _PLAIN or host is None or _is_loopback(host):
        return None
    return (
        f"warning: the Dask scheduler {address} is plain {scheme}:// on a network address: "
        "anyone who can reach it can run code on every worker; use a tls:// scheduler "
        "(--tls-ca-file, --tls-cert, --tls-key) or keep it on a private network "
        "(docs/ensemble.md, Who may connect)"
    )


def tls_security(ca_file=None, cert=None, key=None):
    """A ``distributed.security.Security`` for a client of a ``tls://`` scheduler: the CA file
    and this client's certificate and key given here and, for those not given, the Dask
    configuration's ``distributed.comm.tls.ca-file`` / ``.client.cert`` / ``.client.key``
    (what is given here wins, file by file)."""
    from distributed.security import Security

    given = {"tls_ca_file": ca_file, "tls_client_cert": cert, "tls_client_key": key}
    return Security(require_encryption=True, **{k: str(v) for k, v in given.items() if v})


def _address_of(scheduler: str) -> str:
    """The address ``scheduler`` names: itself, or the one in a scheduler file."""
    if not Path(scheduler).is_file():
        return scheduler
    try:
        return str(json.loads(Path(scheduler).read_text())["address"])
    except (OSError, ValueError, KeyError, TypeError):
        return scheduler  # not readable here: the client reports it


def _client_security(address: str, security):
    """The Security to reach ``address`` with (None: distributed's default), or an
    EnsembleError saying what TLS settings are missing."""
    scheme, _ = _scheme_host(address)
    if scheme not in _TLS:
        if security is not None and (security.tls_ca_file or security.tls_client_cert):
            raise EnsembleError(
                f"the TLS options are for a tls:// scheduler, and {address} is not one "
                "(give --scheduler tls://HOST:PORT)"
            )
        return security
    sec = security if security is not None else tls_security()
    named = {
        "--tls-ca-file": ("distributed.comm.tls.ca-file", sec.tls_ca_file),
        "--tls-cert": ("distributed.comm.tls.client.cert", sec.tls_client_cert),
        "--tls-key": ("distributed.comm.tls.client.key", sec.tls_client_key),
    }
    if not sec.tls_ca_file and not sec.tls_client_cert:
        raise EnsembleError(
            f"the Dask scheduler {address} uses TLS and no TLS settings were given: give "
            + _TLS_HOWTO
        )
    missing = [f"{o} (or {c})" for o, (c, v) in list(named.items())[:2] if not v]
    if missing:
        raise EnsembleError(
            f"the Dask scheduler {address} uses TLS: missing {' and '.join(missing)}"
        )
    for opt, (conf, value) in named.items():
        if value and "\n" not in value and not Path(value).is_file():  # "\n": PEM text
            raise EnsembleError(f"{opt} / {conf}: no such file: {value}")
    return sec


def _connect_failure(address: str, error: Exception, tls: bool) -> str:
    why = " ".join(f"{type(error).__name__}: {error}".split())
    msg = f"cannot connect to the Dask scheduler {address} ({why})"
    if tls:
        msg += (
            "; check that --tls-ca-file is the CA that signed the scheduler's certificate and "
            "--tls-cert/--tls-key a certificate and key signed by the CA the scheduler trusts"
        )
    return msg


@contextlib.contextmanager
def dask_client(
    scheduler: str | None = None,
    *,
    n_workers: int | None = None,
    dashboard_address: str | None = DEFAULT_DASHBOARD,
    timeout_s: float = 30.0,
    security=None,
    on_note=None,
):
    """A ``distributed.Client``: to ``scheduler`` (an address such as ``tcp://host:8786``,
    or a scheduler file written by ``dask scheduler --scheduler-file``), or else to a new
    ``LocalCluster`` of ``n_workers`` single-threaded processes (default: one per core),
    listening on loopback, with no HTTP server at all when ``dashboard_address`` is None.

    A ``tls://`` scheduler is reached with ``security`` (a ``distributed.security.Security``,
    e.g. from :func:`tls_security`; default: the Dask configuration's TLS settings), and an
    EnsembleError says which settings are missing. A plain ``tcp://`` scheduler on a network
    address gets one notice, to ``on_note(str)`` (default: a warning). A scheduler that cannot
    be reached within ``timeout_s`` is an EnsembleError.

    The local cluster (if any) is closed on exit; an external one is left running.
    """
    from distributed import Client, LocalCluster

    if scheduler:
        address = _address_of(scheduler)
        security = _client_security(address, security)
        notice = network_exposure_notice(address)
        if notice:
            if on_note is not None:
                on_note(notice)
            else:
                warnings.warn(notice, stacklevel=3)
        try:
            if Path(scheduler).is_file():
                client = Client(scheduler_file=scheduler, timeout=timeout_s, security=security)
            else:
                client = Client(scheduler, timeout=timeout_s, security=security)
        except Exception as e:  # timeouts, refusals, TLS handshakes, a server that is no Dask
            tls = _scheme_host(address)[0] in _TLS
            raise EnsembleError(_connect_failure(address, e, tls)) from e
        try:
            yield client
        finally:
            client.close()
        return
    if security is not None:
        raise EnsembleError(
            "the TLS options are for a tls:// scheduler (--scheduler tls://HOST:PORT); the "
            "local cluster listens on loopback only"
        )
    # distributed's scheduler always opens an HTTP server: without a dashboard, on a free
    # loopback port (not 8787, which another cluster may hold), closed as it starts
    quiet_http = (
        {}
        if dashboard_address
        else {"dashboard": False, "dashboard_address": _FREE, "plugins": [NoHTTPServer()]}
    )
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
