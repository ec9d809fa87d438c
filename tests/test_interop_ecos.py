"""The project's exported ``.ssp`` in a second third-party master: ecos (ecospy).

One archive exercises everything a host must take from it: a plant parameter given with
``--set``, a scenario start value (``x_start``), the adaptive controller's Jacobi predictor
(``sample_delay`` = 1), an input's initial value, an event at t = 0 and one during the run.
ecos loads it with a plain ``init`` (no parameter set named), in a subprocess with libpython
preloaded and the venv's ``bin`` first on ``PATH`` (orchestrator.archives.hosts, docs/non-python-hosts.md);
its final plant state must equal the project's Jacobi master to 1e-9 relative. ecos is a Jacobi
master: every slave steps from the values of the previous exchange.
"""
from __future__ import annotations

import json
import os

import pytest

from conftest import require_fmu
from orchestrator.archives import hosts, ssp
from orchestrator.experiment import scenario as scenarios
from orchestrator.master.fmi import CosimError
from orchestrator.master.system import agc_system

PLANT_STATE = ("x", "xdot", "p_L", "z")
SCALE = {"x": 1e-3, "xdot": 1e-3, "p_L": 1e6, "z": 1e-6}
#: every kind of value a host must take from the archive (see the module docstring)
SCENARIO = {"description": "down from 0.5 mm, then 150 kN at 1.2 s", "stop_time": 2.0,
            "step_size": 0.001, "start_values": {"plant": {"x_start": 5e-4}},
            "inputs": {"controller.x_ref": 5e-4, "plant.F_load": 0.0},
            "events": [{"time": 0.0, "variable": "controller.x_ref", "value": 1e-4},
                       {"time": 1.2, "variable": "plant.F_load", "value": 1.5e5}]}


def ecos_missing():
    if os.environ.get("CI") and hosts.ecos_library_problem():
        return None  # in CI ecos must be there: fail, do not skip
    return hosts.ecos_library_problem()


@pytest.fixture(scope="module")
def exported(fmu_dir, tmp_path_factory):
    """(archive, the scenario, the project's Jacobi master's final plant state)."""
    folder = tmp_path_factory.mktemp("ecos")
    path = folder / "scenario.json"
    path.write_text(json.dumps(SCENARIO))
    scenario = scenarios.load(path)
    system = agc_system(require_fmu(fmu_dir, "AgcPlant"),
                        require_fmu(fmu_dir, "AdaptiveBacksteppingController"),
                        plant_start={"F_c": 3000.0}, controller_start={"sample_delay": 1.0})
    archive = ssp.export_ssp(scenario.configured(system), folder / "loop.ssp",
                             stop_time=scenario.stop_time, step_size=scenario.step_size,
                             inputs=scenario.inputs, events=scenario.events)
    result = scenario.run(system, coupling="jacobi", progress=False,
                          record=[f"plant.{n}" for n in PLANT_STATE])
    ours = {n: float(result[f"plant.{n}"][-1]) for n in PLANT_STATE}
    return archive, scenario, ours


@pytest.mark.parametrize("parameter_set", [None, ssp.PARAMETER_SET])
def test_ecos_runs_the_exported_ssp_with_a_plain_init(exported, parameter_set):
    """A plain init (the FMUs carry their start values), and the same with the archive's
    one parameter set named (it holds the same values for every component)."""
    problem = ecos_missing()
    if problem:
        pytest.skip(problem)
    archive, scenario, ours = exported
    final = hosts.run_ecos(archive, scenario.stop_time, scenario.step_size,
                           [f"plant.{n}" for n in PLANT_STATE] + ["plant.F_c", "plant.F_load"],
                           parameter_set=parameter_set)
    assert final["time"] == pytest.approx(scenario.stop_time, abs=1e-9)
    assert final["plant.F_c"] == 3000.0 and final["plant.F_load"] == 1.5e5
    for n in PLANT_STATE:
        assert final[f"plant.{n}"] == pytest.approx(ours[n], rel=1e-9, abs=1e-9 * SCALE[n]), n
    assert abs(ours["x"] - 1e-4) < 60e-6   # the loop moved: down to 0.1 mm, pushed by the load


def test_the_launcher_refuses_an_environment_without_the_preload(exported, monkeypatch):
    """Regression: ecos without libpython preloaded segfaults (exit 139) with no
    message; the project's launcher says what is missing instead of starting it."""
    archive, scenario, _ = exported
    env = hosts.host_environment()
    env.pop("LD_PRELOAD")
    with pytest.raises(CosimError, match="LD_PRELOAD names no libpython.*exit 139"):
        hosts.run_ecos(archive, scenario.stop_time, scenario.step_size, ["plant.x"], env=env)


def test_a_crash_of_the_ecos_binary_becomes_a_clear_error(exported):
    """The ecos command-line binary itself, run without the preload: the crash is reported
    with its cause, not as a bare exit status."""
    problem = ecos_missing()
    if problem:
        pytest.skip(problem)
    archive, _, _ = exported
    env = hosts.host_environment()
    env.pop("LD_PRELOAD")
    with pytest.raises(CosimError, match=r"crashed \(SIGSEGV, exit 139\).*LD_PRELOAD"):
        hosts.run_host([hosts.ecos_binary(), "simulate", "--path", archive, "--stepSize",
                        "0.001", "--stopTime", "0.002", "--noCsv"], "ecos", env=env,
                       check_env=False, timeout=60)
