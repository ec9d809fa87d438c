"""Sweep campaigns on a local Dask cluster: efficiency on 1 and 2 workers, and a large campaign
with the client's memory.

Each sample is the 3 s step-up scenario with the adaptive controller at 1 ms on one parameter
set of the default model-error ranges, run by ``orchestrator.studies.sweep.campaign`` -- the
code of ``agc-cosim sweep``: the campaign's table on disk, a window of samples in flight, the
local cluster on TLS.

1. **Efficiency.** Per cluster size (1, then 2 worker processes): the cluster start-up, one
   warm-up campaign (every worker loads its FMUs), then ``--samples`` samples timed from the
   start of the campaign to its table and summary (median of ``--repeats``). Samples per second
   per worker, and the efficiency: that of 2 workers over that of 1 (1.0: perfect scaling).
   On a shared machine other processes take their share too, so it also prints the median
   seconds a sample took in its worker, the load average and the busiest other processes.
2. **Scale.** ``--scale`` samples (default 1000) on 2 workers into a campaign folder, after a
   campaign of a tenth of that: the rate, and the peak resident memory of this process (the
   client, and the local scheduler that runs in it) above what it held before each campaign,
   sampled every 50 ms. Bounded memory: the large campaign's peak is not ten times the small
   one's.

Run: ``.venv/bin/python benchmarks/bench_sweep.py [--fmus DIR] [--samples 32] [--repeats 3]
[--scale 1000]`` (8 minutes here at a load average of 5 to 12 from other work; ``--scale 0``
skips part 2: 1.5 minutes).
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from orchestrator import build  # noqa: E402
from orchestrator.studies import sweep, sweep_cluster  # noqa: E402
from orchestrator.studies.sweep_store import read_journal  # noqa: E402

SCENARIO, CONTROLLER = "step-up", "adaptive"


class PeakMemory:
    """The peak resident set size of this process above its size at the start, sampled."""

    def __init__(self, every: float = 0.05):
        import psutil

        self.process, self.every = psutil.Process(), every
        self.base = self.peak = self.process.memory_info().rss
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._sample, daemon=True)

    def _sample(self):
        while not self._stop.wait(self.every):
            self.peak = max(self.peak, self.process.memory_info().rss)

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join()
        self.peak = max(self.peak, self.process.memory_info().rss)

    @property
    def growth_mb(self) -> float:
        return (self.peak - self.base) / 2**20


def machine() -> str:
    """The load average and the processes, not this benchmark's, that used the most CPU over
    the last second."""
    import psutil

    load = " ".join(f"{x:.2f}" for x in os.getloadavg())
    mine = {os.getpid()} | {c.pid for c in psutil.Process().children(recursive=True)}
    others = [p for p in psutil.process_iter(["name"]) if p.pid not in mine]
    for p in others:
        try:
            p.cpu_percent(None)
        except psutil.Error:
            pass
    time.sleep(1.0)
    busy = []
    for p in others:
        try:
            busy.append((p.cpu_percent(None), p.info["name"]))
        except psutil.Error:
            pass
    top = [f"{name} {cpu:.0f} %" for cpu, name in sorted(busy, reverse=True) if cpu >= 5][:6]
    return (f"load average {load}; other processes over the last second: "
            f"{', '.join(top) or 'none above 5 % of a core'}")


def run_campaign(client, fmu_dir, folder, samples, seed=0):
    """One campaign of ``samples`` into ``folder``; its wall seconds, and the median wall and
    CPU seconds of a sample in its worker."""
    start = time.perf_counter()
    summary = sweep.campaign(SCENARIO, CONTROLLER, samples, seed=seed, fmu_dir=fmu_dir,
                             output_dir=folder, client=client, progress=False, plots=False,
                             overwrite=True)
    wall = time.perf_counter() - start
    if summary["failed"]:
        print(f"  {summary['failed']} samples failed: {summary['failures'][0]['example']}")
    table = read_journal(Path(folder) / "samples.csv",
                         {"sample": "int", "wall_s": "float", "cpu_s": "float"})
    return (wall, statistics.median(table["wall_s"].to_pylist()),
            statistics.median(table["cpu_s"].to_pylist()))


def efficiency(fmu_dir, out, samples, repeats) -> dict:
    rates = {}
    for workers in (1, 2):
        start = time.perf_counter()
        client, cluster = sweep_cluster.local(workers)
        started = time.perf_counter() - start
        try:
            run_campaign(client, fmu_dir, out / "warm", 2 * workers, seed=99)
            walls, inside, cpu = [], [], []
            for k in range(repeats):
                wall, sample_s, cpu_s = run_campaign(client, fmu_dir, out / f"w{workers}",
                                                     samples, k)
                walls.append(wall)
                inside.append(sample_s)
                cpu.append(cpu_s)
        finally:
            client.close()
            cluster.close()
        rate = samples / statistics.median(walls)
        rates[workers] = rate / workers, statistics.median(inside)
        print(f"{workers} worker{'s' if workers > 1 else ' '}: {rate:.2f} samples/s, "
              f"{rate / workers:.2f} per worker ({samples} samples, median of {repeats}; "
              f"a sample {statistics.median(inside):.3f} s in its worker, of which "
              f"{statistics.median(cpu):.3f} s CPU; the workers busy with samples "
              f"{100 * rate / workers * statistics.median(inside):.0f} % of the campaign; "
              f"cluster start {started:.1f} s)")
    (one, one_s), (two, two_s) = rates[1], rates[2]
    print(f"efficiency, samples/s per worker, 2 workers / 1 worker: {two / one:.2f} = "
          f"{(two * two_s) / (one * one_s):.2f} (how busy the campaign keeps its workers) x "
          f"{one_s / two_s:.2f} (a sample's time in its worker, 1 worker / 2: the machine's "
          "share)")
    return rates


def scale(fmu_dir, out, n):
    client, cluster = sweep_cluster.local(2)
    try:
        run_campaign(client, fmu_dir, out / "warm", 4, seed=99)
        for samples in (max(n // 10, 1), n):
            with PeakMemory() as memory:
                wall, _, _ = run_campaign(client, fmu_dir, out / f"scale-{samples}", samples)
            size = (out / f"scale-{samples}" / "samples.parquet").stat().st_size
            print(f"{samples} samples on 2 workers: {wall:.1f} s, {samples / wall:.2f} "
                  f"samples/s; client peak memory +{memory.growth_mb:.1f} MB over its "
                  f"{memory.base / 2**20:.0f} MB; samples.parquet {size / 1024:.0f} kB")
    finally:
        client.close()
        cluster.close()


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--fmus", type=Path, default=None, help="folder with the built FMUs")
    parser.add_argument("--samples", type=int, default=32)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--scale", type=int, default=1000)
    args = parser.parse_args()
    fmu_dir = args.fmus
    if fmu_dir is None:
        fmu_dir = Path(tempfile.mkdtemp(prefix="agc-bench-sweep-"))
        build.build_all(fmu_dir, names=[build.PLANT, build.CONTROLLERS[CONTROLLER]])
    print(f"before: {machine()}")
    with tempfile.TemporaryDirectory(prefix="agc-bench-campaigns-") as out:
        efficiency(fmu_dir, Path(out), args.samples, args.repeats)
        if args.scale:
            scale(fmu_dir, Path(out), args.scale)
    print(f"after: {machine()}")


if __name__ == "__main__":
    main()
