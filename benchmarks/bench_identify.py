"""What a commissioning fit costs and how well it finds the plant: the seed study.

For each seed a plant is drawn within +-30 % of nominal (``orchestrator.identify.synthetic``),
the five designed experiments (60 s of 1 kHz logs) are run on it through the plant FMU with its
realistic sensors (a 1.5 kN bias on the loaded log's load column), and the eleven parameters
are fitted from the nominal values with the FMU's own compiled physics; then the held-out closed
loop (load-step, adaptive controller) is predicted. Printed: the fit's wall time and
simulations (target: 60 s of logs in <= 60 s on this machine), per parameter the largest error
against its tolerance, the median reported 95 % interval (the Cramer-Rao bound of the
experiments) and how many true values fell inside their intervals (target >= 90 %), the held-out
RMS (target <= 2 um); what the fit would cost with the pure-Python core (its simulations timed
per sample, times the fit's count); and the compaction fit from 10 porosity points (+-0.5 pp)
over 20 seeds.

Run: ``.venv/bin/python benchmarks/bench_identify.py [--seeds 5] [--jobs 2]`` (a few minutes a
seed on a quiet machine).
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT)]

from fmu_plant import physics, stand as stand_model  # noqa: E402
from orchestrator.mill import coil  # noqa: E402
from orchestrator import build  # noqa: E402
from orchestrator.build.compile_core import Core  # noqa: E402
from orchestrator.identify import model, plant, stand, synthetic  # noqa: E402

TOLERANCE = {"b_r": 0.02, "b_l": 0.02, "m_r": 0.02, "m_l": 0.02, "F_c": 0.05, "F_s": 0.05,
             "sigma2": 0.10, "C_t": 0.10, "beta_e": 0.10, "m_c": 0.10, "v_s": None}
SIGMA_X = float(np.hypot(5e-8, 1e-7 / np.sqrt(12)))
SIGMA_P = 4e4


def build_fmus(out: Path, pure: bool) -> Path:
    names = [build.PLANT, build.CONTROLLERS["adaptive"]]
    with Core(pure_python=pure) as core:
        if core.reason and not pure:
            print(f"no compiled core here ({core.reason}): the study runs on the pure core")
        build.build_all(out, names=names, core=core)
        print(f"{'pure' if pure else 'compiled':8s}: {core.summary(build.PLANT)}")
    return out


def cpu_seconds() -> float:
    """CPU time of this process and of its finished children (the fit's workers)."""
    import resource

    own, children = (resource.getrusage(w) for w in (resource.RUSAGE_SELF,
                                                      resource.RUSAGE_CHILDREN))
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def per_sample(physics_module, logs, repeats: int = 3) -> float:
    """Median seconds per logged sample of one simulation of ``logs`` (this process)."""
    params = dict(physics.DEFAULTS)
    samples = sum(len(log) for log in logs)
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        for log in logs:
            model.simulate(physics_module.module, log.v, log.load, model.steady_dt(log), params,
                           model.initial_state(0.0, float(log.load[0]), params))
        times.append(time.perf_counter() - start)
    return statistics.median(times) / samples


def seed_study(fmu_dir: Path, seeds: int, jobs: int):
    physics_module = model.plant_physics(fmu_dir / f"{build.PLANT}.fmu")
    start = dict(physics.DEFAULTS)
    names = plant.parse_fit([",".join(synthetic.UNKNOWN)], start)
    rows = []
    for seed in range(seeds):
        truth = synthetic.draw_truth(seed)
        logs = synthetic.logs(fmu_dir, truth, seed, load_bias=1500.0)
        held = synthetic.held_out(fmu_dir, truth, seed)
        begin, cpu = time.perf_counter(), cpu_seconds()
        fitted = plant.identify(physics_module, logs, names, start, SIGMA_X, SIGMA_P, jobs=jobs)
        wall, cpu = time.perf_counter() - begin, cpu_seconds() - cpu
        r = fitted.result
        row = {"seed": seed, "wall": wall, "cpu": cpu, "simulations": r.evaluations,
               "samples": sum(len(log) for log in logs),
               "duration": sum(log.duration for log in logs),
               "chi2": r.chi2 / r.n_residuals, "verdicts": {n: r.verdict[n][0] for n in r.plant},
               "held_out": plant.predict(physics_module, fitted, [held])[0]["x_rms"]}
        for name in synthetic.UNKNOWN:
            i = r.index(name)
            low, high = r.interval(name)
            row[name] = (r.value[i] / truth[name] - 1, 1.959964 * r.std[i] / abs(r.value[i]),
                         bool(low <= truth[name] <= high))
        rows.append(row)
        print(f"seed {seed}: fit {wall:.1f} s wall, {cpu:.1f} s CPU (this process and its "
              f"workers; {r.evaluations} simulations of a log), "
              f"chi^2/N {row['chi2']:.4f}, held-out {row['held_out'] * 1e6:.3f} um RMS, "
              f"load average {os.getloadavg()[0]:.1f}", flush=True)
    return physics_module, rows


def compaction_study(fmu_dir: Path, seeds: int = 20) -> None:
    start = {**stand_model.DEFAULTS, **coil.electrode("graphite")}
    truth = {**start, "eps_min": 0.216, "gamma_c": 0.8e6}
    forces = np.geomspace(0.5, 6.0, 10) * start["gamma_c"] * truth["width"]
    points = stand.points_from_fmu(fmu_dir / "RollStand.fmu", stand.positions_for(forces, truth),
                                   {k: v for k, v in truth.items()
                                    if v != stand_model.DEFAULTS[k]})
    for label, draw, sigma in (("+-0.5 pp uniform", "uniform", 0.005 / np.sqrt(3)),
                               ("0.5 pp standard deviation", "normal", 0.005)):
        errors = {"eps_min": [], "gamma_c": []}
        inside, bounds = 0, {"eps_min": [], "gamma_c": []}
        for seed in range(seeds):
            rng = np.random.default_rng(seed)
            noise = rng.uniform(-0.005, 0.005, 10) if draw == "uniform" else \
                rng.normal(0.0, 0.005, 10)
            fitted = stand.compaction(points["q"], {"eps": points["eps"] + noise},
                                      {"eps": sigma}, start)
            bound = stand.cramer_rao(fitted)
            for name in errors:
                r = fitted.result
                errors[name].append(abs(r.value[r.index(name)] / truth[name] - 1))
                low, high = r.interval(name)
                inside += low <= truth[name] <= high
                bounds[name].append(bound[name])
        print(f"compaction, 10 points {label}, {seeds} seeds: " + "; ".join(
            f"{n} largest error {100 * max(e):.2f} % (within 5 % in "
            f"{sum(x < 0.05 for x in e)}/{seeds}), 95 % Cramer-Rao bound "
            f"{100 * statistics.median(bounds[n]):.2f} %" for n, e in errors.items())
            + f"; {inside}/{2 * seeds} true values inside their 95 % intervals")


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--no-pure", action="store_true", help="skip timing the pure core")
    args = parser.parse_args()
    load = os.getloadavg()[0]
    folder = Path(tempfile.mkdtemp(prefix="agc-bench-identify-"))
    compiled = build_fmus(folder / "compiled", pure=False)
    with Core() as core:
        build.build_all(compiled, names=["RollStand"], core=core)
    physics_module, rows = seed_study(compiled, args.seeds, args.jobs)
    print(f"\n{args.seeds} seeds, {rows[0]['duration']:.0f} s of 1 kHz logs each "
          f"({rows[0]['samples']} samples), the {physics_module.origin}, {args.jobs} jobs; "
          f"{os.cpu_count()} cores, load average {load:.1f} at the start")
    walls = [r["wall"] for r in rows]
    cpus = [r["cpu"] for r in rows]
    print(f"fit wall time: median {statistics.median(walls):.1f} s, max {max(walls):.1f} s "
          f"(target <= 60 s); CPU time median {statistics.median(cpus):.1f} s, i.e. "
          f"{statistics.median(cpus) / args.jobs:.1f} s of wall time on {args.jobs} idle cores; "
          f"simulations of a log: median {statistics.median(r['simulations'] for r in rows):.0f}")
    print(f"{'parameter':10s} {'tolerance':>9s} {'max |error|':>12s} {'median error':>13s} "
          f"{'median 95 % bound':>18s} {'true inside':>12s}")
    for name in synthetic.UNKNOWN:
        errors = [abs(r[name][0]) for r in rows]
        tol = TOLERANCE.get(name)
        print(f"{name:10s} {('%g %%' % (100 * tol)) if tol else '-':>9s} "
              f"{100 * max(errors):11.4f}% {100 * statistics.median(errors):12.4f}% "
              f"{100 * statistics.median(r[name][1] for r in rows):17.4f}% "
              f"{sum(r[name][2] for r in rows):>5d}/{len(rows)}")
    inside = sum(r[n][2] for r in rows for n in synthetic.UNKNOWN)
    total = len(rows) * len(synthetic.UNKNOWN)
    met = all(abs(r[n][0]) < TOLERANCE[n] for r in rows for n in synthetic.UNKNOWN
              if TOLERANCE.get(n))
    print(f"every tolerance met in every seed: {met}; true values inside the 95 % intervals: "
          f"{inside}/{total} ({100 * inside / total:.1f} %, target >= 90 %); all identified: "
          f"{all(v == 'identified' for r in rows for v in r['verdicts'].values())}")
    held = [r["held_out"] for r in rows]
    print(f"held-out closed loop (load-step, adaptive): position RMS median "
          f"{1e6 * statistics.median(held):.3f} um, max {1e6 * max(held):.3f} um (target <= 2 um)")
    if not args.no_pure:
        pure = build_fmus(folder / "pure", pure=True)
        pure_module = model.plant_physics(pure / f"{build.PLANT}.fmu")
        logs = synthetic.logs(compiled, synthetic.draw_truth(0), 0)
        c, p = per_sample(physics_module, logs), per_sample(pure_module, logs)
        sims = statistics.median(r["simulations"] for r in rows)
        mean_len = rows[0]["samples"] / len(logs)
        print(f"one simulated sample: compiled {1e6 * c:.2f} us, pure Python {1e6 * p:.2f} us "
              f"(x{p / c:.1f}); the median fit's {sims:.0f} simulations of ~{mean_len:.0f} "
              f"samples would cost {sims * mean_len * p / args.jobs:.0f} s with the pure core "
              f"on {args.jobs} jobs against {sims * mean_len * c / args.jobs:.0f} s compiled "
              f"(simulation alone)")
    compaction_study(compiled)


if __name__ == "__main__":
    main()
