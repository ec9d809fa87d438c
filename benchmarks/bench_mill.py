"""What a simulated second of the whole roll stand costs, against the plant + controller loop.

Both measured in this process, interleaved, median of ``--repeats`` runs, through the project's
fmpy master at 1 ms, FMUs loaded by each ``System.run`` (as a user calls it), every sensor
realistic (the plant's encoder and transducer; the stand's thickness gauge and load cell):

(a) the plant + adaptive controller loop (the stand's position controller), 3 s step-up;
(b) the whole stand in gaugemeter + monitor mode (AgcPlant, AdaptiveBacksteppingController,
    RollStand, GaugeController), the first 3 s of coil-30 with its disturbances;
(b') the same with the PID as the position controller, against the plant + PID loop (a');
(c) the fixed-force stand (AgcPlant, ForceController, RollStand), the same 3 s;

and the ratios b/a, b'/a' and c/a.

Run: ``.venv/bin/python benchmarks/bench_mill.py [--fmus DIR] [--repeats 5]``.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from orchestrator import build  # noqa: E402
from orchestrator.mill import coil as coils, stand as mill  # noqa: E402
from orchestrator.master.system import agc_system  # noqa: E402

SECONDS = 3.0


def loop(fmu_dir, controller):
    from fmu_plant.sensors import SENSOR_SETS

    system = agc_system(fmu_dir / "AgcPlant.fmu", fmu_dir / f"{build.CONTROLLERS[controller]}.fmu",
                        plant_start=SENSOR_SETS["realistic"])
    start = time.perf_counter()
    system.run(SECONDS, 1e-3, inputs={"controller.x_ref": 0.0},
               events=[(0.0, "controller.x_ref", 0.5e-3)], progress=False)
    return (time.perf_counter() - start) / SECONDS


def stand(fmu_dir, mode, controller="adaptive"):
    full = coils.load("coil-30")
    coil = replace(full, stop_time=SECONDS, target=full.target[:1], speed=full.speed[:1],
                   sensors="realistic")
    start = time.perf_counter()
    mill.run_coil(fmu_dir, coil, mode, options=mill.Options(controller=controller),
                  progress=False)
    return (time.perf_counter() - start) / SECONDS


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--fmus", type=Path, default=None)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args(argv)
    fmu_dir = args.fmus
    if fmu_dir is None:
        fmu_dir = Path(tempfile.mkdtemp(prefix="bench_mill_"))
        build.build_all(fmu_dir, names=sorted(set(mill.stand_fmus()) | {"PidController"}))
    cases = {"a  plant + adaptive": lambda: loop(fmu_dir, "adaptive"),
             "b  stand, monitor AGC": lambda: stand(fmu_dir, "monitor"),
             "a' plant + PID": lambda: loop(fmu_dir, "pid"),
             "b' stand, monitor, PID": lambda: stand(fmu_dir, "monitor", "pid"),
             "c  stand, fixed force": lambda: stand(fmu_dir, "force")}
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
    a, a_pid = medians["a  plant + adaptive"], medians["a' plant + PID"]
    b, b_pid = medians["b  stand, monitor AGC"], medians["b' stand, monitor, PID"]
    print(f"ratio b/a = {b / a:.2f}, b'/a' = {b_pid / a_pid:.2f}, "
          f"c/a = {medians['c  stand, fixed force'] / a:.2f}")

if __name__ == "__main__":
    main()
