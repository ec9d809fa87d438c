"""The cluster of a campaign (orchestrator/studies/sweep_cluster.py): a sweep on a TLS cluster
whose certificates are made here (trustme: a CA, and certificates it signs), a client that
holds none or another CA's is turned away, the local cluster is TLS, the warning for plain TCP.

No address but the loopback is ever connected to: the warnings are checked without a
connection.
"""
from __future__ import annotations

import csv
import logging

import pytest

from conftest import require_fmu
from orchestrator import cli
from orchestrator.master.fmi import CosimError
from orchestrator.studies import sweep_cluster
from orchestrator.studies.sweep_cluster import Tls

distributed = pytest.importorskip("distributed")
trustme = pytest.importorskip("trustme")


@pytest.fixture(scope="module")
def certificates(tmp_path_factory):
    """The cluster's CA and the certificates it signed, and a rogue CA's client certificate."""
    folder = tmp_path_factory.mktemp("tls")
    ca, rogue = trustme.CA(), trustme.CA()
    paths = {"ca": folder / "ca.pem"}
    ca.cert_pem.write_to_path(paths["ca"])
    for role, authority in (("scheduler", ca), ("worker", ca), ("client", ca),
                            ("rogue", rogue)):
        issued = authority.issue_cert("127.0.0.1", "localhost", common_name=f"agc-{role}")
        paths[role] = folder / f"{role}.pem"
        paths[f"{role}-key"] = folder / f"{role}-key.pem"
        issued.cert_chain_pems[0].write_to_path(paths[role])
        issued.private_key_pem.write_to_path(paths[f"{role}-key"])
    return paths


@pytest.fixture(scope="module")
def tls_cluster(certificates):
    """A local cluster of one worker process that speaks TLS only, as ``dask scheduler
    --protocol tls --tls-ca-file ... --tls-cert ... --tls-key ...`` and its workers would."""
    from distributed import LocalCluster, Security

    c = certificates
    security = Security(tls_ca_file=str(c["ca"]), require_encryption=True,
                        tls_scheduler_cert=str(c["scheduler"]),
                        tls_scheduler_key=str(c["scheduler-key"]),
                        tls_worker_cert=str(c["worker"]), tls_worker_key=str(c["worker-key"]),
                        tls_client_cert=str(c["client"]), tls_client_key=str(c["client-key"]))
    cluster = LocalCluster(n_workers=1, threads_per_worker=1, processes=True, protocol="tls",
                           security=security, dashboard_address=None,
                           scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
                           silence_logs=logging.ERROR)
    yield cluster
    cluster.close()


def test_a_sweep_runs_on_a_tls_cluster(tls_cluster, certificates, fmu_dir, tmp_path, capsys):
    require_fmu(fmu_dir, "AdaptiveBacksteppingController")
    address = tls_cluster.scheduler_address
    assert address.startswith("tls://127.0.0.1:")
    c = certificates
    code = cli.main(["sweep", "--scenario", "step-up", "--controller", "adaptive",
                     "--samples", "2", "--stop-time", "0.2", "--fmus", str(fmu_dir),
                     "--scheduler", address, "--tls-ca-file", str(c["ca"]),
                     "--tls-cert", str(c["client"]), "--tls-key", str(c["client-key"]),
                     "--no-plots", "--output-dir", str(tmp_path)])
    out, err = capsys.readouterr()
    assert code == 0, err
    assert "2 of 2 samples finished: 2 ran" in out and "warning" not in err
    with open(tmp_path / "samples.csv") as f:
        assert [r["status"] for r in csv.DictReader(f)] == ["ok", "ok"]


def test_the_certificates_may_come_from_the_dask_configuration(tls_cluster, certificates):
    import dask

    c = certificates
    with dask.config.set({"distributed.comm.tls.ca-file": str(c["ca"]),
                          "distributed.comm.tls.client.cert": str(c["client"]),
                          "distributed.comm.tls.client.key": str(c["client-key"])}):
        client = sweep_cluster.connect(tls_cluster.scheduler_address, timeout=20)
    try:
        assert sum(client.nthreads().values()) == 1
    finally:
        client.close()


def test_a_client_without_the_clusters_certificate_is_turned_away(tls_cluster, certificates):
    c, address = certificates, tls_cluster.scheduler_address
    with pytest.raises(CosimError, match=f"cannot reach the Dask scheduler at {address}: .*"
                                         "signed by the cluster's CA"):
        sweep_cluster.connect(address, Tls(c["ca"], c["rogue"], c["rogue-key"]), timeout=2)
    with pytest.raises(CosimError, match="needs this client's certificates: --tls-ca-file "
                                         "and --tls-cert"):
        sweep_cluster.connect(address)  # (before any connection is tried)
    with pytest.raises(CosimError, match="--tls-cert .*nope.pem: no such file"):
        sweep_cluster.connect(address, Tls(c["ca"], c["ca"].parent / "nope.pem"))


def test_the_local_cluster_speaks_tls_with_its_own_certificate():
    pytest.importorskip("cryptography")
    client, cluster = sweep_cluster.local(1)
    try:
        address = cluster.scheduler_address
        assert address.startswith("tls://127.0.0.1:")  # the loopback, encrypted
        assert client.submit(sum, [1, 2]).result() == 3
        # another user of the machine, who has not its in-memory certificate, submits nothing
        with pytest.raises(CosimError, match="needs this client's certificates"):
            sweep_cluster.connect(address)
        with pytest.raises(OSError):
            distributed.Client(address.replace("tls://", "tcp://"), timeout=2)
    finally:
        client.close()
        cluster.close()


@pytest.mark.parametrize("address, warned", [
    ("tcp://10.1.2.3:8786", True), ("10.1.2.3:8786", True), ("ws://192.0.2.7:8786", True),
    ("tcp://[2001:db8::1]:8786", True),
    ("tcp://127.0.0.1:8786", False), ("127.0.0.2:8786", False), ("tcp://localhost:8786", False),
    ("tcp://[::1]:8786", False), ("tls://10.1.2.3:8786", False), ("wss://192.0.2.7:8786", False),
])
def test_plain_tcp_off_the_loopback_is_warned_about(address, warned):
    warning = sweep_cluster.plain_text_warning(address)
    assert (warning is not None) == warned
    if warned:
        assert address in warning and "tls://" in warning and "anyone" in warning


def test_certificates_are_for_tls_schedulers_only(tmp_path):
    with pytest.raises(CosimError, match="are for a tls:// scheduler, not tcp://127.0.0.1:1"):
        sweep_cluster.security("tcp://127.0.0.1:1", Tls(cert=tmp_path / "c.pem"))
    assert sweep_cluster.protocol_and_host("tls://[::1]:8786") == ("tls", "::1")
    assert sweep_cluster.protocol_and_host("host.example:8786") == ("tcp", "host.example")


def test_no_scheduler_there_is_one_line_and_leaves_no_campaign(fmu_dir, tmp_path, capsys):
    import socket

    import dask

    with socket.socket() as s:  # a loopback port that nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    command = ["sweep", "--scenario", "step-up", "--controller", "adaptive", "--samples", "2",
               "--fmus", str(fmu_dir), "--scheduler", f"tcp://127.0.0.1:{port}",
               "--output-dir", str(tmp_path / "c")]
    with dask.config.set({"distributed.comm.timeouts.connect": "1s"}):
        for _ in range(2):  # and the same command again: not "holds a campaign already"
            assert cli.main(command) == 2
            err = capsys.readouterr().err
            assert err.startswith(f"agc-cosim: error: cannot reach the Dask scheduler at "
                                  f"tcp://127.0.0.1:{port}: ") and err.count("\n") == 1, err
    assert list((tmp_path / "c").iterdir()) == []
