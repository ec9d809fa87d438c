"""What a simulated second of the whole roll stand costs, against the plant + controller loop.

Both measured in this process, interleaved, median of ``--repeats`` runs, through the project's
fmpy master at 1 ms, FMUs loaded by each ``System.run`` (as a user calls it):

(a) the plant + PID loop (the PID is the stand's position controller), 3 s step-up;
(b) the whole stand in gaugemeter + monitor mode (AgcPlant, PidController, RollStand,
    GaugeController), the first 3 s of coil-30 with its disturbances;
(c) the fixed-force stand (AgcPlant, ForceController, RollStand), the same 3 s;

and the ratios b/a and c/a (the issue's target: b/a <= 2.5).

Run: ``.venv/bin/python benchmarks/bench_mill.py [--fmus DIR] [--repeats 5]``.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from orchestrator import build  # noqa: E402
from orchestrator.mill import coil as coils, stand as mill
from orchestrator.master.system import agc_system  # noqa: E402

SECONDS = 3.0


def loop(fmu_dir):
    system = agc_system(fmu_dir / "AgcPlant.fmu", fmu_dir / "PidController.fmu")
    start = time.perf_counter()
    system.run(SECONDS, 1e-3, inputs={"controller.x_ref": 0.0},
               events=[(0.0, "controller.x_ref", 0.5e-3)], progress=False)
    return (time.perf_counter() - start) / SECONDS


def stand(fmu_dir, mode):
    coil = coils.COILS["coil-30"]
    start = time.perf_counter()
    mill.run_coil(fmu_dir, coil, mode, stop_time=SECONDS, progress=False)
    return (time.perf_counter() - start) / SECONDS


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--fmus", type=Path, default=None)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args(argv)
    fmu_dir = args.fmus
    if fmu_dir is None:
        fmu_dir = Path(tempfile.mkdtemp(prefix="bench_mill_"))
        build.build_all(fmu_dir, names=list(mill.STAND_FMUS))
    cases = {"a plant + PID": lambda: loop(fmu_dir),
             "b stand, monitor AGC": lambda: stand(fmu_dir, "monitor"),
             "c stand, fixed force": lambda: stand(fmu_dir, "force")}
    for run in cases.values():  # warm-up: extraction, imports
        run()
    times = {name: [] for name in cases}
    for _ in range(args.repeats):
        for name, run in cases.items():
            times[name].append(run())
    medians = {name: statistics.median(v) for name, v in times.items()}
    for name, value in medians.items():
        print(f"{name:24s} {1e3 * value:7.1f} ms per simulated second "
              f"(real-time factor {1 / value:5.1f})")
    a = medians["a plant + PID"]
    print(f"ratio b/a = {medians['b stand, monitor AGC'] / a:.2f} (target <= 2.5), "
          f"c/a = {medians['c stand, fixed force'] / a:.2f}")


if __name__ == "__main__":
    main()
