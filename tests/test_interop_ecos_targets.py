"""The control step targets for the adaptive controller at its defaults in ecos (Vico ecos,
via ecospy): a Jacobi master, nothing set for its coupling.

ecos applies a parameter set of an SSP only when one is named at ``init``; the exported ``.ssp``
therefore carries each FMU's start values in its own copy of the FMU (orchestrator.archives.ssp), so a
plain ``init`` runs the exported experiment: the realistic sensors and the set-point. A
structure built by hand with one named parameter set for both instances is the other way in.
Both runs follow the project's Jacobi master.
"""
from __future__ import annotations

import numpy as np
import pytest

from conftest import require_fmu

ecospy = pytest.importorskip("ecospy")

from fmu_plant import sensors  # noqa: E402
from orchestrator.experiment import metrics  # noqa: E402
from orchestrator.archives import ssp
from orchestrator.master.system import agc_system  # noqa: E402

STOP, STEP, X_REF = 3.0, 1e-3, 0.5e-3
RECORD = ("plant::x", "controller::x_d", "controller::v")


def stepped(simulation):
    """Run ``STOP`` s; the recorded time series {name: array} (rows from t = STEP on)."""
    rows = []
    for _ in range(round(STOP / STEP)):
        simulation.step()
        rows.append([simulation.get_real(name) for name in RECORD])
    simulation.terminate()
    simulation.free()
    return dict(zip(RECORD, np.array(rows).T))


def fmpy_jacobi(system):
    result = system.run(STOP, STEP, inputs={"controller.x_ref": X_REF}, coupling="jacobi",
                        record=["plant.x", "controller.x_d", "controller.v"], progress=False)
    return np.asarray(result["plant.x"])[1:]


def check_targets(run):
    t = STEP * np.arange(1, len(run["plant::x"]) + 1)
    m = metrics.closed_loop(t, run["plant::x"], run["controller::x_d"], run["controller::v"])
    assert m["peak_abs_e_m"] <= 2e-6 and m["settle_time_s"] <= 1.0, m
    assert np.std(run["controller::v"][-1000:]) <= 10e-3
    assert abs(run["plant::x"][-1] - X_REF) < 1e-6


def test_ecos_from_the_exported_ssp_with_a_plain_init(fmu_dir, tmp_path):
    plant = require_fmu(fmu_dir, "AgcPlant")
    controller = require_fmu(fmu_dir, "AdaptiveBacksteppingController")
    system = agc_system(plant, controller, plant_start=sensors.SENSOR_SETS["realistic"])
    path = ssp.export_ssp(system, tmp_path / "loop.ssp", stop_time=STOP, step_size=STEP,
                          inputs={"controller.x_ref": X_REF})
    simulation = ecospy.EcosSimulation(step_size=STEP, ssp_path=str(path))
    simulation.init()   # plain: no parameter set named
    run = stepped(simulation)
    check_targets(run)
    assert np.allclose(run["plant::x"], fmpy_jacobi(system), rtol=0.0, atol=1e-12)


def test_ecos_with_realistic_sensors(fmu_dir):
    plant = require_fmu(fmu_dir, "AgcPlant")
    controller = require_fmu(fmu_dir, "AdaptiveBacksteppingController")
    structure = ecospy.EcosSimulationStructure()
    structure.add_model("plant", str(plant))
    structure.add_model("controller", str(controller))
    for source, target in (("x_m", "x"), ("xdot_m", "xdot"), ("p_L_m", "p_L")):
        structure.make_real_connection(f"plant::{source}", f"controller::{target}")
    structure.make_real_connection("controller::v", "plant::v")
    values = {f"plant::{k}": float(v) for k, v in sensors.SENSOR_SETS["realistic"].items()}
    structure.add_parameter_set("realistic", dict(values, **{"controller::x_ref": X_REF}))
    simulation = ecospy.EcosSimulation(step_size=STEP, structure=structure)
    simulation.init(parameter_set="realistic")
    run = stepped(simulation)
    check_targets(run)
    system = agc_system(plant, controller, plant_start=sensors.SENSOR_SETS["realistic"])
    assert np.allclose(run["plant::x"], fmpy_jacobi(system), rtol=0.0, atol=1e-12)
