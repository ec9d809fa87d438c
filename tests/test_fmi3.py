"""The FMI 3.0 FMUs (``fmu_common/fmi3.py`` over pythonfmu3) against their FMI 2.0 twins.

Every FMU of ``orchestrator.build.FMUS`` is tested, so one added later is covered without a
line here: it must build as FMI 3.0, validate with no problem, declare the same variables (name,
causality, variability, unit, start, min/max, value reference), compute the same outputs bit for
bit from the same inputs, refuse the same bad input with Discard (never Error or Fatal),
restore its state bit for bit from the serialised bytes, and run in fmpy's own ``simulate``.
Both versions are driven through the master's ``orchestrator.master.fmi.Fmu``.
"""
from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from conftest import require_fmu, require_fmu3
from orchestrator import build
from orchestrator.master.fmi import Fmu

NAMES = tuple(build.FMUS)
STEP = 1e-3


def both(fmu_dir, fmu3_dir, name):
    """The FMI 2.0 and FMI 3.0 ``name``.fmu."""
    return require_fmu(fmu_dir, name), require_fmu3(fmu3_dir, name)


def started(path, name):
    fmu = Fmu(path, name)
    fmu.setup(0.0, 1.0)
    fmu.exit_initialization()
    return fmu


class Driver:
    """One started instance stepped through the master's raw calls: statuses, never raises."""

    def __init__(self, path, name):
        self.fmu = started(path, name)
        self.set_real, self.do_step, self.get_real = self.fmu.fast_calls()
        self.t = 0.0
        self.outputs = self.fmu.names("output")

    def step(self, h=STEP, t=None):
        status = self.do_step(self.fmu.component, self.t if t is None else t, h, 1)
        if status == 0:
            self.t += h
        return status

    def values(self):
        return [self.fmu.get(n) for n in self.outputs]

    def close(self):
        self.fmu.close()


@pytest.fixture
def pair(fmu_dir, fmu3_dir):
    """``open_(name)``: (FMI 2 driver, FMI 3 driver) of ``name``, closed after the test."""
    drivers = []

    def open_(name):
        p2, p3 = both(fmu_dir, fmu3_dir, name)
        d2, d3 = Driver(p2, f"{name}_fmi2"), Driver(p3, f"{name}_fmi3")
        drivers.extend((d2, d3))
        return d2, d3
    yield open_
    for d in drivers:
        d.close()


def bits(values):
    return [np.float64(v).tobytes() for v in values]


def variable_table(path):
    md = read_model_description(str(path))
    return {v.name: (v.valueReference, v.causality, v.variability, v.unit,
                     None if v.start is None else float(v.start),
                     None if v.min is None else float(v.min),
                     None if v.max is None else float(v.max), v.description)
            for v in md.modelVariables if v.causality != "independent"}, md


@pytest.mark.parametrize("name", NAMES)
def test_fmi3_fmu_validates_with_no_problem(fmu3_dir, name):
    path = require_fmu3(fmu3_dir, name)
    assert validate_fmu(str(path)) == []
    md = read_model_description(str(path))
    assert md.fmiVersion == "3.0" and md.coSimulation.canGetAndSetFMUstate
    assert md.coSimulation.canSerializeFMUstate
    assert md.coSimulation.modelIdentifier == name
    assert all(v.unit for v in md.modelVariables if v.type == "Float64")
    assert all(u.dependencies == [] for u in md.outputs)  # no direct feedthrough


@pytest.mark.parametrize("name", NAMES)
def test_same_variables_and_value_references_as_fmi2(fmu_dir, fmu3_dir, name):
    p2, p3 = both(fmu_dir, fmu3_dir, name)
    table2, md2 = variable_table(p2)
    table3, md3 = variable_table(p3)
    assert table3 == table2
    assert [v.name for v in md3.modelVariables if v.causality == "independent"] == ["time"]
    assert (md3.description, md3.author) == (md2.description, md2.author)
    experiment = lambda md: (md.defaultExperiment.startTime, md.defaultExperiment.stopTime,
                             md.defaultExperiment.stepSize)
    assert experiment(md3) == experiment(md2)


def drive(driver, inputs, k):
    """Set every input to a small value that changes with the step ``k``."""
    for j, name in enumerate(inputs):
        driver.fmu.set(name, 1e-3 * (j + 1) * math.sin(0.05 * k + j))


@pytest.mark.parametrize("name", NAMES)
def test_same_outputs_bit_for_bit(pair, name):
    d2, d3 = pair(name)
    inputs = d2.fmu.names("input")
    assert bits(d3.values()) == bits(d2.values())
    for k in range(40):
        for d in (d2, d3):
            drive(d, inputs, k)
        assert (d2.step(), d3.step()) == (0, 0)
        assert bits(d3.values()) == bits(d2.values()), f"step {k}"


def bad_calls(driver, name):
    """The bad-input matrix on one started instance: (case, status of the doStep after it)."""
    inputs, outputs = driver.fmu.names("input"), driver.outputs
    parameters = driver.fmu.names("parameter")
    results = []
    for value in (math.nan, math.inf, -math.inf, 1e300):
        for port in inputs:
            driver.fmu.set(port, value)
            results.append((f"{port}={value}", driver.step()))
            results.append((f"{port}={value} then", driver.step()))
    if outputs:
        driver.fmu.set(outputs[0], 0.25)
        results.append(("set output", driver.step()))
    if parameters:
        driver.fmu.set(parameters[0], 1.0)
        results.append(("set parameter after init", driver.step()))
    for h in (0.0, -STEP, math.nan, math.inf):
        results.append((f"step size {h}", driver.step(h)))
    results.append(("wrong time", driver.step(t=driver.t + 0.5)))
    return results


@pytest.mark.parametrize("name", NAMES)
def test_bad_input_is_refused_alike_with_discard(pair, name):
    d2, d3 = pair(name)
    before = bits(d2.values())
    r2, r3 = bad_calls(d2, name), bad_calls(d3, name)
    assert r3 == r2
    statuses = {status for _, status in r3}
    assert statuses <= {0, 2} and 2 in statuses  # Discard, never Error or Fatal
    refused_inputs = [case for case, status in r3 if "=" in case and not case.endswith("then")]
    assert all(dict(r3)[case] == 2 for case in refused_inputs)
    assert all(dict(r3)[case] == 0 for case, _ in r3 if case.endswith("then"))
    assert bits(d3.values()) == bits(d2.values())
    if not d2.fmu.names("input"):
        assert bits(d3.values()) == before
    errors3 = [m for m in d3.fmu.recent_log if m.startswith("[Error]")]
    assert len(errors3) == len([m for m in d2.fmu.recent_log if m.startswith("[Error]")])
    assert "fmi3SetFloat64 on output" in " ".join(errors3)
    assert not any("fmi2" in m for m in errors3)


@pytest.mark.parametrize("name", NAMES)
def test_impossible_parameter_refuses_every_step(fmu3_dir, name):
    fmu = Fmu(require_fmu3(fmu3_dir, name), f"{name}_bad")
    try:
        parameter = fmu.names("parameter")[0]
        fmu.set(parameter, math.nan)
        fmu.setup(0.0, 1.0)
        fmu.exit_initialization()
        _, do_step, _ = fmu.fast_calls()
        assert [do_step(fmu.component, 0.0, STEP, 1) for _ in range(2)] == [2, 2]
        assert any(f"{parameter} = nan" in m for m in fmu.recent_log)
    finally:
        fmu.close()


@pytest.mark.parametrize("name", NAMES)
def test_serialised_state_restores_the_run_bit_for_bit(fmu3_dir, name):
    driver = Driver(require_fmu3(fmu3_dir, name), f"{name}_state")
    slave = driver.fmu._slave
    try:
        inputs = driver.fmu.names("input")
        every = [v.valueReference for v in driver.fmu.description.modelVariables
                 if v.type == "Float64"]

        def run(k0):
            for k in range(k0, k0 + 20):
                drive(driver, inputs, k)
                assert driver.step() == 0
            return bits(slave.getFloat64(every))

        run(0)
        state = slave.getFMUState()
        saved = slave.serializeFMUState(state)
        slave.freeFMUState(state)
        t = driver.t
        first = run(20)
        restored = slave.deserializeFMUState(saved)
        slave.setFMUState(restored)
        slave.freeFMUState(restored)
        driver.t = t
        assert run(20) == first
        content = json.loads(bytes(saved))  # every variable, the time and the mode
        names = {v.name for v in driver.fmu.description.modelVariables} - {"time"}
        assert names <= set(content) and content["_mode"] == "step"
        assert content["_time"] == pytest.approx(t)
    finally:
        driver.close()


def test_fmpy_simulate_runs_the_fmi3_plant_with_an_input_file(fmu_dir, fmu3_dir, tmp_path):
    """``fmpy simulate`` (its own CLI, its own process) on each version with the same input
    CSV: the FMI 3 plant gives the FMI 2 plant's result to the last bit."""
    times = np.arange(0.0, 0.2 + STEP / 2, STEP)
    signal = np.where(times < 0.05, 0.0, 1.5)  # a voltage step past the dead zone at 50 ms
    inputs = tmp_path / "v.csv"
    np.savetxt(inputs, np.column_stack([times, signal]), delimiter=",", header='"time","v"',
               comments="")
    results = {}
    for label, path in zip(("fmi2", "fmi3"), both(fmu_dir, fmu3_dir, "AgcPlant")):
        out = tmp_path / f"{label}.csv"
        proc = subprocess.run(
            [str(Path(sys.executable).parent / "fmpy"), "simulate", str(path), "--input-file",
             str(inputs), "--stop-time", "0.2", "--step-size", "0.001", "--output-interval",
             "0.001", "--output-variables", "x", "xdot", "u", "--output-file", str(out)],
            capture_output=True, text=True, timeout=120)
        assert proc.returncode == 0, proc.stderr[-2000:]
        results[label] = np.genfromtxt(out, delimiter=",", names=True)
    assert results["fmi3"]["x"][-1] > 0.0 and results["fmi3"]["u"].max() > 0.0
    for column in ("time", "x", "xdot", "u"):
        assert np.array_equal(results["fmi3"][column], results["fmi2"][column]), column
