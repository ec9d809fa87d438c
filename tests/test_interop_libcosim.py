"""The FMUs in a third-party master: libcosim (Open Simulation Platform, via libcosimpy).

The loop is wired per INTERFACE.md (plant.x_m, xdot_m, p_L_m -> controller; controller.v -> plant.v)
and stepped by libcosim's fixed-step algorithm at 1 ms, which is a Jacobi scheme: every slave
steps from the values of the previous exchange. The same loop through the project's fmpy master
with ``coupling="jacobi"`` must give the same trajectory, and a loop read from the project's own
exported ``.ssp`` must give the same result as the one wired by hand. libcosim counts time in
nanoseconds; the slaves accept the rounded communication points.
"""
from __future__ import annotations

import pytest
from fmpy import read_model_description

from conftest import require_fmu

libcosim = pytest.importorskip("libcosimpy.CosimExecution")
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level  # noqa: E402
from libcosimpy.CosimObserver import CosimObserver  # noqa: E402
from libcosimpy.CosimSlave import CosimLocalSlave  # noqa: E402

CONTROLLERS = ("PidController", "BacksteppingController", "AdaptiveBacksteppingController")
X_REF = 0.5e-3
STOP, STEP = 3.0, 1e-3
NS = 1_000_000_000
WIRING = (("x_m", "x"), ("xdot_m", "xdot"), ("p_L_m", "p_L"))
PLANT_STATE = ("x", "xdot", "p_L", "z")
#: Why a controller does not reach the set-point within 1 um in a Jacobi master (measured).
NOT_SETTLED = {
    "BacksteppingController": "no integral action: it stops where its command falls into the "
                              "dead band (steady error of order 100 um, fmu_controller."
                              "backstepping); the same in any master",
}
#: Controller start values for a Jacobi master: none, every controller runs at its defaults
#: (the adaptive controller's serve any master: fmu_controller.adaptive, ``sample_delay``).
JACOBI_START: dict = {}

log_output_level(CosimLogLevel.ERROR)


def refs(path):
    return {v.name: v.valueReference for v in read_model_description(str(path)).modelVariables}


class Loop:
    """One libcosim execution holding any number of plant + controller loops."""

    def __init__(self):
        self.execution = libcosim.CosimExecution.from_step_size(int(round(STEP * NS)))
        self.observer = CosimObserver.create_last_value()
        self.execution.add_observer(self.observer)
        self._slaves = []  # libcosimpy frees a slave when its Python object goes

    def add(self, name, path, start=None):
        slave = CosimLocalSlave(str(path), name)
        self._slaves.append(slave)
        index = self.execution.add_local_slave(slave)
        assert index >= 0, f"libcosim refused {path}"
        vr = refs(path)
        for variable, value in (start or {}).items():
            assert self.execution.real_initial_value(index, vr[variable], float(value))
        return index, vr

    def add_loop(self, suffix, plant, controller, plant_start=None, controller_start=None):
        p, pv = self.add(f"plant{suffix}", plant, plant_start)
        c, cv = self.add(f"controller{suffix}", controller,
                         {"x_ref": X_REF, **(controller_start or {})})
        for source, target in WIRING:
            self.execution.connect_real_variables(p, pv[source], c, cv[target])
        self.execution.connect_real_variables(c, cv["v"], p, pv["v"])
        return (p, pv), (c, cv)

    def run(self, stop=STOP):
        assert self.execution.simulate_until(int(round(stop * NS))), self.execution.status()
        assert self.execution.status().current_time == int(round(stop * NS))

    def values(self, slave, names):
        index, vr = slave
        return dict(zip(names, self.observer.last_real_values(index, [vr[n] for n in names])))


def fmpy_jacobi(plant, controller, controller_start=None):
    """The same loop through the project's own master, Jacobi coupling: final plant state."""
    from orchestrator.master.system import agc_system

    system = agc_system(plant, controller, controller_start=controller_start)
    result = system.run(STOP, STEP, inputs={"controller.x_ref": X_REF}, coupling="jacobi",
                        record=[f"plant.{n}" for n in PLANT_STATE], progress=False)
    return {n: float(result[f"plant.{n}"][-1]) for n in PLANT_STATE}


@pytest.fixture(scope="module", params=CONTROLLERS)
def libcosim_run(request, fmu_dir):
    """(controller name, paths, final plant state of the libcosim loop)."""
    plant = require_fmu(fmu_dir, "AgcPlant")
    controller = require_fmu(fmu_dir, request.param)
    start = JACOBI_START.get(request.param, {})
    loop = Loop()
    plant_slave, _ = loop.add_loop("", plant, controller, controller_start=start)
    loop.run()
    return request.param, plant, controller, loop.values(plant_slave, PLANT_STATE)


def test_libcosim_matches_the_project_master(libcosim_run):
    name, plant, controller, final = libcosim_run
    ours = fmpy_jacobi(plant, controller, JACOBI_START.get(name))
    for variable in PLANT_STATE:
        scale = {"x": 1e-3, "xdot": 1e-3, "p_L": 1e6, "z": 1e-6}[variable]
        assert final[variable] == pytest.approx(ours[variable], rel=1e-9, abs=1e-9 * scale), \
            f"{name}: libcosim and the fmpy master differ in plant.{variable}"


def test_libcosim_loop_reaches_the_set_point(libcosim_run):
    name, _, _, final = libcosim_run
    if name in NOT_SETTLED:
        pytest.xfail(NOT_SETTLED[name])
    assert abs(final["x"] - X_REF) < 1e-6, f"{name}: x(3 s) = {final['x']!r} m"
    assert abs(final["xdot"]) < 1e-5


def test_libcosim_loop_from_the_exported_ssp(libcosim_run, tmp_path):
    ssp = pytest.importorskip("orchestrator.archives.ssp", reason="agc-cosim export-ssp not written yet")
    from orchestrator.master.system import agc_system

    name, plant, controller, final = libcosim_run
    system = agc_system(plant, controller, controller_start=JACOBI_START.get(name))
    path = ssp.export_ssp(system, tmp_path / f"{name}.ssp",
                          stop_time=STOP, step_size=STEP, inputs={"controller.x_ref": X_REF})
    execution = libcosim.CosimExecution.from_ssp_file(str(path))
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    index = {info.name.decode(): info.index for info in execution.slave_infos()}
    assert sorted(index) == ["controller", "plant"]
    assert execution.simulate_until(int(round(STOP * NS)))
    vr = refs(plant)
    from_ssp = observer.last_real_values(index["plant"], [vr[n] for n in PLANT_STATE])
    # same FMUs, wiring, start values and step: the same arithmetic, bit for bit
    assert dict(zip(PLANT_STATE, from_ssp)) == final


def test_two_loops_in_one_execution_are_independent(fmu_dir):
    """Two plants and two controllers with different parameters in one libcosim execution
    (instances of the same FMUs): each loop ends exactly where it ends alone."""
    plant = require_fmu(fmu_dir, "AgcPlant")
    controller = require_fmu(fmu_dir, "PidController")
    setups = ({"plant_start": {"m_c": 2000.0}, "controller_start": {"ref_omega": 10.0}},
              {"plant_start": {"m_c": 3000.0, "F_c": 3000.0},
               "controller_start": {"ref_omega": 20.0, "x_ref": 0.3e-3}})
    alone = []
    for setup in setups:
        loop = Loop()
        p, _ = loop.add_loop("", plant, controller, **setup)
        loop.run(1.0)
        alone.append(loop.values(p, PLANT_STATE))
    together = Loop()
    slaves = [together.add_loop(f"_{k}", plant, controller, **s)[0]
              for k, s in enumerate(setups)]
    together.run(1.0)
    assert alone[0] != alone[1]  # the loops really differ
    for slave, expected in zip(slaves, alone):
        assert together.values(slave, PLANT_STATE) == expected


def test_libcosim_runs_the_exported_scenario(fmu_dir, tmp_path):
    """Regression: export-ssp dropped a scenario's events, so the loop in the .ssp
    never left x = 0. The OSP scenario file written next to the archive (events at t = 0 and
    during the run, ``end`` at the stop time) makes libcosim run the project's Jacobi loop."""
    from libcosimpy.CosimManipulator import CosimManipulator

    from orchestrator.experiment import scenario as scenarios
    from orchestrator.archives import ssp

    scenario = scenarios.load("load-step")
    system = agc_system_for(fmu_dir)
    path = ssp.export_ssp(scenario.configured(system), tmp_path / "loop.ssp",
                          stop_time=scenario.stop_time, step_size=scenario.step_size,
                          inputs=scenario.inputs, events=scenario.events)
    execution = libcosim.CosimExecution.from_ssp_file(str(path))
    manager = CosimManipulator.create_scenario_manager()
    assert execution.add_manipulator(manager)
    assert execution.load_scenario(manager, str(ssp.scenario_path(path)))
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    index = {info.name.decode(): info.index for info in execution.slave_infos()}
    assert execution.simulate_until(int(round(scenario.stop_time * NS)))
    vr = refs(system.components["plant"].path)
    final = dict(zip(PLANT_STATE, observer.last_real_values(index["plant"],
                                                            [vr[n] for n in PLANT_STATE])))
    ours = scenario.run(system, coupling="jacobi", progress=False)
    for n in PLANT_STATE:
        scale = {"x": 1e-3, "xdot": 1e-3, "p_L": 1e6, "z": 1e-6}[n]
        assert final[n] == pytest.approx(float(ours[f"plant.{n}"][-1]), rel=1e-9,
                                         abs=1e-9 * scale), n
    assert abs(final["x"] - 5e-4) < 5e-6   # it did leave x = 0 and carries the load


def agc_system_for(fmu_dir):
    from orchestrator.master.system import agc_system

    return agc_system(require_fmu(fmu_dir, "AgcPlant"),
                      require_fmu(fmu_dir, "AdaptiveBacksteppingController"),
                      controller_start={"sample_delay": 1.0})


def test_realistic_loop_from_the_exported_ssp_meets_the_targets(fmu_dir, tmp_path):
    """The adaptive loop exported with the realistic sensor set, loaded by libcosim from the
    .ssp with a plain initialisation (nothing set by hand): it ends where the project's Jacobi
    master ends (to rounding: libcosim's nanosecond clock gives step sizes a rounding off
    1 ms, which the exact discretisations see), and that run meets the control step targets."""
    import numpy as np

    from fmu_plant import sensors
    from orchestrator.experiment import metrics
    from orchestrator.archives import ssp
    from orchestrator.master.system import agc_system

    plant = require_fmu(fmu_dir, "AgcPlant")
    controller = require_fmu(fmu_dir, "AdaptiveBacksteppingController")
    system = agc_system(plant, controller, plant_start=sensors.SENSOR_SETS["realistic"])
    path = ssp.export_ssp(system, tmp_path / "realistic.ssp", stop_time=STOP, step_size=STEP,
                          inputs={"controller.x_ref": X_REF})
    execution = libcosim.CosimExecution.from_ssp_file(str(path))
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    index = {info.name.decode(): info.index for info in execution.slave_infos()}
    assert execution.simulate_until(int(round(STOP * NS)))
    vr = refs(plant)
    final = dict(zip(PLANT_STATE, observer.last_real_values(index["plant"],
                                                              [vr[n] for n in PLANT_STATE])))
    result = system.run(STOP, STEP, inputs={"controller.x_ref": X_REF}, coupling="jacobi",
                        record=[f"plant.{n}" for n in PLANT_STATE] + ["controller.x_d",
                                                                      "controller.v"],
                        progress=False)
    for n in PLANT_STATE:
        scale = {"x": 1e-3, "xdot": 1e-3, "p_L": 1e6, "z": 1e-6}[n]
        assert final[n] == pytest.approx(float(result[f"plant.{n}"][-1]), rel=1e-9,
                                         abs=1e-9 * scale), n
    m = metrics.from_result(result)
    assert m["peak_abs_e_m"] <= 2e-6 and m["settle_time_s"] <= 1.0
    assert np.std(np.asarray(result["controller.v"])[-1000:]) <= 10e-3
