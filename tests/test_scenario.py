"""orchestrator.experiment.scenario: scenarios are data files, checked with one line a mistake."""
import json
import math
import os

import numpy as np
import pytest

from conftest import require_fmu
from orchestrator.experiment import scenario
from orchestrator.master.fmi import CosimError
from orchestrator.master.system import agc_system


def test_the_required_scenarios_exist():
    assert {"step-up", "step-down", "load-step"} <= set(scenario.scenario_names())
    up, down, load = (scenario.load(n) for n in ("step-up", "step-down", "load-step"))
    assert (up.stop_time, up.inputs["controller.x_ref"]) == (3.0, 0.0)
    assert [(e.time, e.variable, e.value) for e in up.events] == [(0.0, "controller.x_ref", 5e-4)]
    assert down.start_values == {"plant": {"x_start": 5e-4}}
    assert down.inputs["controller.x_ref"] == 5e-4 and down.events[0].value == 0.0
    assert load.stop_time == 5.0
    assert (2.5, "plant.F_load", 2e5) in [(e.time, e.variable, e.value) for e in load.events]
    for s in scenario.all_scenarios():
        assert s.description and "\n" not in s.description
        assert s.step_size == 1e-3


def test_value_at_follows_the_events():
    load = scenario.load("load-step")
    t = np.array([0.0, 1.0, 2.499, 2.5, 4.0])
    np.testing.assert_array_equal(load.value_at("plant.F_load", t), [0, 0, 0, 2e5, 2e5])
    assert load.event_times("plant.F_load") == [2.5]


def test_unknown_scenario_lists_close_names():
    with pytest.raises(CosimError, match="did you mean step-up"):
        scenario.load("step-upp")


def test_a_scenario_file_by_path(tmp_path):
    path = tmp_path / "ramp.json"
    path.write_text(json.dumps({"description": "d", "stop_time": 1.0,
                                "events": [{"time": 0.5, "variable": "plant.F_load",
                                            "value": 1.0}]}))
    s = scenario.load(path)
    assert s.name == "ramp" and s.step_size == 1e-3 and s.events[0].time == 0.5


@pytest.mark.parametrize("data, message", [
    ({"stop_time": 1.0, "stoptime": 2.0}, "unknown key 'stoptime' .did you mean stop_time"),
    ({"description": "no stop time"}, "stop_time missing"),
    ({"stop_time": 1.0, "events": [{"time": "soon", "variable": "a.b", "value": 1}]},
     "events.0..time must be a number, not a string"),
    ({"stop_time": 1.0, "inputs": {"x_ref": 0.0}}, "INSTANCE.VARIABLE"),
])
def test_malformed_scenarios(data, message):
    with pytest.raises(CosimError, match=message):
        scenario.Scenario.from_dict("bad", data)


def test_step_down_starts_at_rest_on_the_initial_values(fmu_dir, p_controller_fmu):
    system = agc_system(require_fmu(fmu_dir, "AgcPlant"), p_controller_fmu)
    r = scenario.load("step-down").run(system, stop_time=0.01)
    assert r.meta["scenario"] == "step-down"
    assert r["plant.x"][0] == 5e-4 and r["plant.xdot"][0] == 0.0
    assert r["controller.x_d"][0] == 5e-4    # x_ref(0-) applied before initialisation
    assert r["controller.x_d"][1] == 0.0     # x_ref(0+) over the first step
    assert r["controller.v"][1] < 0.0        # so the piston is driven down at once


def test_system_start_values_win_over_the_scenario(fmu_dir, p_controller_fmu):
    system = agc_system(require_fmu(fmu_dir, "AgcPlant"), p_controller_fmu,
                        plant_start={"x_start": 1e-4})
    r = scenario.load("step-down").run(system, stop_time=0.01, step_size=5e-3)
    assert r["plant.x"][0] == 1e-4 and len(r) == 3


def test_a_run_leaves_the_system_as_it_was(fmu_dir, p_controller_fmu):
    """Regression: step-down stored x_start = 0.5 mm on the system, so step-up on
    the same system started at 0.5 mm."""
    system = agc_system(require_fmu(fmu_dir, "AgcPlant"), p_controller_fmu)
    before = {n: dict(c.start_values) for n, c in system.components.items()}
    scenario.load("step-down").run(system, stop_time=0.01)
    assert {n: c.start_values for n, c in system.components.items()} == before
    up = scenario.load("step-up").run(system, stop_time=0.01)
    assert up["plant.x"][0] == 0.0


# ---- property-based: the loader either gives a valid scenario or one CosimError ----------
from hypothesis import HealthCheck, given, settings, strategies as st  # noqa: E402

JSON_LEAVES = st.none() | st.booleans() | st.integers(-10, 10) | st.floats(allow_nan=True) \
    | st.text(max_size=8)
JSON = st.recursive(JSON_LEAVES, lambda inner: st.lists(inner, max_size=3)
                    | st.dictionaries(st.text(max_size=8), inner, max_size=3), max_leaves=8)
NAMES = st.sampled_from(["controller.x_ref", "plant.F_load", "plant.v", "x_ref", "a.b.c", ""])
NUMBERS = st.floats(allow_nan=True, allow_infinity=True) | st.integers(-5, 5) | st.text(max_size=3)
EVENT = st.fixed_dictionaries({"time": NUMBERS, "variable": NAMES, "value": NUMBERS})
SCENARIO = st.fixed_dictionaries(
    {"stop_time": NUMBERS},
    optional={"step_size": NUMBERS, "description": st.text(max_size=10),
              "events": st.lists(EVENT, max_size=4) | JSON,
              "inputs": st.dictionaries(NAMES, NUMBERS, max_size=2) | JSON,
              "start_values": st.dictionaries(st.sampled_from(["plant", "controller"]),
                                              st.dictionaries(st.text(max_size=5), NUMBERS,
                                                              max_size=2) | JSON, max_size=2)})


def check_loaded(data):
    try:
        s = scenario.Scenario.from_dict("drawn", data)
    except CosimError as error:
        lines = str(error).splitlines()   # one line per mistake, each saying where
        assert lines and all(line.startswith("scenario drawn: ") for line in lines), lines
        assert len(set(lines)) == len(lines), lines
        return
    # what is accepted is runnable: positive step dividing the run, events inside it, finite
    n = round(s.stop_time / s.step_size)
    assert s.step_size > 0 and abs(n * s.step_size - s.stop_time) <= 1e-6 * s.step_size
    assert all(0.0 <= e.time <= s.stop_time and math.isfinite(e.value) for e in s.events)
    assert [e.time for e in s.events] == sorted(e.time for e in s.events)
    assert all(math.isfinite(v) for v in s.inputs.values())
    assert all(math.isfinite(v) for values in s.start_values.values() for v in values.values())


@settings(derandomize=bool(os.environ.get("CI")), max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(SCENARIO)
def test_drawn_scenarios_load_or_fail_in_one_line(data):
    check_loaded(data)


@settings(derandomize=bool(os.environ.get("CI")), max_examples=100, deadline=None)
@given(JSON)
def test_any_json_loads_or_fails_in_one_line(data):
    check_loaded(data)


def test_sensors_and_sines_keys():
    sine = scenario.load("sine")
    assert sine.sines == {"controller.x_ref": (2e-4, 2.0)} and sine.sensors is None
    t = np.array([0.0, 0.125, 0.25, 0.375])
    np.testing.assert_allclose(sine.value_at("controller.x_ref", t), [0.0, 2e-4, 0.0, -2e-4],
                               atol=1e-18)
    assert scenario.load("steps-60s").sensors == "realistic"
    with pytest.raises(CosimError, match="sensors = 'perfect' is not one of ideal, realistic"):
        scenario.Scenario.from_dict("bad", {"stop_time": 1.0, "sensors": "perfect"})


def test_a_sine_drives_its_input_before_every_step(fmu_dir, p_controller_fmu):
    system = agc_system(require_fmu(fmu_dir, "AgcPlant"), p_controller_fmu)
    r = scenario.load("sine").run(system, stop_time=0.2)
    # the stand-in's x_d is the x_ref held over the step: the sine at the step's start
    t = np.asarray(r.time)
    np.testing.assert_allclose(np.asarray(r["controller.x_d"])[1:],
                               2e-4 * np.sin(2 * np.pi * 2.0 * t[:-1]), rtol=0, atol=1e-15)
