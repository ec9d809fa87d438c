"""What a simulated second costs: the 3 s step-up closed loop at 1 ms, plant + adaptive controller.

Prints, each the median of ``--repeats`` runs measured side by side (interleaved) in this process:

(a) the project's fmpy master (``orchestrator.system``) on the built FMUs, instances loaded once
    and reset (fmi2Reset) between runs, so (a) is the loop; plus ``System.run`` as a user calls
    it, loading both FMUs every time;
(b) the same loop on the plain physics and control functions, no FMI (``orchestrator.direct``);
(c) the same FMUs stepped by libcosim (``libcosimpy``; its fixed-step algorithm is Jacobi);

the ratios a/b and c/b, the real-time factor of (a), the start-up cost (loading both FMUs),
the cost of single FMI calls through fmpy on empty FMUs (pythonfmu alone and with the project's
GuardedSlave), a profile of (a) by layer, and the peak memory of a 60 s run with recording,
measured in child processes (``ru_maxrss``: resident set of the whole process; ``tracemalloc``:
Python heap allocations during the run).

Run: ``.venv/bin/python benchmarks/bench_loop.py [--fmus DIR] [--repeats 5] [--no-memory]``.
"""
from __future__ import annotations

import argparse
import cProfile
import ctypes
import json
import os
import pstats
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from orchestrator import build, scenario as scenarios  # noqa: E402
from orchestrator.fmi import Fmu  # noqa: E402
from orchestrator.system import AGC_WIRING, agc_system  # noqa: E402

CONTROLLER = build.CONTROLLERS["adaptive"]
SCENARIO = "step-up"
X_REF = 5e-4  # the step-up set-point

EMPTY_RAW = '''
from pythonfmu import Fmi2Causality, Fmi2Slave, Real


class BenchEmptyRaw(Fmi2Slave):
    """One input, one output, a doStep that does nothing: pythonfmu alone."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u = 0.0
        self.y = 0.0
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output))

    def do_step(self, current_time, step_size):
        return True
'''
EMPTY_GUARDED = '''
from fmu_common.slave import GuardedSlave as Fmi2Slave
from fmu_common.variables import Var


class BenchEmptyGuarded(Fmi2Slave):
    """One input, one output, an empty step behind the project's GuardedSlave."""

    INPUTS = (Var("u", "1", 0.0, "input"),)
    OUTPUTS = (Var("y", "1", 0.0, "output"),)

    def step(self, current_time, step_size):
        pass
'''


def median_time(function, repeats, clock=time.process_time):
    """Median seconds of ``function()``; by default CPU time of this process, which other
    processes on a shared machine disturb less than wall time (there is no waiting here)."""
    times = []
    for _ in range(repeats):
        start = clock()
        function()
        times.append(clock() - start)
    return statistics.median(times)


class Stopwatch:
    """Wall and CPU time of the runs of each loop, for medians of both."""

    def __init__(self):
        self.wall, self.cpu = {}, {}

    def time(self, name, function):
        wall, cpu = time.perf_counter(), time.process_time()
        function()
        self.wall.setdefault(name, []).append(time.perf_counter() - wall)
        self.cpu.setdefault(name, []).append(time.process_time() - cpu)

    def medians(self, cpu=False):
        return {k: statistics.median(v) for k, v in (self.cpu if cpu else self.wall).items()}


# ---- the three loops ------------------------------------------------------------------------------
class FmpyLoop:
    """(a): the master on instances loaded once; ``run()`` is one 3 s scenario, then a reset."""

    def __init__(self, fmu_dir):
        from orchestrator import sweep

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


def direct_run():
    """(b): plant physics and the adaptive law in one Python loop."""
    from fmu_controller import adaptive
    from orchestrator import direct

    return direct.simulate(adaptive, None, None, lambda t: X_REF, lambda t: 0.0, dt=1e-3,
                           t_end=3.0, x_ref0=0.0)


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


# ---- single FMI calls -----------------------------------------------------------------------------
def build_empty(out: Path) -> dict:
    from pythonfmu import FmuBuilder
    import contextlib
    import io

    paths = {}
    for name, text in (("BenchEmptyRaw", EMPTY_RAW), ("BenchEmptyGuarded", EMPTY_GUARDED)):
        script = out / f"bench_{name[10:].lower()}_empty.py"
        script.write_text(text)
        files = [ROOT / "fmu_common"] if "Guarded" in name else []
        with contextlib.redirect_stdout(io.StringIO()):
            paths[name] = Path(FmuBuilder.build_FMU(script, dest=out / f"{name}.fmu",
                                                    project_files=files))
    return paths


def call_costs(path: Path, n: int = 20000, repeats: int = 5) -> dict:
    """Per-call seconds of doStep, getReal(1), setReal(1) through the master's raw entry points,
    and of fmpy's convenience ``doStep``."""
    fmu = Fmu(path, "bench")
    fmu.setup(0.0)
    fmu.exit_initialization()
    set_real, do_step, get_real = fmu.fast_calls()
    c = fmu.component
    vr_u, vr_y = fmu.value_references(["u"]), fmu.value_references(["y"])
    value = (ctypes.c_double * 1)(0.25)
    address = ctypes.addressof(value)
    state = {"t": 0.0}

    def steps():
        t, h = state["t"], 1e-3
        for k in range(n):
            do_step(c, t + k * h, h, 1)
        state["t"] = t + n * h

    def fmpy_steps():
        t, h, slave = state["t"], 1e-3, fmu._slave
        for k in range(n):
            slave.doStep(t + k * h, h)
        state["t"] = t + n * h

    def gets():
        for _ in range(n):
            get_real(c, vr_y, 1, address)

    def sets():
        for _ in range(n):
            set_real(c, vr_u, 1, address)

    out = {name: median_time(f, repeats) / n for name, f in
           (("doStep", steps), ("getReal(1)", gets), ("setReal(1)", sets),
            ("fmpy FMU2Slave.doStep", fmpy_steps))}
    fmu.close()
    return out


def empty_loop(path: Path, repeats: int) -> float:
    """Seconds of a 3 s run of the master on two empty FMUs wired in a loop (y -> u both ways):
    the master's own work plus 2 x (setReal, doStep, getReal) per step on no model."""
    from orchestrator.system import System

    system = System()
    for name in ("e1", "e2"):
        system.add_component(name, path)
    system.connect("e1.y", "e2.u")
    system.connect("e2.y", "e1.u")
    system.run(0.01, 1e-3, progress=False)
    return median_time(lambda: system.run(3.0, 1e-3, progress=False), repeats)


def slave_costs(repeats: int) -> dict:
    """Per-step microseconds of the two slave classes called directly in Python (no FMI):
    ``step`` (the model), ``do_step`` minus ``step`` (GuardedSlave's guards, snapshot and
    finiteness check), ``get_real`` of every output and ``set_real`` of every input."""
    from fmu_controller.adaptive_backstepping_fmu import AdaptiveBacksteppingController
    from fmu_plant.agc_plant_fmu import AgcPlant

    out, n = {}, 3000
    for cls in (AgcPlant, AdaptiveBacksteppingController):
        def fresh():
            s = cls(instance_name="bench", resources=None, logger=None)
            s.setup_experiment(0.0)
            s.enter_initialization_mode()
            s.exit_initialization_mode()
            return s
        outs = [vr for vr, v in fresh().vars.items() if v.causality.name == "output"]
        ins = [vr for vr, v in fresh().vars.items() if v.causality.name == "input"]
        zeros = [0.0] * len(ins)

        def run(method):  # a fresh instance each time: do_step refuses to go back in time
            def steps():
                call = getattr(fresh(), method)
                for k in range(n):
                    call(k * 1e-3, 1e-3)
            return steps

        step = median_time(run("step"), repeats) / n
        do_step = median_time(run("do_step"), repeats) / n
        s = fresh()
        get = median_time(lambda: [s.get_real(outs) for _ in range(n)], repeats) / n
        put = median_time(lambda: [s.set_real(ins, zeros) for _ in range(n)], repeats) / n
        out[cls.__name__] = dict(step=step, guard=do_step - step, get=get, set=put,
                                 n_out=len(outs), n_in=len(ins))
    return out


# ---- profile and memory ---------------------------------------------------------------------------
LAYERS = (("plant physics (fmu_plant/physics.py)", ("fmu_plant",)),
          ("control law (fmu_controller/*)", ("fmu_controller",)),
          ("FMU layer: GuardedSlave (fmu_common/slave.py)", ("fmu_common",)),
          ("FMU layer: pythonfmu (get_real/set_real, ...)", ("pythonfmu",)),
          ("master loop (orchestrator/system.py)", ("orchestrator",)))


def profile(loop: FmpyLoop) -> list[tuple[str, float]]:
    """Own time (cProfile ``tottime``) of (a), by layer, as fractions of the profiled total."""
    profiler = cProfile.Profile()
    profiler.enable()
    loop.run()
    profiler.disable()
    loop.reset()
    stats = pstats.Stats(profiler).stats
    total = sum(entry[2] for entry in stats.values())
    shares = {name: 0.0 for name, _ in LAYERS}
    other = 0.0
    for (filename, _, _), entry in stats.items():
        for name, markers in LAYERS:
            if any(f"/{m}/" in filename for m in markers):
                shares[name] += entry[2]
                break
        else:  # builtins (math.exp, ctypes calls: the FMI transitions themselves), numpy
            other += entry[2]
    rows = [(name, share / total) for name, share in shares.items()]
    return rows + [("builtins and C calls (ctypes FMI transitions, math)", other / total)]


def memory_child(fmu_dir: str, trace: bool) -> None:
    """In a child process: a 10 ms run (loads the FMUs and everything they import), then one
    60 s step-up run with recording; print the resident-set figures (and tracemalloc's)."""
    import resource
    import tracemalloc

    def rss():
        with open("/proc/self/status") as f:
            return {l.split(":")[0]: int(l.split()[1]) for l in f if l.startswith("VmRSS")}["VmRSS"]

    scenario = scenarios.load(SCENARIO)
    paths = Path(fmu_dir) / f"{build.PLANT}.fmu", Path(fmu_dir) / f"{CONTROLLER}.fmu"
    start, clock = rss(), time.perf_counter()
    scenario.run(agc_system(*paths), stop_time=0.01, progress=False)
    first = time.perf_counter() - clock
    loaded = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    if trace:
        tracemalloc.start()
    result = scenario.run(agc_system(*paths), stop_time=60.0, progress=False)
    peak = tracemalloc.get_traced_memory()[1] if trace else 0
    print(json.dumps({"rss_start_kib": start, "maxrss_loaded_kib": loaded, "first_run_s": first,
                      "maxrss_kib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss,
                      "tracemalloc_peak": peak, "recording_bytes": result.data.nbytes,
                      "rows": len(result)}))


def memory(fmu_dir: Path, trace: bool) -> dict:
    text = subprocess.run([sys.executable, __file__, "--memory-child", str(fmu_dir)]
                          + (["--trace"] if trace else []), check=True, capture_output=True,
                          text=True).stdout
    return json.loads(text.strip().splitlines()[-1])


# ---- main ------------------------------------------------------------------------------------------
def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--fmus", type=Path, default=None, help="folder with the built FMUs "
                        "(default: build them into a temporary folder)")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--no-memory", action="store_true", help="skip the 60 s memory run")
    parser.add_argument("--tracemalloc", action="store_true",
                        help="trace the 60 s run's Python allocations too (minutes: every float)")
    parser.add_argument("--memory-child", default=None, help=argparse.SUPPRESS)
    parser.add_argument("--trace", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.memory_child:
        return memory_child(args.memory_child, args.trace)
    tmp = Path(tempfile.mkdtemp(prefix="agc-bench-"))
    fmu_dir = args.fmus
    if fmu_dir is None:
        fmu_dir = tmp
        build.build_all(fmu_dir, names=[build.PLANT, CONTROLLER])
    R, T = args.repeats, 3.0

    startup = median_time(lambda: [Fmu(fmu_dir / f"{n}.fmu", n).close()
                                   for n in (build.PLANT, CONTROLLER)], R, time.perf_counter)
    fmpy_loop, cosim = FmpyLoop(fmu_dir), CosimLoop(fmu_dir)
    watch = Stopwatch()
    fmpy_loop.run(), fmpy_loop.reset(), direct_run()  # warm-up: imports, first-call costs
    reference = {}
    for _ in range(R):  # interleaved, so that machine noise hits all alike
        watch.time("a", fmpy_loop.run)
        fmpy_loop.reset()
        watch.time("b", lambda: reference.update(direct_run()))
        watch.time("c_load", cosim.load)
        watch.time("c", cosim.run)
        watch.time("a_user", fmpy_loop.user_run)
    m, cpu = watch.medians(), watch.medians(cpu=True)
    x_a = fmpy_loop.result["plant.x"]
    jacobi = fmpy_loop.scenario.run(agc_system(*fmpy_loop.paths), coupling="jacobi", progress=False)

    print(f"3 s step-up closed loop at 1 ms, plant + {CONTROLLER}; median of {R} runs, "
          f"interleaved; {os.cpu_count()} cores")
    print(f"(a) fmpy master, FMUs loaded once   {1e3 * m['a'] / T:8.1f} ms per simulated s")
    print(f"    System.run incl. loading both   {1e3 * m['a_user'] / T:8.1f} ms per simulated s")
    print(f"(b) direct, no FMI                  {1e3 * m['b'] / T:8.1f} ms per simulated s")
    print(f"(c) libcosim (Jacobi), loaded once  {1e3 * m['c'] / T:8.1f} ms per simulated s")
    print(f"a/b = {m['a'] / m['b']:.2f} (target <= 1.5)   c/b = {m['c'] / m['b']:.2f}   "
          f"real-time factor of (a) = {T / m['a']:.1f} (target >= 40; of (b): {T / m['b']:.1f})")
    print(f"in CPU time of this process: a/b = {cpu['a'] / cpu['b']:.2f}, c/b = "
          f"{cpu['c'] / cpu['b']:.2f} (libcosim's worker threads included)")
    print(f"start-up, loading both FMUs: fmpy {1e3 * startup:.0f} ms, libcosim "
          f"{1e3 * m['c_load']:.0f} ms")
    print(f"agreement: max |x_a - x_b| = {max(abs(x_a - reference['x'])):.2e} m; x(3 s): "
          f"a {x_a[-1]:.4e}, b {reference['x'][-1]:.4e}, c {cosim.final_x():.4e}, "
          f"a with Jacobi coupling {jacobi['plant.x'][-1]:.4e} m")

    print("\nsingle FMI calls through fmpy's ctypes entry points (as the master makes them):")
    empty = build_empty(tmp)
    calls = {}
    for name, path in empty.items():
        calls[name] = call_costs(path, repeats=R)
        print(f"  {name:18s} " + ", ".join(f"{k} {1e6 * v:.1f} us" for k, v in calls[name].items()))
    raw = calls["BenchEmptyRaw"]
    fmi = 2 * (raw["doStep"] + raw["getReal(1)"] + raw["setReal(1)"])
    master = empty_loop(empty["BenchEmptyRaw"], R) / 3000 - fmi
    layer = slave_costs(R)
    guards = sum(c["guard"] for c in layer.values())
    access = sum(c["get"] + c["set"] for c in layer.values())
    parts = [("model: (b), the plant and the law in one plain loop", cpu["b"] / 3000),
             ("GuardedSlave do_step guards (both FMUs)", guards),
             ("get_real of all outputs + set_real of the inputs, Python side",  access),
             ("FMI transitions: 6 calls (pythonfmu binary + ctypes), empty", fmi),
             ("master loop alone (empty FMUs, minus their calls)", master)]
    print(f"\nwhere a step of (a) goes, CPU us per step = ms per simulated s (a = "
          f"{1e3 * cpu['a'] / T:.1f}):")
    for name, value in parts:
        print(f"  {1e6 * value:6.1f}  {name}")
    print(f"  {1e3 * cpu['a'] / T - 1e6 * sum(v for _, v in parts):6.1f}  rest (values per call in "
          "the binary, the model's slave calls, cache effects, noise)")
    for name, c in layer.items():
        print(f"  {name}: step {1e6 * c['step']:.1f}, guards {1e6 * c['guard']:.1f}, get_real("
              f"{c['n_out']}) {1e6 * c['get']:.1f}, set_real({c['n_in']}) {1e6 * c['set']:.1f} us")

    print("\nwhere (a)'s time goes (cProfile own time; profiling inflates Python-heavy parts):")
    for name, share in profile(fmpy_loop):
        print(f"  {100 * share:5.1f} %  {name}")

    if not args.no_memory:
        mem = memory(fmu_dir, args.tracemalloc)
        mib = 1 / 1024
        print(f"\n60 s run with recording ({mem['rows']} rows, {mem['recording_bytes'] / 2**20:.1f} "
              f"MiB of data), child process: peak resident set (ru_maxrss) "
              f"{mem['maxrss_kib'] * mib:.1f} MiB (target < 100 MiB); at start "
              f"{mem['rss_start_kib'] * mib:.1f} MiB, after loading the FMUs (their imports) "
              f"{mem['maxrss_loaded_kib'] * mib:.1f} MiB"
              + (f"; tracemalloc peak of the run {mem['tracemalloc_peak'] / 2**20:.1f} MiB"
                 if args.tracemalloc else ""))
        print(f"first start-up in a fresh process (load, instantiate, initialise both FMUs and "
              f"run 10 ms; the controllers import scipy.linalg then): "
              f"{1e3 * mem['first_run_s']:.0f} ms")


if __name__ == "__main__":
    main()
