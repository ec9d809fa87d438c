"""Campaigns that survive faults (orchestrator/studies/sweep_engine.py), on the local cluster of
a campaign, 2 worker processes, over TCP on the loopback, with one retry allowed a sample
(``distributed.scheduler.allowed-failures = 1``):

* a worker killed (SIGKILL) during a sample: the sample runs again on another worker, its row
  is the row it would have had, written once;
* a sample that kills every worker that runs it: recorded as failed with that reason;
* the client killed (SIGKILL) mid-campaign, then ``sweep --resume``: only the missing samples
  run, and the table equals an uninterrupted campaign's row for row.
"""
from __future__ import annotations

import csv
import dataclasses
import io
import os
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import pytest

from conftest import ROOT
from orchestrator import cli
from orchestrator.master.fmi import CosimError
from orchestrator.studies import sweep, sweep_cluster, sweep_engine

distributed = pytest.importorskip("distributed")
pytest.importorskip("pyarrow")
CONTROLLER = "adaptive"
#: what says where and how long a sample ran, not what it gave
TIMING = ("worker", "wall_s", "cpu_s")


@pytest.fixture(scope="module")
def client():
    """The local cluster of a campaign (a worker holds only the sample it runs), over TCP."""
    import cloudpickle
    import dask

    cloudpickle.register_pickle_by_value(sys.modules[__name__])  # the tasks defined here
    with dask.config.set({"distributed.scheduler.allowed-failures": 1}):
        client, cluster = sweep_cluster.local(2, encrypt=False)
    yield client
    client.close()
    cluster.close()


def read(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def results(rows):
    return [{k: v for k, v in r.items() if k not in TIMING} for r in rows]


def killing_task(index, values, job, folder):
    """The loop's task, but sample 1 kills its worker (SIGKILL) halfway through, the first
    time it runs (or every time, for sample 2)."""
    marker = Path(job.marker) / f"killed-{index}"
    if index == 2 or (index == 1 and not marker.exists()):
        marker.write_text(str(os.getpid()))
        os.kill(os.getpid(), signal.SIGKILL)
    return sweep.loop_task(index, values, job, folder)


def test_a_killed_worker_loses_no_sample_and_duplicates_none(client, fmus, tmp_path):
    common = dict(seed=1, fmu_dir=fmus, stop_time=0.2, progress=False, plots=False,
                  client=client)
    reference = sweep.campaign("step-up", CONTROLLER, 6, output_dir=tmp_path / "ref", **common)
    assert reference["ok"] == 6
    plan = sweep.loop_campaign("step-up", CONTROLLER, 6, seed=1, fmu_dir=fmus, stop_time=0.2)
    job = dataclasses.replace(plan.job)
    job.marker = str(tmp_path)
    plan = dataclasses.replace(plan, task=killing_task, job=job)
    sweep_engine.run(plan, tmp_path / "faults", client=client, progress=False)
    rows, expected = read(tmp_path / "faults" / "samples.csv"), read(tmp_path / "ref" /
                                                                       "samples.csv")
    assert [int(r["sample"]) for r in rows] == list(range(6))  # each sample once
    # sample 1: its worker died in it, another ran it, and its row is the undisturbed one
    killed = (tmp_path / "killed-1").read_text()
    assert rows[1]["status"] == "ok" and rows[1]["worker"].rsplit(":", 1)[1] != killed
    assert results([rows[1]]) == results([expected[1]])
    # sample 2 killed both workers that ran it: a row with that reason, the campaign went on
    assert rows[2]["status"] == "failed"
    assert rows[2]["reason"].startswith("the workers died while running the sample")
    assert "on 2 different workers, but all those workers died" in rows[2]["reason"]
    others = [0, 3, 4, 5]
    assert results([rows[i] for i in others]) == results([expected[i] for i in others])
    client.wait_for_workers(2, timeout=60)  # the nannies bring the killed workers back


def test_a_client_killed_mid_campaign_resumes_to_the_same_table(client, fmus, tmp_path,
                                                                 capsys):
    address = client.scheduler.address
    assert address.startswith("tcp://127.0.0.1:")
    n, stop = 60, "0.5"
    options = ["--fmus", str(fmus), "--scheduler", address, "--no-plots"]
    command = ["sweep", "--scenario", "step-up", "--controller", CONTROLLER,
               "--samples", str(n), "--seed", "7", "--stop-time", stop, *options]
    folder = tmp_path / "killed"
    journal = folder / "samples.csv"
    process = subprocess.Popen([sys.executable, "-m", "orchestrator.cli", *command,
                                "--output-dir", str(folder)], cwd=ROOT,
                               stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120
    while not journal.is_file() or journal.read_bytes().count(b"\n") < 6:  # 5 rows at least
        assert process.poll() is None, process.stderr.read().decode()
        assert time.monotonic() < deadline, "the campaign did not start"
        time.sleep(0.005)
    os.kill(process.pid, signal.SIGKILL)
    assert process.wait() == -signal.SIGKILL
    process.stderr.close()
    text = journal.read_text()
    whole_lines = text[:text.rfind("\n") + 1]  # (a torn last line would run again)
    before = {r["sample"]: r for r in csv.DictReader(io.StringIO(whole_lines))}
    assert 5 <= len(before) < n, "the client was not killed mid-campaign"
    assert not (folder / "samples.parquet").exists()

    assert cli.main(["sweep", "--resume", str(folder), *options]) == 0
    err = capsys.readouterr().err
    assert f"resuming {folder}: {len(before)} of {n} samples have their row, " \
           f"{n - len(before)} to run" in err
    assert cli.main([*command, "--output-dir", str(tmp_path / "whole")]) == 0
    capsys.readouterr()
    resumed, whole = read(journal), read(tmp_path / "whole" / "samples.csv")
    assert [int(r["sample"]) for r in resumed] == list(range(n))
    assert results(resumed) == results(whole)  # row for row, every result column
    for row in resumed:  # the rows finished before the kill were not run again
        if row["sample"] in before:
            assert row == before[row["sample"]]


def test_a_rebuilt_fmu_keeps_its_content_digest(fmus):
    """Building the same sources again changes only the guid and the generation date of the
    modelDescription: a campaign on the rebuilt FMUs may resume; any other change may not."""
    original = (fmus / "AgcPlant.fmu").read_bytes()

    def rewritten(change):
        out = io.BytesIO()
        with zipfile.ZipFile(io.BytesIO(original)) as src, zipfile.ZipFile(out, "w") as dst:
            for info in src.infolist():
                dst.writestr(info.filename, change(info.filename, src.read(info)))
        return out.getvalue()

    def new_guid(name, data):
        if name != "modelDescription.xml":
            return data
        import re
        data = re.sub(rb'guid="[^"]*"', b'guid="{00000000-1111-2222-3333-444444444444}"', data)
        return re.sub(rb'generationDateAndTime="[^"]*"', b'generationDateAndTime="2001"', data)

    def new_default(name, data):
        return data.replace(b'name="m_c"', b'name="m_c" ') if name == "modelDescription.xml" \
            else data

    digest = sweep_engine.content_digest(original)
    assert sweep_engine.content_digest(rewritten(new_guid)) == digest
    assert rewritten(new_guid) != original
    assert sweep_engine.content_digest(rewritten(new_default)) != digest


def test_workers_without_the_campaigns_code_are_refused_before_any_sample():
    class Client:
        def __init__(self, answers):
            self.answers = answers

        def run(self, function, on_error):
            assert function is sweep_engine.code_version and on_error == "return"
            return self.answers

    mine = sweep_engine.code_version()
    sweep_engine.check_workers(Client({"tls://10.0.0.5:1": mine}))
    with pytest.raises(CosimError, match=r"worker tls://10.0.0.5:1 cannot run the campaign's "
                                         r"code \(ModuleNotFoundError: .*orchestrator.*\): "
                                         r"install agc-cosim\[sweep\]"):
        sweep_engine.check_workers(Client({"tls://10.0.0.5:1": ModuleNotFoundError(
            "No module named 'orchestrator'")}))
    with pytest.raises(CosimError, match="runs agc-cosim 0.0.1, this client"):
        sweep_engine.check_workers(Client({"tls://10.0.0.5:1": "0.0.1"}))
