"""Sweeps on a local Dask cluster of 2 worker processes (orchestrator.studies.sweep, sweep_report).

One cluster for the module (it takes seconds to start); the scenarios are cut to 0.3 s.
"""
import argparse
import csv
import math
import os
import shlex

import numpy as np
import pytest

from conftest import require_fmu
from orchestrator import cli
from orchestrator.cli.loop import simulate
from orchestrator.experiment.checks import parse_set
from orchestrator.studies import sampling, sweep, sweep_report
from orchestrator.master.results import Result
from orchestrator.studies.sweep_report import Table

pytest.importorskip("distributed")
CONTROLLER = "adaptive"
STOP = 0.3


@pytest.fixture(scope="module")
def client():
    client, cluster = sweep.start_client(None, 2)
    yield client
    client.close()
    cluster.close()


@pytest.fixture(scope="module")
def fmus(fmu_dir):
    require_fmu(fmu_dir, "AgcPlant")
    require_fmu(fmu_dir, "AdaptiveBacksteppingController")
    return fmu_dir


def one_by_one(fmus, values):
    """The metrics of ``agc-cosim run --set ...`` for one sample, in this process."""
    args = argparse.Namespace(scenario="step-up", step=None, stop_time=STOP, gains=None,
                              coupling="gauss-seidel",
                              set=[f"{name}={value!r}" for name, value in values.items()])
    _, result, metrics = simulate(args, CONTROLLER, fmus)
    return metrics


def same(a, b):
    return a == b or (isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b))


def test_sweep_rows_equal_the_runs_one_by_one(client, fmus, tmp_path):
    summary = sweep.campaign("step-up", CONTROLLER, 3, seed=5, fmu_dir=fmus, output_dir=tmp_path,
                             stop_time=STOP, client=client, progress=False, plots=False)
    with open(tmp_path / "samples.csv") as f:
        rows = list(csv.DictReader(f))
    assert [int(r["sample"]) for r in rows] == [0, 1, 2]
    assert summary["finished"] == summary["ok"] == 3
    parameters = [name for name in rows[0] if name.startswith("plant.")]
    assert len(parameters) == len(sampling.DEFAULT_FACTORS)  # the model-error ranges
    for row in rows:
        assert row["status"] == "ok" and int(row["worker"]) != os.getpid()
        values = {name: float(row[name]) for name in parameters}
        reference = one_by_one(fmus, values)
        for name, value in reference.items():  # bit-identical: reset instances == fresh ones
            if isinstance(value, bool):
                assert row[name] == str(value), name
            else:
                assert same(float(row[name]), value), name
    # the worst sample's command line is one the CLI parses, with the sample's exact values
    worst = summary["worst"][0]
    args = cli.make_parser().parse_args(shlex.split(worst["command"])[1:])
    assert parse_set(args.set)["plant"] == {name.split(".", 1)[1]: worst[name]
                                                for name in parameters}
    assert (tmp_path / "summary.md").is_file() and (tmp_path / "summary.json").is_file()
    paths = sweep_report.plot([dict(r, status="ok") for r in summary["worst"]],
                              parameters[:2], ["peak_abs_e_m"], tmp_path / "plots")
    assert [p.name for p in paths] == ["hist.png", "scatter-peak_abs_e_m.png"]
    assert all(p.stat().st_size > 1000 for p in paths)


def test_a_refused_sample_is_reported_and_the_next_one_runs(client, fmus):
    job, blobs = sweep.make_job("step-up", CONTROLLER, fmus, stop_time=STOP)
    samples = [{"plant.m_c": 1800.0}, {"plant.m_c": -1.0}, {"plant.m_c": 1800.0},
               {"plant.m_c": 1800.0}]
    first = sweep.execute(client, job, blobs, samples[:1])  # a sweep before on the same cluster
    rows = sorted(sweep.execute(client, job, blobs, samples), key=lambda r: r["sample"])
    assert [r["status"] for r in rows] == ["ok", "failed", "ok", "ok"]
    assert first[0]["peak_abs_e_m"] == rows[0]["peak_abs_e_m"]
    assert "m_c" in rows[1]["reason"] and rows[1]["meets_targets"] is False
    # after a failure the cached, reset instances give the same result as before it
    for name in ("peak_abs_e_m", "iae_m_s", "peak_abs_v_V"):
        assert rows[0][name] == rows[2][name] == rows[3][name]
    assert math.isfinite(rows[0]["peak_abs_e_m"]) and rows[0]["peak_abs_e_m"] > 0


def synthetic(e, v, t_end=1.0, n=1001):
    t = np.linspace(0.0, t_end, n)
    x_d = np.full(n, 5e-4)
    return Result(["time", "plant.x", "controller.x_d", "controller.v"],
                  np.column_stack([t, x_d + e(t), x_d, v(t)]))


def test_limit_cycle_and_targets_from_the_recording():
    class NoLoad:  # a scenario without a load step
        def event_times(self, variable):
            return []
    cycling = sweep.sample_metrics(synthetic(lambda t: 3e-6 * np.sin(2 * np.pi * 20 * t),
                                             lambda t: 0.5 * np.sign(np.sin(2 * np.pi * 20 * t))),
                                   NoLoad())
    assert cycling["limit_cycle"] and not cycling["meets_targets"]
    settled = sweep.sample_metrics(synthetic(lambda t: 2e-6 * np.exp(-20 * t),
                                             lambda t: 0.3 + 0 * t), NoLoad())
    assert not settled["limit_cycle"] and settled["meets_targets"]
    assert settled["settle_time_s"] < sweep.SETTLE_BY


def test_rows_are_on_disk_as_they_complete(tmp_path):
    table = Table(tmp_path / "samples.csv", ["sample", "plant.F_c", "status"])
    table.add({"sample": 1, "plant.F_c": 0.1 + 0.2, "status": "ok"})
    with open(tmp_path / "samples.csv") as f:  # before finish(): an interrupted sweep keeps it
        assert list(csv.DictReader(f)) == [{"sample": "1", "plant.F_c": repr(0.1 + 0.2),
                                            "status": "ok"}]
    table.add({"sample": 0, "plant.F_c": 2.0, "status": "failed"})
    rows = table.finish()
    assert [r["sample"] for r in rows] == [0, 1]
    with open(tmp_path / "samples.csv") as f:
        assert [float(r["plant.F_c"]) for r in csv.DictReader(f)] == [2.0, 0.1 + 0.2]


def test_the_cli_runs_on_an_existing_scheduler(client, fmus, tmp_path, capsys):
    address = client.scheduler.address
    code = cli.main(["sweep", "--scenario", "step-up", "--controller", CONTROLLER,
                     "--samples", "2", "--sampling", "uniform", "--seed", "3",
                     "--vary", "plant.F_c=x0.8:x1.2", "--stop-time", str(STOP),
                     "--fmus", str(fmus), "--scheduler", address, "--no-plots",
                     "--output-dir", str(tmp_path)])
    out, err = capsys.readouterr()
    assert code == 0 and "2 of 2 samples finished: 2 ran" in out
    # regression (issue 13): --no-plots still reported plots
    assert "no figures" in err and "plots" not in err and not list(tmp_path.glob("*.png"))
    with open(tmp_path / "samples.csv") as f:
        rows = list(csv.DictReader(f))
    assert [r["status"] for r in rows] == ["ok", "ok"]
    assert all(2000.0 <= float(r["plant.F_c"]) <= 3000.0 for r in rows)
