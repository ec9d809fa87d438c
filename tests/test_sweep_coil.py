"""Campaigns of a coil through the roll stand (orchestrator/studies/sweep_coil.py) on local Dask
clusters: a user's coil file of 2 s, a handful of samples.

* the table's columns, the default ranges around the coil's own values, the summary's
  percentiles and worst samples, whose command line re-run with ``agc-cosim run`` gives the
  row's figures bit for bit (realistic sensors: the instances reset between samples, noise
  generators included, are fresh ones);
* a sample the stand cannot take recorded with its reason, and the resume of a coil campaign
  to the table that ran through;
* the refusals, one line each: a loop's option on a coil, a coil's on a loop, a changed coil.
"""
from __future__ import annotations

import csv
import json
import shlex

import pytest

from conftest import require_fmu
from orchestrator import cli
from orchestrator.master.fmi import CosimError
from orchestrator.mill import stand as mill
from orchestrator.studies import sampling, sweep, sweep_coil

pytest.importorskip("distributed")
pyarrow_parquet = pytest.importorskip("pyarrow.parquet")
METRICS = ["h_2sigma_um", "h_max_um", "h_mean_um", "eps_2sigma_pp", "eps_max_pp",
           "F_range_pct", "F_max_dev_pct"]
TIMING = ("worker", "wall_s", "cpu_s")
COIL = {"kind": "coil", "description": "2 s of graphite anode at 30 m/min",
        "electrode": "graphite", "mill": {"base": "pilot-calender", "M": 4.0e9}, "width": 0.30,
        "disturbances": {"cw_amplitude": 0.02, "cw_wavelength": 0.5, "ecc_amplitude": 1.5e-6,
                         "ecc_phase": 0.3},
        "target": [[0.0, 124e-6]], "speed": [[0.0, 0.5]],
        "stop_time": 2.0, "step_size": 0.001, "t_settle": 0.5}


@pytest.fixture(scope="module")
def fmus(fmu_dir):
    for name in mill.stand_fmus() + ("PidController",):
        require_fmu(fmu_dir, name)
    return fmu_dir


@pytest.fixture
def coil_file(tmp_path):
    path = tmp_path / "short.json"
    path.write_text(json.dumps(COIL))
    return path


def read(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def one_line(capsys, expected):
    err = capsys.readouterr().err
    assert expected in err and err.count("\n") == 1 and err.startswith("agc-cosim: error: "), err


def test_a_coil_campaign_gives_the_figures_of_run_and_its_worst_command_reproduces_them(
        client, fmus, coil_file, tmp_path, monkeypatch, capsys):
    out = tmp_path / "campaign"
    summary = sweep_coil.campaign(str(coil_file), "position", 4, sensors="realistic",
                                  fmu_dir=fmus, output_dir=out, client=client, progress=False)
    parameters = list(sampling.DEFAULT_FACTORS) + list(sweep_coil.STAND_FACTORS)
    table = pyarrow_parquet.read_table(out / "samples.parquet")
    assert table.column_names == ["sample", *parameters, "status", "reason", *METRICS, *TIMING]
    rows = table.to_pylist()
    assert [r["sample"] for r in rows] == [0, 1, 2, 3]
    assert all(r["status"] == "ok" for r in rows), [r["reason"] for r in rows]
    # the default ranges are around the coil's own values: its mill's M, its disturbances
    ranges = json.loads((out / "campaign.json").read_text())["sampling"]["ranges"]
    assert "stand.M=3200000000.0:4800000000.0" in ranges
    assert "stand.cw_amplitude=0.01:0.03" in ranges
    for text in ranges:
        r = sampling.parse_range(text)
        assert all(r.low <= row[r.name] <= r.high for row in rows), r
    # the summary: percentiles of every figure, the worst samples by thickness 2 sigma
    assert summary["ok"] == 4 and summary["failed"] == 0 and list(summary["percentiles"]) == METRICS
    h = sorted((r["h_2sigma_um"] for r in rows), reverse=True)
    assert [w["h_2sigma_um"] for w in summary["worst"]] == h
    assert summary["percentiles"]["h_2sigma_um"]["p100"] == h[0] > 0
    markdown = (out / "summary.md").read_text()
    assert "## Worst samples (largest thickness 2 sigma)" in markdown
    assert summary["worst"][0]["command"] in markdown and "Sensors realistic" in markdown
    assert summary["figures"] == ["hist.png", "scatter-h_2sigma_um.png",
                                  "scatter-eps_2sigma_pp.png", "scatter-F_range_pct.png"]
    assert all((out / name).stat().st_size > 1000 for name in summary["figures"])
    # the worst sample's command line, run by agc-cosim run in this process: the same figures
    worst, seen, metrics = summary["worst"][0], [], mill.metrics
    monkeypatch.setattr(mill, "metrics", lambda *a: seen.append(metrics(*a)) or seen[-1])
    command = shlex.split(worst["command"])
    assert command[:6] == ["agc-cosim", "run", "--scenario", str(coil_file), "--mode", "position"]
    assert "--sensors" in command and command[command.index("--sensors") + 1] == "realistic"
    assert cli.main(command[1:] + ["--fmus", str(fmus)]) == 0
    assert seen == [{m: worst[m] for m in METRICS}]
    assert f"| position | {worst['h_2sigma_um']:.3f} |" in capsys.readouterr().out


def test_instances_reset_after_another_sample_give_a_fresh_run(fmus, coil_file):
    """What a worker does: the stand's instances (noise generators included) reset after one
    sample run the next as fresh ones, and as ``agc-cosim run`` would."""
    plan = sweep_coil.coil_campaign(str(coil_file), "monitor", 2, sensors="realistic",
                                    fmu_dir=fmus)
    before = dict(sweep._INSTANCES)
    try:
        second = [sweep_coil.coil_task(i, plan.values(i), plan.job, fmus) for i in (0, 1)][1]
        again = sweep_coil.coil_task(1, plan.values(1), plan.job, fmus)
    finally:
        for key in [k for k in sweep._INSTANCES if k not in before]:
            sweep._INSTANCES.pop(key).close()
    sets = {}
    for name, value in plan.values(1).items():
        instance, _, variable = name.partition(".")
        sets.setdefault(instance, {})[variable] = value
    fresh = mill.run_coil(fmus, plan.job.coil, "monitor", options=mill.Options(sets=sets),
                          progress=False)
    assert second["status"] == "ok" and second["h_2sigma_um"] > 0
    assert {m: second[m] for m in METRICS} == {m: again[m] for m in METRICS} \
        == mill.metrics(fresh, plan.job.coil)


def test_a_failed_sample_has_its_reason_and_a_coil_campaign_resumes(fmus, coil_file, tmp_path,
                                                                    capsys):
    """On the command line, the campaign's own cluster: coating-weight amplitudes of 1 and
    more are refused by the stand (the entry coating weight would reach zero)."""
    out = tmp_path / "campaign"
    command = ["sweep", "--scenario", str(coil_file), "--mode", "gaugemeter", "--controller",
               "pid", "--samples", "3", "--vary", "stand.cw_amplitude=0.9:1.2",
               "--vary", "stand.M=x0.8:x1.2", "--fmus", str(fmus), "--workers", "1",
               "--no-plots", "--output-dir", str(out)]
    assert cli.main(command) == 0
    printed, err = capsys.readouterr()
    assert "3 of 3 samples of short (gaugemeter) finished: 1 ran, 2 failed" in printed
    rows = read(out / "samples.csv")
    for row in rows:
        amplitude = float(row["stand.cw_amplitude"])
        assert row["status"] == ("ok" if amplitude < 1.0 else "failed"), row
        if amplitude >= 1.0:
            assert row["reason"].startswith(f"coil short / --set on stand: cw_amplitude = "
                                            f"{amplitude!r} must be < 1"), row["reason"]
            assert row["h_2sigma_um"] == ""
        else:
            assert float(row["h_2sigma_um"]) > 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["failures"][0]["count"] == 2
    assert "--mode gaugemeter --controller pid" in summary["failures"][0]["command"]
    # an interrupted campaign: its journal holds the first row only; the resume runs the rest
    header, first = (out / "samples.csv").read_text().splitlines()[:2]
    (out / "samples.csv").write_text(f"{header}\n{first}\n")
    assert cli.main(["sweep", "--resume", str(out), "--fmus", str(fmus), "--workers", "1",
                     "--no-plots"]) == 0
    assert "1 of 3 samples have their row, 2 to run" in capsys.readouterr().err

    def results(table):
        return [{k: v for k, v in r.items() if k not in TIMING} for r in table]

    assert results(read(out / "samples.csv")) == results(rows)
    # what the resume refuses, one line each, before any cluster starts
    assert cli.main(["sweep", "--resume", str(out), "--mode", "monitor",
                     "--fmus", str(fmus)]) == 2
    one_line(capsys, 'the campaign has mode = "gaugemeter", this command "monitor"')
    coil_file.write_text(json.dumps({**COIL, "width": 0.31}))
    assert cli.main(["sweep", "--resume", str(out), "--fmus", str(fmus)]) == 2
    one_line(capsys, "the coil is not the one the campaign ran (its content changed since)")
    coil_file.write_text(json.dumps({**COIL, "description": "a description changes nothing"}))
    assert cli.main(["sweep", "--resume", str(out), "--fmus", str(fmus), "--no-plots"]) == 0
    assert "3 of 3 samples have their row, 0 to run" in capsys.readouterr().err
    with pytest.raises(CosimError, match="holds a 'coil' campaign, not one of the loop"):
        sweep.recorded(out)


@pytest.mark.parametrize("extra, expected", [
    # a loop's option on a coil
    (["--scenario", "COIL", "--controller", "backstepping"],
     "--controller 'backstepping' cannot run the stand: it has no integral action"),
    (["--scenario", "COIL", "--mode", "force", "--vary", "controller.k1=1:2"],
     "--vary controller.k1: the force mode has no controller (instances: force, plant, stand)"),
    (["--scenario", "COIL", "--mode", "monitor", "--set", "force.Kp_F=1"],
     "--set force.*: the monitor mode has no force"),
    (["--scenario", "COIL", "--vary", "stand.MM=1:2"], "--vary stand.MM: no such parameter"),
    (["--scenario", "COIL", "--stop-time", "0.4"],
     "t_settle = 0.5 s: --stop-time 0.4 s ends before the steady-coil figures start"),
    # a coil's option on a loop
    (["--scenario", "step-up", "--controller", "adaptive", "--mode", "monitor"],
     "--mode is for a coil scenario, not step-up (a loop)"),
    (["--scenario", "step-up", "--controller", "adaptive", "--vary", "stand.M=x0.8:x1.2"],
     "--vary stand.M: the loop has no stand (instances: plant, controller"),
])
def test_options_that_cannot_apply_are_refused_in_one_line(fmus, coil_file, capsys, extra,
                                                           expected):
    extra = [str(coil_file) if word == "COIL" else word for word in extra]
    assert cli.main(["sweep", *extra, "--samples", "2", "--fmus", str(fmus)]) == 2
    one_line(capsys, expected)


def test_a_coil_campaign_is_not_resumed_as_a_loop_and_quiet_disturbances_are_not_varied(
        fmus, tmp_path):
    (tmp_path / "campaign.json").write_text(json.dumps({"kind": "loop"}))
    with pytest.raises(CosimError, match="holds a 'loop' campaign, not one of a coil"):
        sweep_coil.recorded(tmp_path)
    quiet = tmp_path / "quiet.json"
    quiet.write_text(json.dumps({**COIL, "disturbances": {"ecc_amplitude": 1e-6}}))
    plan = sweep_coil.coil_campaign(str(quiet), "force", 2, fmu_dir=fmus,
                                    fixed={"stand": {"M": 6e9}})
    assert "stand.cw_amplitude" not in plan.parameters and "stand.ecc_amplitude" in plan.parameters
    assert sorted(plan.fmus) == ["AgcPlant.fmu", "ForceController.fmu", "RollStand.fmu"]
    # a factor is of the value the run would have: here the fixed --set value
    varied = sweep_coil.coil_campaign(str(quiet), "force", 2, fmu_dir=fmus,
                                      fixed={"stand": {"M": 6e9}}, vary=["stand.M=x0.5:x1"])
    assert varied.sampling["ranges"] == ["stand.M=3000000000.0:6000000000.0"]


def test_the_summary_of_constructed_rows():
    """No Dask, no FMUs: the worst order, the rank correlations, the command lines."""
    parameters = ["stand.M", "plant.F_c", "stand.width"]
    rows = [{"sample": i, "stand.M": 4e9 + 1e8 * i, "plant.F_c": 3000.0 - 10.0 * i ** 2,
             "stand.width": 0.3, "status": "ok", "reason": "",
             **{m: float(i) for m in METRICS}, "h_2sigma_um": 0.1 * (i - 2) ** 2 + 0.01 * i}
            for i in range(6)]
    rows[3] = {**{k: v for k, v in rows[3].items() if k not in METRICS}, "status": "failed",
               "reason": "coil c / --set on stand: cw_amplitude = 1.5 must be < 1"}
    info = dict(scenario="my coils/c.json", coil="c", mode="force", controller="pid",
                gains="paper", sensors=None, sensor_set="ideal", fixed={"stand": {"M": 1.0}},
                step=None, stop_time=2.0, coupling="jacobi", window_s=[0.5, 2.0],
                h_target_um=124.0, samples=6, seed=1, sampling="lhs", ranges=[])
    summary = sweep_coil.summarise(rows, parameters, METRICS, info)
    assert summary["ok"] == 5 and summary["failed"] == 1
    by_h = sorted((r for r in rows if r["status"] == "ok"), key=lambda r: -r["h_2sigma_um"])
    assert [w["sample"] for w in summary["worst"]] == [r["sample"] for r in by_h] == [5, 4, 0, 1, 2]
    correlations = summary["rank_correlations"]
    assert list(correlations) == ["h_2sigma_um", "eps_2sigma_pp", "F_range_pct"]
    assert correlations["eps_2sigma_pp"] == pytest.approx({"stand.M": 1.0, "plant.F_c": -1.0})
    assert "stand.width" not in correlations["h_2sigma_um"]  # it does not vary
    command = shlex.split(summary["worst"][0]["command"])
    assert command[:6] == ["agc-cosim", "run", "--scenario", "my coils/c.json", "--mode", "force"]
    assert "--controller" not in command and "--gains" not in command  # no position controller
    assert command[6:10] == ["--stop-time", "2.0", "--coupling", "jacobi"]
    assert command.count("--set") == 3 and "stand.M=4500000000.0" in command  # varied wins
    markdown = sweep_coil.to_markdown(summary)
    assert markdown.startswith("# Sweep c / force\n") and "## What drives the spread" in markdown
    assert "| stand.M | " in markdown and "1 x coil c / --set on stand" in markdown
