"""Sweep throughput: samples per second on a local Dask cluster of 1 and of 2 worker processes.

Each sample is the 3 s step-up scenario with the adaptive controller at 1 ms on one parameter
set of the default model-error ranges (``orchestrator.studies.sweep``, the code of ``agc-cosim sweep``).
Per cluster size: the cluster start-up, a warm-up sample per worker (each loads its FMUs once),
then ``--samples`` samples timed from submission to the last result (median of ``--repeats``).
The ratio of the two rates is the scaling; on a shared 2-core machine other processes take their
share too, so the script also prints the CPU time the workers spent per sample.

Run: ``.venv/bin/python benchmarks/bench_sweep.py [--fmus DIR] [--samples 16] [--repeats 3]``.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from loops import sweep_rate  # noqa: E402
from orchestrator import build  # noqa: E402
from orchestrator.studies import sampling, sweep


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--fmus", type=Path, default=None, help="folder with the built FMUs")
    parser.add_argument("--samples", type=int, default=16)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    fmu_dir = args.fmus
    if fmu_dir is None:
        fmu_dir = Path(tempfile.mkdtemp(prefix="agc-bench-sweep-"))
        build.build_all(fmu_dir, names=[build.PLANT, build.CONTROLLERS["adaptive"]])
    job, blobs = sweep.make_job("step-up", "adaptive", fmu_dir)
    ranges = sampling.default_ranges(sampling.nominal_values(*(fmu_dir / n for n in job.fmu_names)))
    draws = sampling.draw(ranges, args.samples, "lhs", seed=0)
    results = {}
    for workers in (1, 2):
        results[workers] = r = sweep_rate(workers, job, blobs, draws, args.repeats)
        print(f"{workers} worker{'s' if workers > 1 else ' '}: {r['rate']:.2f} samples/s "
              f"({args.samples} samples of 3 s at 1 ms, median of {args.repeats}); one sample "
              f"{r['sample_s']:.3f} s in its worker; cluster start {r['start_s']:.1f} s")
    print(f"scaling 2 workers / 1 worker: {results[2]['rate'] / results[1]['rate']:.2f}")


if __name__ == "__main__":
    main()
