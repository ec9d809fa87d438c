"""orchestrator.experiment.checks: the one validation of --set, --step and scenarios, against the FMUs.

The argument checks are also drawn by hypothesis, through ``agc-cosim run`` itself: every
drawn command either runs or fails with one line and exit code 2, never a traceback, and what
it accepts the FMUs take without logging an error.
"""
from __future__ import annotations

import math
import os
import shutil

import pytest
from hypothesis import HealthCheck, example, given, settings, strategies as st

from conftest import require_fmu
from orchestrator.experiment import checks, scenario as scenarios
from orchestrator import cli
from orchestrator.build import CONTROLLERS, PLANT
from orchestrator.master.fmi import CosimError
from orchestrator.master.system import agc_system


@pytest.fixture(scope="module")
def loop(fmu_dir):
    return agc_system(require_fmu(fmu_dir, PLANT), require_fmu(fmu_dir, "PidController"))


def test_parse_set():
    assert checks.parse_set(["plant.F_c=3250", "controller.Kp = 1e4"]) == {
        "plant": {"F_c": 3250.0}, "controller": {"Kp": 1e4}}
    for bad, message in (("plant.F_c", "INSTANCE.NAME=VALUE"), ("pump.F_c=1", "no instance"),
                         ("plant.F_c=x", "not a number"), ("plant.F_c=inf", "not finite")):
        with pytest.raises(CosimError, match=message):
            checks.parse_set([bad])


def test_check_static():
    up = scenarios.load("load-step")
    assert checks.check_static(up, None, None) == (5.0, 1e-3)
    assert checks.check_static(up, 2e-3, 3.0) == (3.0, 2e-3)
    with pytest.raises(CosimError, match="2.5 s lies outside the run"):
        checks.check_static(up, None, 2.0)
    with pytest.raises(CosimError, match="does not divide"):
        checks.check_static(up, 7e-4, None)


def test_start_values_against_the_fmus(loop):
    plant = loop.components["plant"].path
    checks.check_start_values("plant", plant, {"--set": {"F_c": 3000.0, "x_start": 1e-3}})
    for values, message in (({"x": 1.0}, "continuous output"), ({"F_cc": 1.0}, "F_c"),
                            ({"m_c": -1.0}, r"outside its range \[0"),
                            ({"m_c": 0.0}, "m_c = 0.0 must be > 0"),
                            ({"F_s": 2000.0}, "F_s")):
        with pytest.raises(CosimError, match=message):
            checks.check_start_values("plant", plant, {"--set": values})
    # the merged values are validated together: the scenario's F_c with a --set F_s
    with pytest.raises(CosimError, match="scenario s / --set on plant"):
        checks.check_start_values("plant", plant, {"scenario s": {"F_c": 3000.0},
                                                   "--set": {"F_s": 2900.0}})


def test_scenario_inputs_against_the_fmus(loop):
    checks.check_against_fmus(loop, scenarios.load("load-step"))
    bad = scenarios.Scenario.from_dict("bad", {"stop_time": 1.0, "events": [
        {"time": 0.5, "variable": "plant.p_L", "value": 1.0}]})
    with pytest.raises(CosimError, match="plant.p_L is a output, not an input"):
        checks.check_against_fmus(loop, bad)


def test_loop_rate_and_step_warning(fmu_dir):
    rate, how = checks.loop_rate("PidController", {})
    assert rate == pytest.approx(8e4 * 1.9e-5 * 5.0 / 0.113354) and "crossover" in how
    # the adaptive default feeds the position back like the PID; its full-state law: k3
    assert checks.loop_rate("AdaptiveBacksteppingController", {}) == (rate, how)
    assert checks.loop_rate("AdaptiveBacksteppingController", {"state_feedback": 1.0})[0] == 410.0
    assert checks.loop_rate("BacksteppingController", {"k2": 500.0}) == (500.0, "k2 = 500 1/s")
    assert checks.loop_rate("TestPController", {}) is None
    system = agc_system(require_fmu(fmu_dir, PLANT),
                        require_fmu(fmu_dir, CONTROLLERS["adaptive"]))
    assert checks.step_warning(system, 1e-3) is None
    assert checks.step_warning(system, 0.01) is None
    assert "below 0.0149 s" in checks.step_warning(system, 0.02)


def test_output_path(tmp_path):
    assert checks.output_path(tmp_path / "a.ssp", ".ssp") == tmp_path / "a.ssp"
    with pytest.raises(CosimError, match="is a folder"):
        checks.output_path(tmp_path, ".ssp")
    with pytest.raises(CosimError, match="expected a .ssp file name"):
        checks.output_path(tmp_path / "a.zip", ".ssp")


# ---- property-based: agc-cosim run on drawn arguments ------------------------------------
VARIABLES = st.sampled_from(["plant.F_c", "plant.F_s", "plant.m_c", "plant.x", "plant.z",
                             "plant.b_l", "plant.x_start", "plant.F_load", "plant.nope",
                             "controller.Kp", "controller.x_ref", "controller.v", "pump.F_c",
                             "plant", ".F_c", "plant."])
VALUES = st.one_of(st.floats(allow_nan=True, allow_infinity=True).map(repr),
                   st.sampled_from(["0", "-1", "1e300", "2500", "abc", "", "0.3"]))
SET_ITEMS = st.tuples(VARIABLES, st.sampled_from(["=", "", "=="]), VALUES).map("".join)
STEPS = st.one_of(st.none(), st.sampled_from([1e-3, 2e-3, 5e-3, 7e-4, 0.0, -1e-3, 3e-3,
                                              math.nan, 0.01, 1e-4]))


@pytest.fixture(scope="module")
def real_folder(fmu_dir, tmp_path_factory):
    folder = tmp_path_factory.mktemp("drawn")
    for name in (PLANT, CONTROLLERS["pid"]):
        shutil.copy(require_fmu(fmu_dir, name), folder)
    return folder


@settings(derandomize=bool(os.environ.get("CI")), max_examples=40, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(items=st.lists(SET_ITEMS, max_size=3), step=STEPS)
@example(items=["plant.x_start=2500"], step=None)   # the plant takes it, the controller not
def test_drawn_run_arguments_run_or_fail_in_one_line(capsys, real_folder, items, step):
    argv = ["run", "--scenario", "step-up", "--controller", "pid", "--fmus", str(real_folder),
            "--stop-time", "0.01"] + [f"--set={item}" for item in items]
    if step is not None:
        argv.append(f"--step={step!r}")
    code = cli.main(argv)
    out, err = capsys.readouterr()
    assert "Traceback" not in err
    if code == 0:
        assert out.startswith("| controller |")
        assert "fmu." not in err and "error" not in err   # nothing the FMUs refused
    else:
        assert code == 2, err
        lines = [line for line in err.splitlines() if not line.startswith("agc-cosim: warning")]
        # one line that says it all; an FMU's refusal adds its last log messages, indented
        assert lines[0].startswith("agc-cosim: error: "), err
        assert all(line.startswith("  ") for line in lines[1:]), err
        if len(lines) > 1:
            assert "refused" in lines[0] or "returned" in lines[0], err


@settings(derandomize=bool(os.environ.get("CI")), max_examples=12, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(items=st.lists(SET_ITEMS, max_size=2), step=STEPS)
@example(items=["plant.x_start=2500"], step=None)
@example(items=["plant.F_c=3000"], step=2e-3)     # accepted by both
def test_run_and_export_ssp_give_the_same_verdict(capsys, real_folder, tmp_path_factory,
                                                  items, step):
    """One validation: drawn --set and --step are refused by both commands with the same
    line, or accepted by both."""
    folder = tmp_path_factory.mktemp("verdict")
    short = folder / "short.json"      # a short run: both commands simulate it
    short.write_text('{"stop_time": 0.06, "inputs": {"controller.x_ref": 0.0}, "events": '
                     '[{"time": 0.0, "variable": "controller.x_ref", "value": 0.0005}]}')
    common = ["--scenario", str(short), "--controller", "pid", "--fmus", str(real_folder)] \
        + [f"--set={item}" for item in items] + ([f"--step={step!r}"] if step is not None else [])
    verdicts = []
    for command in (["run"], ["export-ssp", "--output", str(folder / "x.ssp")]):
        code = cli.main(command[:1] + common + command[1:])
        err = capsys.readouterr().err
        errors = [line for line in err.splitlines() if line.startswith("agc-cosim: error: ")]
        # export-ssp runs the loop with its host's coupling and says so before the reason
        reason = [e.removeprefix("agc-cosim: error: ").split("so it would in the host: ")[-1]
                  .split(" at t = ")[0].split("; last log")[0] for e in errors]
        verdicts.append((code, reason))
    assert verdicts[0] == verdicts[1]
