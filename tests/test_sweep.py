"""Sweeps of the loop on a local Dask cluster of 2 worker processes (orchestrator.studies.sweep).

One cluster for the module (it takes seconds to start), the local cluster users get (TLS with
an in-memory certificate); the scenarios are cut to 0.3 s.
"""
import argparse
import csv
import json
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
from orchestrator.master.fmi import CosimError
from orchestrator.master.results import Result

pytest.importorskip("distributed")
CONTROLLER = "adaptive"
STOP = 0.3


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
        assert row["status"] == "ok" and int(row["worker"].rsplit(":", 1)[1]) != os.getpid()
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


def test_the_cli_runs_a_campaign_and_refuses_to_change_it(fmus, tmp_path, capsys):
    """The command line end to end on its own local cluster; then the refusals of --resume,
    each one line before any cluster starts."""
    scenario = tmp_path / "short.json"  # a scenario file of the user's, changed below
    scenario.write_text(json.dumps({"stop_time": STOP, "step_size": 1e-3,
                                    "inputs": {"controller.x_ref": 0.0},
                                    "events": [{"time": 0.0, "variable": "controller.x_ref",
                                                "value": 5e-4}]}))
    out = tmp_path / "campaign"
    command = ["sweep", "--scenario", str(scenario), "--controller", CONTROLLER,
               "--samples", "2", "--sampling", "uniform", "--seed", "3",
               "--vary", "plant.F_c=x0.8:x1.2", "--fmus", str(fmus), "--workers", "1",
               "--no-plots", "--output-dir", str(out)]
    assert cli.main(command) == 0
    printed, err = capsys.readouterr()
    assert "2 of 2 samples finished: 2 ran" in printed
    # regression: --no-plots still reported plots
    assert "no figures" in err and "plots" not in err and not list(out.glob("*.png"))
    with open(out / "samples.csv") as f:
        rows = list(csv.DictReader(f))
    assert [r["status"] for r in rows] == ["ok", "ok"]
    assert all(2000.0 <= float(r["plant.F_c"]) <= 3000.0 for r in rows)
    recorded = json.loads((out / "campaign.json").read_text())
    assert recorded["sampling"]["ranges"] == ["plant.F_c=2000.0:3000.0"]

    def refusal(*extra):
        assert cli.main(["sweep", "--resume", str(out), "--fmus", str(fmus), *extra]) == 2
        message = capsys.readouterr().err
        assert message.count("\n") == 1 and message.startswith("agc-cosim: error: "), message
        return message

    assert "holds a campaign already: continue it with --resume" in (
        cli.main(command) == 2 and capsys.readouterr().err)
    assert "sampling.seed = 3, this command 4" in refusal("--seed", "4")
    assert "sampling.method" in refusal("--sampling", "lhs")
    assert "sampling.ranges" in refusal("--vary", "plant.F_c=x0.7:x1.3")
    assert "fixed.plant.m_c = none, this command 1900.0" in refusal("--set", "plant.m_c=1900")
    assert "controller = \"adaptive\", this command \"pid\"" in refusal("--controller", "pid")
    # the same command again with --resume: nothing to run, the same table
    assert cli.main(command[:-2] + ["--resume", str(out)]) == 0
    assert "2 of 2 samples have their row, 0 to run" in capsys.readouterr().err
    with open(out / "samples.csv") as f:
        assert list(csv.DictReader(f)) == rows
    # a changed scenario file and a changed FMU are refused
    changed = json.loads(scenario.read_text())
    changed["events"][0]["value"] = 4e-4
    scenario.write_text(json.dumps(changed))
    assert "the scenario is not the one the campaign ran" in refusal()
    scenario.write_text(json.dumps({**changed, "events": [dict(changed["events"][0], value=5e-4)],
                                    "description": "a description does not change a run"}))
    other = tmp_path / "fmus"
    other.mkdir()
    for name in ("AgcPlant.fmu", "AdaptiveBacksteppingController.fmu"):
        (other / name).write_bytes((fmus / name).read_bytes())
    assert cli.main(["sweep", "--resume", str(out), "--fmus", str(other)]) == 0
    capsys.readouterr()
    (other / "AdaptiveBacksteppingController.fmu").write_bytes(
        require_fmu(fmus, "PidController").read_bytes())
    assert ("AdaptiveBacksteppingController.fmu is not the FMU the campaign ran"
            in refusal("--fmus", str(other)))


def test_bad_campaign_options_are_one_line(fmus, tmp_path, capsys):
    for extra, expected in (
            ([], "a new campaign needs --scenario, --controller, --samples"),
            (["--scenario", "step-up", "--controller", CONTROLLER, "--samples", "0"],
             "--samples 0: a campaign needs at least one sample"),
            (["--scenario", "step-up", "--controller", CONTROLLER, "--samples", "2",
              "--tls-cert", "x.pem"], "are for a tls:// --scheduler"),
            (["--resume", str(tmp_path), "--output-dir", str(tmp_path / "x")],
             "leave out --output-dir")):
        assert cli.main(["sweep", "--fmus", str(fmus), *extra]) == 2
        err = capsys.readouterr().err
        assert expected in err and err.count("\n") == 1, err
    with pytest.raises(CosimError, match="no such parameter"):
        sweep.loop_campaign("step-up", CONTROLLER, 2, vary=["plant.F_cc=1:2"], fmu_dir=fmus)
