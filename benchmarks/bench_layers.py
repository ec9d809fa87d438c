"""Where a step of the fmpy master goes: model, GuardedSlave, pythonfmu, FMI transitions, master.

Measured in CPU time of this process (steadier than wall time on a shared machine), the
minimum of ``repeats`` batches for the single-call figures:

* single FMI calls through fmpy's ctypes entry points, as the master makes them, on two empty
  FMUs built here: pythonfmu alone (``BenchEmptyRaw``) and behind the project's GuardedSlave
  (``BenchEmptyGuarded``); plus fmpy's convenience ``FMU2Slave.doStep``;
* the master (``System.run``) on two empty FMUs wired in a loop: its own cost per step;
* the two slave classes called directly in Python: ``step``, the guards of ``do_step``,
  ``get_real`` of every output and ``set_real`` of the inputs;
* a cProfile of one run of the loop, by layer.

``bench_loop.py`` prints this after its figures; alone: ``.venv/bin/python
benchmarks/bench_layers.py [--fmus DIR] [--repeats 5]``.

The master runs its Python loop here (``AGC_COSIM_MASTER_LOOP=python``, unless set):
the decomposition is of its Python layers; ``bench_core.py`` times the compiled loop.
"""
from __future__ import annotations

import argparse
import os
import contextlib
import cProfile
import ctypes
import io
import pstats
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from orchestrator import build  # noqa: E402
from orchestrator.build.compile_core import Core  # noqa: E402
from orchestrator.master.fmi import Fmu  # noqa: E402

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




def best_time(function, repeats):
    """Least CPU seconds of ``function()`` over ``repeats`` calls (for microbenchmarks)."""
    times = []
    for _ in range(repeats):
        start = time.process_time()
        function()
        times.append(time.process_time() - start)
    return min(times)


def build_empty(out: Path) -> dict:
    from pythonfmu import FmuBuilder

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

    out = {name: best_time(f, repeats) / n for name, f in
           (("doStep", steps), ("getReal(1)", gets), ("setReal(1)", sets),
            ("fmpy FMU2Slave.doStep", fmpy_steps))}
    fmu.close()
    return out


def empty_loop(path: Path, repeats: int) -> float:
    """Seconds of a 3 s run of the master on two empty FMUs wired in a loop (y -> u both ways):
    the master's own work plus 2 x (setReal, doStep, getReal) per step on no model."""
    from orchestrator.master.system import System

    system = System()
    for name in ("e1", "e2"):
        system.add_component(name, path)
    system.connect("e1.y", "e2.u")
    system.connect("e2.y", "e1.u")
    system.run(0.01, 1e-3, progress=False)
    return best_time(lambda: system.run(3.0, 1e-3, progress=False), repeats)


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

        step = best_time(run("step"), repeats) / n
        do_step = best_time(run("do_step"), repeats) / n
        s = fresh()
        get = best_time(lambda: [s.get_real(outs) for _ in range(n)], repeats) / n
        put = best_time(lambda: [s.set_real(ins, zeros) for _ in range(n)], repeats) / n
        out[cls.__name__] = dict(step=step, guard=do_step - step, get=get, set=put,
                                 n_out=len(outs), n_in=len(ins))
    return out


# ---- profile ----------------------------------------------------------------------------------
LAYERS = (("plant physics (fmu_plant/physics.py)", ("fmu_plant",)),
          ("control law (fmu_controller/*)", ("fmu_controller",)),
          ("FMU layer: GuardedSlave (fmu_common/slave.py)", ("fmu_common",)),
          ("FMU layer: pythonfmu (get_real/set_real, ...)", ("pythonfmu",)),
          ("master loop (orchestrator/master/system.py)", ("orchestrator",)))


def profile(loop) -> list[tuple[str, float]]:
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




def report(loop, a: float, b: float, tmp: Path, repeats: int, empty=None) -> None:
    """Print the decomposition of a step of ``loop`` (a ``loops.FmpyLoop``), given the CPU
    seconds per step of the loop ``a`` and of the direct loop ``b``; ``empty`` is
    :func:`build_empty`'s result, built before any FMU was loaded (after, ``import pythonfmu``
    finds the loaded FMU's bundled copy, which has no binaries to build with)."""
    print("\nsingle FMI calls through fmpy's ctypes entry points (as the master makes them):")
    empty = empty or build_empty(tmp)
    calls = {}
    for name, path in empty.items():
        calls[name] = call_costs(path, repeats=repeats)
        print(f"  {name:18s} " + ", ".join(f"{k} {1e6 * v:.1f} us" for k, v in calls[name].items()))
    raw = calls["BenchEmptyRaw"]
    fmi = 2 * (raw["doStep"] + raw["getReal(1)"] + raw["setReal(1)"])
    master = empty_loop(empty["BenchEmptyRaw"], repeats) / 3000 - fmi
    layer = slave_costs(repeats)
    parts = [("model: (b), the plant and the law in one plain loop", b),
             ("GuardedSlave do_step guards (both FMUs)", sum(c["guard"] for c in layer.values())),
             ("get_real of all outputs + set_real of the inputs, Python side",
              sum(c["get"] + c["set"] for c in layer.values())),
             ("FMI transitions: 6 calls (pythonfmu binary + ctypes), empty", fmi),
             ("master loop alone (empty FMUs, minus their calls)", master)]
    print(f"\nwhere a step of (a) goes, CPU us per step = ms per simulated s (a = {1e6 * a:.1f}):")
    for name, value in parts:
        print(f"  {1e6 * value:6.1f}  {name}")
    print(f"  {1e6 * (a - sum(v for _, v in parts)):6.1f}  rest (values per call in the binary, "
          "cache effects, noise)")
    for name, c in layer.items():
        print(f"  {name}: step {1e6 * c['step']:.1f}, guards {1e6 * c['guard']:.1f}, get_real("
              f"{c['n_out']}) {1e6 * c['get']:.1f}, set_real({c['n_in']}) {1e6 * c['set']:.1f} us")
    print("\nwhere (a)'s time goes (cProfile own time; profiling inflates Python-heavy parts):")
    for name, share in profile(loop):
        print(f"  {100 * share:5.1f} %  {name}")


def main():
    os.environ.setdefault("AGC_COSIM_MASTER_LOOP", "python")  # see the docstring
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import loops as bench_loop  # the loops, not the other benchmark: no import cycle

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--fmus", type=Path, default=None, help="folder with the built FMUs")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="agc-bench-"))
    fmu_dir = args.fmus or tmp
    if args.fmus is None:
        # the pure-Python core: the decomposition measures the source tree's layers
        with Core(pure_python=True) as core:
            build.build_all(fmu_dir, names=[build.PLANT, bench_loop.CONTROLLER], core=core)
    empty = build_empty(tmp)  # before any FMU is loaded (see report)
    loop = bench_loop.FmpyLoop(fmu_dir)
    loop.run(), loop.reset(), bench_loop.direct_run()
    a = bench_loop.median_time(lambda: (loop.run(), loop.reset()), args.repeats) / 3000
    b = bench_loop.median_time(bench_loop.direct_run, args.repeats) / 3000
    report(loop, a, b, tmp, args.repeats, empty)


if __name__ == "__main__":
    main()
