"""Sweep campaigns on a local Dask cluster: efficiency on 1 and 2 workers, and large campaigns
of the loop and of a coil with the client's memory.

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
3. **A coil.** ``--coil-scale`` samples (default 200) of the 20 s coil ``coil-30`` in the
   monitor mode (adaptive position controller, the default ranges: the mill's spread and the
   cylinder's model errors), run by ``orchestrator.studies.sweep_coil.campaign`` -- the code of
   ``agc-cosim sweep --scenario coil-30 --mode monitor`` -- on 2 workers, after a campaign of a
   tenth of that: the rate, a sample's time in its worker, the client's peak memory as in
   part 2, and the campaign's thickness 2 sigma percentiles.

Run: ``.venv/bin/python benchmarks/bench_sweep.py [--fmus DIR] [--samples 32] [--repeats 3]
[--scale 1000] [--coil-scale 200]`` (8 minutes here for parts 1 and 2 at a load average of 5 to
12 from other work, part 3 about as long; ``--samples 0``, ``--scale 0`` or ``--coil-scale 0``
skips a part).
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
from orchestrator.mill import coil as coils, stand as mill  # noqa: E402
from orchestrator.studies import sweep, sweep_cluster, sweep_coil  # noqa: E402
from orchestrator.studies.sweep_store import read_journal  # noqa: E402

SCENARIO, CONTROLLER = "step-up", "adaptive"
COIL, MODE = "coil-30", "monitor"
#: a thickness 2 sigma this large is a loop that ran away, not a spread [um]
RUNAWAY_UM = 5.0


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


def run_campaign(client, fmu_dir, folder, samples, seed=0, coil=False):
    """One campaign of ``samples`` of the loop (or of the coil) into ``folder``; its wall
    seconds, the median wall and CPU seconds of a sample in its worker, and the summary."""
    start = time.perf_counter()
    common = dict(seed=seed, fmu_dir=fmu_dir, output_dir=folder, client=client, progress=False,
                  plots=False, overwrite=True)
    if coil:
        summary = sweep_coil.campaign(COIL, MODE, samples, controller=CONTROLLER, **common)
    else:
        summary = sweep.campaign(SCENARIO, CONTROLLER, samples, **common)
    wall = time.perf_counter() - start
    if summary["failed"]:
        print(f"  {summary['failed']} samples failed: {summary['failures'][0]['example']}")
    table = read_journal(Path(folder) / "samples.csv",
                         {"sample": "int", "wall_s": "float", "cpu_s": "float"})
    return (wall, statistics.median(table["wall_s"].to_pylist()),
            statistics.median(table["cpu_s"].to_pylist()), summary)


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
                wall, sample_s, cpu_s, _ = run_campaign(client, fmu_dir, out / f"w{workers}",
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


def describe_coil(folder, summary):
    """What the coil campaign found: its headline, the percentiles of the headline figures,
    the parameters that drive them, and the mill moduli of the samples that ran away."""
    print(f"  {sweep_coil.headline(summary)}")
    for name in sweep_coil.HEADLINE:
        p = summary["percentiles"][name]
        top = ", ".join(f"{k} {v:+.2f}" for k, v in
                        list(summary["rank_correlations"][name].items())[:3])
        print(f"  {name}: p5 {p['p5']:.3g}, p50 {p['p50']:.3g}, p95 {p['p95']:.3g}, largest "
              f"{p['p100']:.3g}; rank correlations {top}")
    table = read_journal(Path(folder) / "samples.csv", {"sample": "int", "stand.M": "float",
                                                          "h_2sigma_um": "float", "status": "str"})
    ok = [r for r in table.to_pylist() if r["status"] == "ok"]
    model = coils.load(COIL).mill["M"]  # the gauge's M_model: the coil's mill
    for label, rows in (("above", [r for r in ok if r["h_2sigma_um"] > RUNAWAY_UM]),
                        ("at or below", [r for r in ok if r["h_2sigma_um"] <= RUNAWAY_UM])):
        if rows:
            ratios = [r["stand.M"] / model for r in rows]
            print(f"  {len(rows)} samples with a thickness 2 sigma {label} {RUNAWAY_UM:g} um: "
                  f"the mill's M from {min(ratios):.3f} to {max(ratios):.3f} x the gauge's "
                  "M_model")


def scale(fmu_dir, out, n, coil=False):
    what = f"samples of {COIL} ({MODE})" if coil else "samples"
    client, cluster = sweep_cluster.local(2)
    try:
        run_campaign(client, fmu_dir, out / "warm", 4, seed=99, coil=coil)
        for samples in (max(n // 10, 1), n):
            folder = out / f"scale-{'coil-' if coil else ''}{samples}"
            with PeakMemory() as memory:
                wall, sample_s, cpu_s, summary = run_campaign(client, fmu_dir, folder, samples,
                                                              coil=coil)
            size = (folder / "samples.parquet").stat().st_size
            print(f"{samples} {what} on 2 workers: {wall:.1f} s, {samples / wall:.2f} "
                  f"samples/s (a sample {sample_s:.2f} s in its worker, {cpu_s:.2f} s CPU); "
                  f"client peak memory +{memory.growth_mb:.1f} MB over its "
                  f"{memory.base / 2**20:.0f} MB; samples.parquet {size / 1024:.0f} kB")
            if coil:
                describe_coil(folder, summary)
    finally:
        client.close()
        cluster.close()


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--fmus", type=Path, default=None, help="folder with the built FMUs")
    parser.add_argument("--samples", type=int, default=32)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--scale", type=int, default=1000)
    parser.add_argument("--coil-scale", type=int, default=200)
    args = parser.parse_args()
    fmu_dir = args.fmus
    if fmu_dir is None:
        fmu_dir = Path(tempfile.mkdtemp(prefix="agc-bench-sweep-"))
        build.build_all(fmu_dir, names=sorted({build.PLANT, build.CONTROLLERS[CONTROLLER],
                                               *mill.stand_fmus(MODE, CONTROLLER)}))
    print(f"before: {machine()}")
    with tempfile.TemporaryDirectory(prefix="agc-bench-campaigns-") as out:
        if args.samples:
            efficiency(fmu_dir, Path(out), args.samples, args.repeats)
        if args.scale:
            scale(fmu_dir, Path(out), args.scale)
        if args.coil_scale:
            scale(fmu_dir, Path(out), args.coil_scale, coil=True)
    print(f"after: {machine()}")


if __name__ == "__main__":
    main()
