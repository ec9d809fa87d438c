"""The records of the models' variables (``reference_model.LawVariables``,
``physics.PlantVariables``, ``sensors.MeasuredPlant``): the FMUs' slaves derive from them, so
that with the compiled core the law and the plant read and write their variables as C fields.

In this process (the source tree, pure Python) a record and a plain namespace give the same
samples and steps bit for bit. In fresh processes (``record_child.py``) the built FMUs' slave
classes: compiled, every variable of the records is a C field and none is in the instance dict;
the models' own check, the core's check (which then snapshots and restores record fields), the
full-state law, an FMU state and the InitialUnknowns probe give the pure-Python FMUs' values to
the last bit.
"""
from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import pytest
from conftest import require_fmu

from fmu_common.variables import defaults
from fmu_controller import adaptive, reference_model
from fmu_controller.controller_slave import AdaptiveSlave
from fmu_plant import physics, sensors
from fmu_plant.plant_slave import PlantSlave
from orchestrator.build import compile_core

CHILD = Path(__file__).resolve().parent / "record_child.py"
COMPILER = compile_core.compiler_problem()
DT = 1e-3


def law_containers():
    values = {spec.name: spec.start for spec in adaptive.STATES + adaptive.OUTPUTS
              + adaptive.EXTRA_INPUTS}
    values.update(v=0.0, x_d=0.0, e=0.0, F_load=2e5, k_load=1e8)  # the extra inputs, read
    record = type("Container", (adaptive.RECORD,), {})()
    for name, value in values.items():
        setattr(record, name, value)
    return record, SimpleNamespace(**values)


def test_the_law_on_its_record_gives_the_samples_of_a_namespace():
    p = reference_model.Parameters(dict(defaults(adaptive.PARAMETERS), learn_window=5.0))
    containers = law_containers()
    for s in containers:
        adaptive.reset(s, p, 0.0, 0.0, 0.0, 0.0)
    x = p_L = 0.0
    for k in range(600):   # the dead-band learning updates its estimates in this run
        x += 2e-7 * math.sin(k / 7.0)
        p_L = 1e5 * math.cos(k / 11.0)
        results = [adaptive.update(s, p, 5e-4, x, 0.0, p_L, DT) for s in containers]
        assert results == [None, None]
        record, plain = containers
        assert [getattr(record, n) for n in reference_model.VARIABLES] == \
               [getattr(plain, n) for n in reference_model.VARIABLES], k
    assert record.theta1_hat != p["m_r"]   # the learning moved: the update path was compared


def test_the_plant_on_its_record_gives_the_steps_of_a_namespace():
    values = dict(physics.DEFAULTS, **defaults(sensors.PARAMETERS))
    P, S = physics.Plant(values), sensors.Sensors(values)
    names = {spec.name: spec.start for spec in sensors.STATES + sensors.OUTPUTS}
    names.update(dict.fromkeys(physics.OUTPUT_NAMES, 0.0), v=0.0, F_load=1e5, k_load=1e8,
                 x_load=1e-4)   # every input read
    record = type("Container", (sensors.RECORD,), {})()
    for name, value in names.items():
        setattr(record, name, value)
    plain = SimpleNamespace(**names)
    for s in (record, plain):   # what the plant FMU's step reads besides its variables
        s.params, s._sensors = P, S
    for k in range(300):
        for s in (record, plain):
            s.v = 2.0 * math.sin(k / 20.0)
            assert sensors.measured_step(s, k * DT, DT) is None
        assert [getattr(record, n) for n in names] == [getattr(plain, n) for n in names], k


def test_the_slaves_are_their_models_records():
    assert issubclass(AdaptiveSlave, reference_model.LawVariables)
    assert issubclass(PlantSlave, sensors.MeasuredPlant)
    assert issubclass(sensors.MeasuredPlant, physics.PlantVariables)
    # no constructor of their own: FMI 3's adapter comes after them in the slave's classes,
    # and the slave's keyword arguments must reach it (fmu_common.core.model_of)
    for record in (reference_model.LawVariables, sensors.MeasuredPlant, physics.PlantVariables):
        assert "__init__" not in vars(record) and "__cinit__" not in vars(record), record


def run_child(fmu_dir: Path) -> dict:
    proc = subprocess.run([sys.executable, str(CHILD), str(fmu_dir)], capture_output=True,
                          text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def children(fmu_dir, pure_fmu_dir):
    for name in ("AgcPlant", "AdaptiveBacksteppingController"):
        require_fmu(fmu_dir, name)
    return run_child(fmu_dir), run_child(pure_fmu_dir)


@pytest.mark.skipif(bool(COMPILER), reason=f"no compiled core here: {COMPILER}")
def test_compiled_slaves_hold_their_models_variables_as_c_fields(children):
    compiled, pure = children
    law = set(reference_model.VARIABLES) | {"F_load", "k_load"}   # and its extra inputs
    plant = (set(physics.OUTPUT_NAMES) | set(physics.INPUT_NAMES)
             | {s.name for s in sensors.STATES + sensors.OUTPUTS})
    assert set(compiled["record"]["AdaptiveBacksteppingController"]) == law
    assert set(compiled["record"]["AgcPlant"]) == plant
    assert compiled["in_dict"] == {"AgcPlant": [], "AdaptiveBacksteppingController": []}
    assert pure["record"] == {"AgcPlant": [], "AdaptiveBacksteppingController": []}


@pytest.mark.skipif(bool(COMPILER), reason=f"no compiled core here: {COMPILER}")
def test_compiled_records_give_the_pure_fmus_values_bit_for_bit(children):
    compiled, pure = children
    for run in ("own", "core", "full"):
        assert compiled[run] == pure[run], run
    assert compiled["own"] == compiled["core"]   # the models' own check and the core's
    for result in children:
        assert result["state_moved"] and result["state_restored"] and result["probe_kept"]
