"""The Dask cluster of a campaign: a client of a scheduler (TLS or not), or a local cluster.

A Dask scheduler runs whatever code a client that reaches it submits, and the FMUs are code
too. So:

* ``tls://HOST:PORT`` takes the certificates of Dask's mutual TLS: a CA file and this client's
  certificate and key (options, or ``distributed.comm.tls`` in a Dask configuration file, which
  Dask reads from ``~/.config/dask/`` or the folder named by ``DASK_CONFIG``). Every end --
  scheduler, workers, clients -- must present a certificate signed by that CA: whoever holds
  none submits nothing;
* a plain ``tcp://`` scheduler that is not on this machine's loopback is warned about;
* a local cluster listens on the loopback only (Dask's default) and, where the ``cryptography``
  package is installed, speaks TLS with a certificate made for it in memory
  (``Security.temporary()``): on a machine shared with other users, none of them can submit
  work to it.
"""
from __future__ import annotations

import ipaddress
import logging
import os
import socket
from dataclasses import dataclass
from pathlib import Path

from orchestrator.master.fmi import CosimError

#: protocols whose connections are encrypted and authenticated
SECURE = ("tls", "wss")
#: tasks a scheduler gives a worker thread at a time (``distributed.scheduler.worker-saturation``):
#: 1.0, only the sample it runs. A worker that dies is then charged with that sample alone --
#: Dask counts a death against every task the worker held, and gives up on a task after
#: ``allowed-failures`` such deaths -- for the cost of one round trip between two samples.
SATURATION = 1.0
#: the local cluster's workers run without Dask's statistical profiler
#: (``distributed.worker.profile.enabled``): every 10 ms it takes the interpreter lock to walk
#: the task thread's stack, which a sample, Python from end to end, gives up each time
#: (``benchmarks/bench_core.py``'s sweep row measures the rate with it off)
WORKER_CONFIG = {"distributed.scheduler.worker-saturation": SATURATION,
                 "distributed.worker.profile.enabled": False}


@dataclass(frozen=True)
class Tls:
    """The client's end of Dask's mutual TLS; ``None`` fields come from the Dask configuration."""

    ca_file: Path | None = None
    cert: Path | None = None
    key: Path | None = None

    def given(self) -> bool:
        return any(v is not None for v in (self.ca_file, self.cert, self.key))


def protocol_and_host(address: str) -> tuple[str, str]:
    """``("tcp", "10.0.0.5")`` of ``tcp://10.0.0.5:8786``; a bare ``HOST:PORT`` is TCP, as for
    Dask."""
    protocol, sep, rest = address.partition("://")
    if not sep:
        protocol, rest = "tcp", address
    host = rest.rsplit(":", 1)[0] if ":" in rest else rest
    return protocol.lower(), host.strip("[]")


def is_loopback(host: str) -> bool:
    """Whether ``host`` (a name or an address) is this machine's loopback."""
    if host.lower() in ("localhost", ""):
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        pass
    try:  # a name: what it resolves to here
        infos = socket.getaddrinfo(host, None)
    except OSError:
        return False
    return bool(infos) and all(ipaddress.ip_address(i[4][0]).is_loopback for i in infos)


def plain_text_warning(address: str) -> str | None:
    """A warning for a scheduler that speaks plain TCP (or WebSocket) to another machine."""
    protocol, host = protocol_and_host(address)
    if protocol in ("tcp", "ws") and not is_loopback(host):
        return (f"{address} is an unencrypted {protocol}:// scheduler on another machine: "
                "anyone who can reach it can run code on its workers, and the FMUs and results "
                "cross the network in clear; use tls:// with certificates (docs/campaigns.md)")
    return None


def security(address: str, tls: Tls):
    """The ``distributed.Security`` for ``address``: from ``tls`` and the Dask configuration."""
    from distributed import Security

    protocol, _ = protocol_and_host(address)
    if protocol not in SECURE:
        if tls.given():
            raise CosimError(f"--tls-ca-file, --tls-cert and --tls-key are for a tls:// "
                             f"scheduler, not {address}")
        return Security()
    for option, path in (("--tls-ca-file", tls.ca_file), ("--tls-cert", tls.cert),
                         ("--tls-key", tls.key)):
        if path is not None and not Path(path).is_file():
            raise CosimError(f"{option} {path}: no such file")
    given = {name: str(path) for name, path in (("tls_ca_file", tls.ca_file),
                                                 ("tls_client_cert", tls.cert),
                                                 ("tls_client_key", tls.key)) if path}
    chosen = Security(require_encryption=True, **given)
    if not (chosen.tls_ca_file and chosen.tls_client_cert):
        raise CosimError(f"{address} needs this client's certificates: --tls-ca-file and "
                         "--tls-cert (and --tls-key unless the key is in the certificate "
                         "file), or distributed.comm.tls in a Dask configuration file")
    return chosen


def connect(address: str, tls: Tls = Tls(), timeout: float | None = None):
    """A ``distributed.Client`` of the scheduler at ``address``; one line if it cannot be had."""
    from distributed import Client

    chosen = security(address, tls)
    try:
        return Client(address, security=chosen,
                      **({"timeout": timeout} if timeout is not None else {}))
    except (OSError, TimeoutError, ValueError) as error:
        hint = (" (are the certificates signed by the cluster's CA?)"
                if protocol_and_host(address)[0] in SECURE else "")
        text = " ".join(str(error).split()) or type(error).__name__
        raise CosimError(f"cannot reach the Dask scheduler at {address}: {text}{hint}") from None


def local(workers: int | None, encrypt: bool | None = None):
    """``(client, cluster)``: a new cluster of ``workers`` processes on this machine (default
    one per core), one thread each -- every FMU in a process shares its one interpreter lock,
    so threads would not run in parallel. TLS with an in-memory certificate when ``encrypt``
    (default: when the ``cryptography`` package is importable)."""
    import dask
    from distributed import Client, LocalCluster, Security

    if encrypt is None:
        try:
            import cryptography  # noqa: F401 - what Security.temporary() needs
            encrypt = True
        except ImportError:
            encrypt = False
    logging.getLogger("distributed").setLevel(logging.ERROR)  # its INFO lines drown the bar
    options = dict(protocol="tls", security=Security.temporary()) if encrypt else {}
    # no dashboard; the scheduler's HTTP routes (health, metrics) on a free loopback port, not
    # on 8787, which the first cluster of the machine takes
    with dask.config.set(WORKER_CONFIG):
        cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1,
                               processes=True, dashboard_address=None,
                               silence_logs=logging.ERROR,
                               scheduler_kwargs={"dashboard_address": "127.0.0.1:0"}, **options)
    return Client(cluster, security=options.get("security")), cluster


def threads(client) -> int:
    """The worker threads the scheduler has now (0 while no worker has joined)."""
    try:
        return int(sum(client.nthreads().values()))
    except Exception:  # noqa: BLE001 - a scheduler going away: the caller finds out next
        return 0
