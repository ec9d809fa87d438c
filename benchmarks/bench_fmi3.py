"""What FMI 3.0 costs against FMI 2.0: the step-up closed loop at 1 ms in the project's master.

Plant + adaptive controller, 1 s simulated, instances loaded once and reset between runs, the
four version pairs (2+2, 3+3, FMI 2 plant + FMI 3 controller, FMI 3 plant + FMI 2 controller)
interleaved in one process. Prints the median CPU and wall time of each, the ratio to 2+2, and
whether every recording equals the 2+2 one to the last bit; also the load time of one FMU of
each version (``Fmu()``, first instance after the extraction) and the build time of each set.

Run: ``.venv/bin/python benchmarks/bench_fmi3.py [--repeats 5]``.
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

import numpy as np  # noqa: E402

from orchestrator import build  # noqa: E402
from orchestrator.build import fmi3 as build_fmi3
from orchestrator.master.fmi import Fmu  # noqa: E402
from orchestrator.master.system import agc_system  # noqa: E402

CONTROLLER = build.CONTROLLERS["adaptive"]
PAIRS = {"2+2": ("2", "2"), "3+3": ("3", "3"), "2+3": ("2", "3"), "3+2": ("3", "2")}


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        folders = {"2": Path(tmp), "3": build_fmi3.output_folder(tmp)}
        for version in ("2", "3"):
            start = time.perf_counter()
            build.build_all(tmp, names=[build.PLANT, CONTROLLER], fmi=version)
            print(f"build FMI {version}.0 (plant + controller): "
                  f"{time.perf_counter() - start:.2f} s")
        for version, folder in folders.items():
            start = time.perf_counter()
            Fmu(folder / f"{build.PLANT}.fmu", f"load{version}").close()
            print(f"load FMI {version}.0 plant: {1e3 * (time.perf_counter() - start):.1f} ms")
        cpu = {k: [] for k in PAIRS}
        wall = {k: [] for k in PAIRS}
        same = {}
        reference = None
        instances = {}
        for label, (p, c) in PAIRS.items():
            instances[label] = {"plant": Fmu(folders[p] / f"{build.PLANT}.fmu", f"plant{label}"),
                                "controller": Fmu(folders[c] / f"{CONTROLLER}.fmu",
                                                  f"controller{label}")}
        for _ in range(args.repeats):
            for label, (p, c) in PAIRS.items():
                system = agc_system(folders[p] / f"{build.PLANT}.fmu",
                                    folders[c] / f"{CONTROLLER}.fmu")
                w, t = time.perf_counter(), time.process_time()
                result = system.run(1.0, 1e-3, inputs={"controller.x_ref": 5e-4},
                                    progress=False, instances=instances[label])
                cpu[label].append(time.process_time() - t)
                wall[label].append(time.perf_counter() - w)
                for fmu in instances[label].values():
                    fmu.reset()
                if reference is None:
                    reference = result.data
                same[label] = same.get(label, True) and np.array_equal(result.data, reference)
        base = statistics.median(cpu["2+2"])
        print(f"closed loop, 1 s at 1 ms, median of {args.repeats} interleaved runs:")
        for label in PAIRS:
            c, w = statistics.median(cpu[label]), statistics.median(wall[label])
            print(f"  plant+controller FMI {label}: cpu {c:.3f} s, wall {w:.3f} s, "
                  f"cpu ratio to 2+2 {c / base:.3f}, recording equal to 2+2: {same[label]}")
        for pair in instances.values():
            for fmu in pair.values():
                fmu.close()


if __name__ == "__main__":
    main()
