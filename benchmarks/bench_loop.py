"""What a simulated second costs: the 3 s step-up closed loop at 1 ms, plant + adaptive controller.

Prints, each the median of ``--repeats`` runs measured side by side (interleaved) in this process:

(a) the project's fmpy master (``orchestrator.master.system``) on the built FMUs, instances loaded once
    and reset (fmi2Reset) between runs, so (a) is the loop; plus ``System.run`` as a user calls
    it, loading both FMUs every time;
(b) the same loop on the plain physics and control functions, no FMI (``orchestrator.experiment.direct``);
(c) the same FMUs stepped by libcosim (``libcosimpy``; its fixed-step algorithm is Jacobi);

the ratios a/b and c/b, the real-time factor of (a), the start-up cost (loading both FMUs),
where a step of (a) goes (``bench_layers.py``: single FMI calls on empty FMUs, the master on
empty FMUs, the slave classes called directly, a profile), and the peak memory of a 60 s run
with recording, in a child process (peak resident set ``VmHWM``; ``--tracemalloc`` adds the
Python heap peak of the run, slowly).

Run: ``.venv/bin/python benchmarks/bench_loop.py [--fmus DIR] [--repeats 5] [--no-memory]``.

The master runs its Python loop here (``AGC_COSIM_MASTER_LOOP=python``, unless set):
the decomposition is of its Python layers; ``bench_core.py`` times the compiled loop.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

import bench_layers  # noqa: E402
from loops import (CONTROLLER, SCENARIO, CosimLoop, FmpyLoop, Stopwatch,  # noqa: E402,F401
                   direct_run, median_time)
from orchestrator import build  # noqa: E402
from orchestrator.experiment import scenario as scenarios
from orchestrator.build.compile_core import Core  # noqa: E402
from orchestrator.master.fmi import Fmu  # noqa: E402
from orchestrator.master.system import agc_system  # noqa: E402

def memory_child(fmu_dir: str, trace: bool) -> None:
    """In a child process: a 10 ms run (loads the FMUs and everything they import), then one
    60 s step-up run with recording; print the resident-set figures (and tracemalloc's).

    Peak RSS is ``VmHWM`` of /proc/self/status, not ``ru_maxrss``: on Linux a child's
    ``ru_maxrss`` starts from its parent's high-water mark (inherited across fork and exec),
    so it would report this benchmark's own 80 MiB instead of the child's.
    """
    import tracemalloc

    def status(key):
        with open("/proc/self/status") as f:
            return next(int(line.split()[1]) for line in f if line.startswith(key + ":"))

    scenario = scenarios.load(SCENARIO)
    paths = Path(fmu_dir) / f"{build.PLANT}.fmu", Path(fmu_dir) / f"{CONTROLLER}.fmu"
    start, clock = status("VmRSS"), time.perf_counter()
    scenario.run(agc_system(*paths), stop_time=0.01, progress=False)
    first = time.perf_counter() - clock
    loaded = status("VmHWM")
    if trace:
        tracemalloc.start()
    result = scenario.run(agc_system(*paths), stop_time=60.0, progress=False)
    peak = tracemalloc.get_traced_memory()[1] if trace else 0
    print(json.dumps({"rss_start_kib": start, "hwm_loaded_kib": loaded, "first_run_s": first,
                      "hwm_kib": status("VmHWM"), "tracemalloc_peak": peak,
                      "recording_bytes": result.data.nbytes, "rows": len(result)}))


def memory(fmu_dir: Path, trace: bool) -> dict:
    text = subprocess.run([sys.executable, __file__, "--memory-child", str(fmu_dir)]
                          + (["--trace"] if trace else []), check=True, capture_output=True,
                          text=True).stdout
    return json.loads(text.strip().splitlines()[-1])


# ---- main ------------------------------------------------------------------------------------------
def main():
    os.environ.setdefault("AGC_COSIM_MASTER_LOOP", "python")  # see the docstring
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
        # the pure-Python core: bench_layers' decomposition measures the source tree's layers
        # (bench_core.py compares the compiled core)
        with Core(pure_python=True) as core:
            build.build_all(fmu_dir, names=[build.PLANT, CONTROLLER], core=core)
    R, T = args.repeats, 3.0
    empty = bench_layers.build_empty(tmp)  # before any FMU is loaded (bench_layers.report)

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
    process = watch.medians(process=True)
    print(f"in CPU time of the timing thread: a/b = {cpu['a'] / cpu['b']:.2f}; of the process: "
          f"c/b = {process['c'] / process['b']:.2f} (libcosim's worker threads included)")
    print(f"start-up, loading both FMUs: fmpy {1e3 * startup:.0f} ms, libcosim "
          f"{1e3 * m['c_load']:.0f} ms")
    print(f"agreement: max |x_a - x_b| = {max(abs(x_a - reference['x'])):.2e} m; x(3 s): "
          f"a {x_a[-1]:.4e}, b {reference['x'][-1]:.4e}, c {cosim.final_x():.4e}, "
          f"a with Jacobi coupling {jacobi['plant.x'][-1]:.4e} m")

    bench_layers.report(fmpy_loop, cpu["a"] / 3000, cpu["b"] / 3000, tmp, R, empty)

    if not args.no_memory:
        mem = memory(fmu_dir, args.tracemalloc)
        mib = 1 / 1024
        print(f"\n60 s run with recording ({mem['rows']} rows, {mem['recording_bytes'] / 2**20:.1f} "
              f"MiB of data), child process: peak resident set (VmHWM) "
              f"{mem['hwm_kib'] * mib:.1f} MiB (target < 100 MiB); at start "
              f"{mem['rss_start_kib'] * mib:.1f} MiB, peak after loading the FMUs (and their "
              f"imports) {mem['hwm_loaded_kib'] * mib:.1f} MiB"
              + (f"; tracemalloc peak of the run {mem['tracemalloc_peak'] / 2**20:.1f} MiB"
                 if args.tracemalloc else ""))
        print(f"first start-up in a fresh process (load, instantiate, initialise both FMUs and "
              f"run 10 ms; the controllers import scipy.linalg then): "
              f"{1e3 * mem['first_run_s']:.0f} ms")


if __name__ == "__main__":
    main()
