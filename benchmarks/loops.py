"""The loops the benchmarks time, shared by ``bench_loop.py``, ``bench_layers.py`` and
``bench_core.py`` (one module, so that no benchmark imports another).

(a) :class:`FmpyLoop`, the project's fmpy master on the built FMUs; (b) :func:`direct_run`, the
same loop on the plain physics and law functions (``orchestrator.experiment.direct``); (m)
:func:`model_loop`, the model calls the FMUs make, alone; (c) :class:`CosimLoop`, the same FMUs
in libcosim; and the timing helpers.
"""
from __future__ import annotations

import math
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from orchestrator import build  # noqa: E402
from orchestrator.experiment import scenario as scenarios
from orchestrator.master.fmi import Fmu  # noqa: E402
from orchestrator.master.system import AGC_WIRING, agc_system  # noqa: E402

CONTROLLER = build.CONTROLLERS["adaptive"]
SCENARIO = "step-up"
X_REF = 5e-4  # the step-up set-point

def median_time(function, repeats, clock=time.thread_time):
    """Median seconds of ``function()``; by default CPU time of the calling thread, which other
    processes on a shared machine disturb less than wall time (there is no waiting here), and
    other threads of this process not at all (libcosim leaves one busy: benchmarks/README.md)."""
    times = []
    for _ in range(repeats):
        start = clock()
        function()
        times.append(clock() - start)
    return statistics.median(times)


class Stopwatch:
    """Wall time, CPU time of the calling thread and of the whole process of the runs of each
    loop, for medians of each (the process's includes libcosim's worker threads, and the thread
    libcosim leaves busy after its first execution: benchmarks/README.md)."""

    def __init__(self):
        self.wall, self.cpu, self.process = {}, {}, {}

    def time(self, name, function):
        wall, cpu, process = time.perf_counter(), time.thread_time(), time.process_time()
        function()
        self.wall.setdefault(name, []).append(time.perf_counter() - wall)
        self.cpu.setdefault(name, []).append(time.thread_time() - cpu)
        self.process.setdefault(name, []).append(time.process_time() - process)

    def medians(self, cpu=False, process=False):
        """Medians of wall time; with ``cpu``, of the thread's CPU time; with ``process``, of
        the process's."""
        times = self.process if process else self.cpu if cpu else self.wall
        return {k: statistics.median(v) for k, v in times.items()}


# ---- the three loops ------------------------------------------------------------------------------
class FmpyLoop:
    """(a): the master on instances loaded once; ``run()`` is one 3 s scenario, then a reset."""

    def __init__(self, fmu_dir):
        from orchestrator.studies import sweep

        self.scenario = scenarios.load(SCENARIO)
        self.paths = fmu_dir / f"{build.PLANT}.fmu", fmu_dir / f"{CONTROLLER}.fmu"
        self.fmus = {"plant": Fmu(self.paths[0], "plant"),
                     "controller": Fmu(self.paths[1], "controller")}
        self.run_on, self.result = sweep.run_on, None

    def run(self):
        self.result = self.run_on(self.fmus, agc_system(*self.paths), self.scenario)

    def reset(self):
        for fmu in self.fmus.values():
            fmu._slave.reset()

    def user_run(self):
        """``Scenario.run`` as ``agc-cosim run`` calls it: loads, runs and unloads both FMUs."""
        return self.scenario.run(agc_system(*self.paths), progress=False)


def direct_run(direct=None, law=None):
    """(b): plant physics and the adaptive law in one Python loop; ``direct`` and ``law`` are
    the ``orchestrator.experiment.direct`` and ``fmu_controller.adaptive`` module objects to run (default:
    those imported here)."""
    if direct is None:
        from orchestrator.experiment import direct
    if law is None:
        from fmu_controller import adaptive as law

    return direct.simulate(law, None, None, lambda t: X_REF, lambda t: 0.0, dt=1e-3,
                           t_end=3.0, x_ref0=0.0)


def model_loop(physics, sensors, law, t_end: float = 3.0, dt: float = 1e-3):
    """(m): the model calls the two FMUs make at every step, on the modules ``physics``,
    ``sensors`` and ``law`` (the FMUs' own in ``bench_core``), in a bare loop: the law's sample
    (``ControllerSlave.step``: what ``law.update`` comes to, ``law.update_for``), the command
    passed on, the plant's step with its sensors' sample (``AgcPlant.step``:
    ``sensors.measured_step``, or ``physics.step`` with ``Sensors.measure`` in older trees), on
    containers holding the FMUs' variables (on their records, ``law.RECORD`` and
    ``sensors.RECORD``, where the modules have them, as the FMUs' slaves) and the parameter
    objects the slaves build. No FMI and no recording: the model's own cost. Returns ``run()``,
    one 3 s step-up loop from rest (its final position is the FMU loop's)."""
    from types import SimpleNamespace

    from fmu_common.variables import defaults

    values = dict(physics.DEFAULTS, **defaults(sensors.PARAMETERS))
    sample = None
    if hasattr(sensors, "Sensors"):  # AgcPlant.step: physics.step with the sensors' sample
        plant_params, sensors_object = physics.Plant(values), sensors.Sensors(values)
        sample = sensors_object.measure
    else:  # an older plant (bench_core --baseline): what its AgcPlant.step called
        plant_params = values if not hasattr(physics, "Plant") else physics.Plant(values)

        def step(s, dt, params):
            state = physics.advance((s.x, s.xdot, s.p_L, s.z), (s.v, s.F_load, s.k_load,
                                                                 s.x_load), dt, params)
            s.x, s.xdot, s.p_L, s.z, s.F_f, s.u, s.q_L = physics.output_values(
                state, (s.v, s.F_load), params)

        step = physics.step if hasattr(physics, "step") else step
        measure = sensors.measure

        def plant_step(s, dt):
            step(s, dt, plant_params)
            measure(s, plant_params, s.x, s.xdot, s.p_L, dt)
    law_params = getattr(law, "Parameters", dict)(defaults(law.PARAMETERS))
    names = lambda rows: {r.name: r.start for r in rows}  # noqa: E731
    steps = int(round(t_end / dt))
    # the law's variables on its record where it has one (law.RECORD), as the FMU's slave
    record = getattr(law, "RECORD", None)
    record = None if record is None else type("Container", (record,), {})
    plant_record = getattr(sensors, "RECORD", None)   # the plant FMU's variables, the same
    plant_record = None if plant_record is None else type("PlantContainer", (plant_record,), {})

    def run():
        plant = SimpleNamespace() if plant_record is None else plant_record()
        for name, value in dict(names(sensors.STATES + sensors.OUTPUTS), x=0.0, xdot=0.0,
                                p_L=0.0, z=0.0, F_f=0.0, u=0.0, q_L=0.0, v=0.0, F_load=0.0,
                                k_load=0.0, x_load=0.0).items():
            setattr(plant, name, value)
        sensors.reset(plant, plant_params, 0.0, 0.0, 0.0)
        ctrl = SimpleNamespace() if record is None else record()
        for name, value in dict(names(law.STATES + law.OUTPUTS + law.EXTRA_INPUTS), v=0.0,
                                x_d=0.0, e=0.0).items():
            setattr(ctrl, name, value)
        law.reset(ctrl, law_params, 0.0, 0.0, 0.0, 0.0)
        # what the controller FMU's step calls with these parameters (law.update_for), as it
        update = law.update_for(law_params) if hasattr(law, "update_for") else law.update
        if hasattr(sensors, "measured_step"):  # the plant FMU's step: AgcPlant.step
            plant.params, plant._sensors = plant_params, sensors_object
            step = sensors.measured_step
            for k in range(steps):
                update(ctrl, law_params, X_REF, plant.x_m, plant.xdot_m, plant.p_L_m, dt)
                plant.v = ctrl.v
                step(plant, k * dt, dt)
            return plant.x
        if sample is not None:
            step = physics.step
            for _ in range(steps):
                update(ctrl, law_params, X_REF, plant.x_m, plant.xdot_m, plant.p_L_m, dt)
                plant.v = ctrl.v
                step(plant, dt, plant_params, sample)
            return plant.x
        for _ in range(steps):
            update(ctrl, law_params, X_REF, plant.x_m, plant.xdot_m, plant.p_L_m, dt)
            plant.v = ctrl.v
            plant_step(plant, dt)
        return plant.x

    return run


class CosimLoop:
    """(c): the FMUs in a libcosim execution; the set-point steps after the first 1 ms step
    (libcosim initialises on its first step), then 2999 steps."""

    def __init__(self, fmu_dir):
        from fmpy import read_model_description
        from libcosimpy import CosimLogging

        CosimLogging.log_output_level(CosimLogging.CosimLogLevel.ERROR)
        self.paths = {"plant": str(fmu_dir / f"{build.PLANT}.fmu"),
                      "controller": str(fmu_dir / f"{CONTROLLER}.fmu")}
        self.vr = {f"{inst}.{v.name}": v.valueReference for inst, path in self.paths.items()
                   for v in read_model_description(path).modelVariables}

    def load(self):
        from libcosimpy.CosimExecution import CosimExecution
        from libcosimpy.CosimManipulator import CosimManipulator
        from libcosimpy.CosimObserver import CosimObserver
        from libcosimpy.CosimSlave import CosimLocalSlave

        self.execution = CosimExecution.from_step_size(step_size=1_000_000)  # ns
        self.index = {name: self.execution.add_local_slave(CosimLocalSlave(path, name))
                      for name, path in self.paths.items()}
        for source, target in AGC_WIRING:
            s, t = source.split(".")[0], target.split(".")[0]
            self.execution.connect_real_variables(self.index[s], self.vr[source],
                                                  self.index[t], self.vr[target])
        self.observer = CosimObserver.create_last_value()
        self.execution.add_observer(self.observer)
        self.override = CosimManipulator.create_override()
        self.execution.add_manipulator(self.override)

    def run(self):
        ok = self.execution.step(1)
        self.override.slave_real_values(self.index["controller"], [self.vr["controller.x_ref"]],
                                        [X_REF])
        ok = self.execution.step(2999) and ok
        if not ok:
            raise RuntimeError("libcosim step failed")

    def final_x(self):
        return self.observer.last_real_values(self.index["plant"], [self.vr["plant.x"]])[0]


def sweep_rate(workers: int, job, blobs, draws, repeats: int) -> dict:
    """Samples per second of ``draws`` on a local Dask cluster of ``workers`` (median of
    ``repeats``), its start-up time, the median seconds of one sample in its worker, and the
    file each worker loaded ``fmu_plant.physics`` from (which core the sweep ran)."""
    from orchestrator.studies import sweep

    start = time.perf_counter()
    client, cluster = sweep.start_client(None, workers)
    started = time.perf_counter() - start
    try:
        sweep.execute(client, job, blobs, draws[:workers])  # every worker loads its FMUs
        cores = client.run(_physics_file)
        runs, cpu = [], []
        for _ in range(repeats):
            start = time.perf_counter()
            rows = sweep.execute(client, job, blobs, draws)
            runs.append(time.perf_counter() - start)
            cpu.append(statistics.mean(r.get("wall_s", math.nan) for r in rows))
            failed = [r for r in rows if r["status"] != "ok"]
            if failed:
                print(f"  {len(failed)} samples failed, e.g. {failed[0]['reason']}")
    finally:
        client.close()
        cluster.close()
    return {"start_s": started, "rate": len(draws) / statistics.median(runs),
            "sample_s": statistics.median(cpu), "physics": sorted(set(cores.values()))}


def _physics_file():
    """The file the FMUs of this worker run ``fmu_plant.physics`` from (each FMU imports its
    own, kept by ``orchestrator.master.isolation``; else this process's, which all FMUs share)."""
    from orchestrator.master import isolation

    files = sorted({getattr(m.get("fmu_plant.physics"), "__file__", None) or ""
                    for m in isolation._OWN.values()} - {""})
    module = sys.modules.get("fmu_plant.physics")
    return files[0] if files else getattr(module, "__file__", None)


def slave_loops(plant_cls, controller_cls, plant_resources, controller_resources,
                t_end: float = 3.0, dt: float = 1e-3):
    """(g): the two FMUs' slave classes (``AgcPlant``, the controller: the FMUs' own modules in
    ``bench_core``) called directly in Python as the master calls the FMUs, no binary: each step
    the controller's inputs set from the plant's measured outputs (``set_real``/``get_real`` by
    value reference, :data:`~orchestrator.master.system.AGC_WIRING`), its ``do_step``, ``v``
    passed on, the plant's ``do_step``. Returns ``{"fmi": run, "step": run}``: ``"step"``
    calls each slave's ``step`` (the model) where ``"fmi"`` calls ``do_step`` (the model behind
    the slave core's guards, rollback snapshot and finiteness check), the same get and set
    otherwise. Each ``run()`` is one 3 s step-up loop from rest on fresh instances and returns
    the plant's final ``x``."""
    steps = int(round(t_end / dt))

    def fresh(cls, resources):
        slave = cls(instance_name="bench", resources=str(resources), logger=None)
        slave.setup_experiment(0.0)
        slave.enter_initialization_mode()
        slave.exit_initialization_mode()
        return slave

    def vrs(slave, names):
        by_name = {var.name: vr for vr, var in slave.vars.items()}
        return [by_name[name] for name in names]

    def loop(method):
        def run():
            plant = fresh(plant_cls, plant_resources)
            ctrl = fresh(controller_cls, controller_resources)
            measured = vrs(plant, [s.split(".")[1] for s, t in AGC_WIRING
                             if s.startswith("plant.")])
            inputs = vrs(ctrl, [t.split(".")[1] for s, t in AGC_WIRING
                             if s.startswith("plant.")])
            command, drive = vrs(ctrl, ["v"]), vrs(plant, ["v"])
            ctrl.set_real(vrs(ctrl, ["x_ref"]), [X_REF])
            step_ctrl, step_plant = getattr(ctrl, method), getattr(plant, method)
            get_p, set_c, get_c, set_p = (plant.get_real, ctrl.set_real, ctrl.get_real,
                                          plant.set_real)
            for k in range(steps):
                t = k * dt
                set_c(inputs, get_p(measured))
                step_ctrl(t, dt)
                set_p(drive, get_c(command))
                step_plant(t, dt)
            return plant.x
        return run

    return {"fmi": loop("do_step"), "step": loop("step")}
