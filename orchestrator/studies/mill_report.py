"""The mill report, ``agc-cosim mill-report``: ``docs/mill.md`` and its figures.

Every figure comes from realistic sensors (the plant's encoder and transducer, the stand's
thickness gauge and load cell; :data:`SEEDS` of their noise, the worst reported) through the
FMUs in the project's master: each shipped coil in every fixed-gap mode with both position
controllers and in the force mode, the thickness-target change, the noise each sensor puts
into the gap, the eccentricity trap, how exact the mill modulus must be and the force loop's
step. The runs go to worker processes (:func:`orchestrator.studies.mill_compare.run_cases`).
"""
from __future__ import annotations

import math
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from fmu_plant import mill_sensors, sensors as plant_sensors
from orchestrator.mill import stand as mill
from orchestrator.studies import mill_figures
from orchestrator.studies.mill_compare import Case, run_cases

SEEDS = (1, 2, 3)
CONTROLLERS = ("adaptive", "pid")
FIXED_GAP = ("position", "gaugemeter", "monitor")
#: the sensors of the noise-transfer runs: each alone, then all (realistic values)
_REAL = mill_sensors.SENSOR_SETS["realistic"]
NOISE_CASES = {
    "ideal": {},
    "encoder and pressure transducer": {"plant": dict(plant_sensors.SENSOR_SETS["realistic"])},
    "thickness gauge": {"stand": {k: _REAL[k] for k in ("gauge_noise", "gauge_tau",
                                                         "gauge_quantum")}},
    "load cell": {"stand": {k: _REAL[k] for k in ("load_cell_noise", "load_cell_bandwidth")}},
    "all": {"plant": dict(plant_sensors.SENSOR_SETS["realistic"]), "stand": dict(_REAL)},
}
#: the mill's true modulus against the gauge controller's ``M_model`` (the coil's ``M``)
MODULUS_RATIOS = (0.90, 0.95, 1.00, 1.05, 1.10)
#: a force leaving its set-up by more than this [%] is a loop that ran away
RUNAWAY_PCT = 100.0
NOISE_FROM = 6.0   # the noise-transfer window starts once the monitor has learnt [s]
NOISE_STOP = 60.0  # and runs this long on the quiet coil at its first speed and target [s]


def worst(rows: list[dict]) -> dict:
    """The worst of each metric over the seeds' ``rows``: the largest in magnitude."""
    return {k: max((r[k] for r in rows), key=abs) for k in rows[0]} if rows else {}


def coil_cases(coil) -> list[Case]:
    """The seeds of every fixed-gap mode with both controllers, and of the force mode."""
    real = coil.with_options(sensors="realistic")
    cases = [Case(real, mode, mill.Options(controller=c, seed=s))
             for mode in FIXED_GAP for c in CONTROLLERS for s in SEEDS]
    cases += [Case(real, "force", mill.Options(seed=s)) for s in SEEDS]
    cases += [Case(real, "monitor", mill.Options(controller=c, seed=s), quiet=True)
              for c in CONTROLLERS for s in SEEDS]
    cases += [Case(coil.with_options(sensors="ideal"), "monitor", mill.Options(controller=c),
                   quiet=True) for c in CONTROLLERS]
    return cases


def noise_coil(coil):
    """``coil`` without disturbances, at its first speed and target for :data:`NOISE_STOP`."""
    return replace(coil.quiet(), stop_time=NOISE_STOP, target=coil.target[:1],
                   speed=coil.speed[:1], t_settle=NOISE_FROM, sensors="ideal")


def noise_cases(coil) -> list[Case]:
    """The quiet coil in the monitor mode, each sensor alone (seed 1), both controllers."""
    return [Case(noise_coil(coil), "monitor", mill.Options(controller=c, sets=sets, seed=1),
                 extra={"label": label})
            for c in CONTROLLERS for label, sets in NOISE_CASES.items()]


def trap_cases(coil) -> list[Case]:
    """Eccentricity alone (no coating-weight variation), realistic sensors, seed 1."""
    only = replace(coil.with_options(sensors="realistic"),
                   disturbances={**coil.disturbances, "cw_amplitude": 0.0})
    out = []
    for label, mode, sets in (("position", "position", {}), ("gaugemeter", "gaugemeter", {}),
                              ("monitor, no ecc. estimate", "monitor", {"gauge": {"ecc_comp": 0.0}}),
                              ("monitor", "monitor", {})):
        out.append(Case(only, mode, mill.Options(sets=sets, seed=1), extra={"label": label}))
    return out


def coil_section(coil, results: list[dict], figures: Path) -> tuple[list[str], dict]:
    """The section of one coil: its table, its figure, its target change; and its figures."""
    cases = coil_cases(coil)
    by = {}
    for case, out in zip(cases, results):
        key = (case.mode, case.options.controller if case.mode != "force" else "force", case.quiet)
        by.setdefault(key, []).append(out)
    table = {}
    for mode in FIXED_GAP:
        for c in CONTROLLERS:
            table[f"{mode}, {c}"] = worst([o["metrics"] for o in by[(mode, c, False)]])
    table["force"] = worst([o["metrics"] for o in by[("force", "force", False)]])
    steps = {c: [o["step"] for o in by[("monitor", c, True)][:len(SEEDS)]]
             for c in CONTROLLERS}
    ideal = {c: by[("monitor", c, True)][len(SEEDS)]["step"] for c in CONTROLLERS}
    seed1 = {f"{mode}, {c}": by[(mode, c, False)][0]["columns"]
             for mode, c in (("position", "adaptive"), ("monitor", "adaptive"),
                             ("monitor", "pid"))}
    seed1["force"] = by[("force", "force", False)][0]["columns"]
    figure = mill_figures.along_coil(seed1, coil, figures / f"mill-{coil.name}.png")
    from orchestrator.studies.mill_compare import markdown

    lines = [f"## {coil.name}", "", coil.description + ".", "",
             f"Electrode {coil.electrode_name}, mill {coil.mill_name}; worst of seeds "
             f"{', '.join(map(str, SEEDS))} in every column.", "",
             markdown(table, "mode, position controller"),
             f"![{coil.name}](figures/{figure.name})", "",
             "Thickness-target change on the same coil without disturbances, monitor AGC. The "
             "loop's own settling (ideal sensors: within 0.1 um of the new target for good) "
             "against the limit of two transport delays + 0.3 s; with realistic sensors the "
             "exit thickness keeps the noise the sensors leave (the noise transfer below), so "
             "what counts is what is left from the limit on: the mean deviation of the "
             f"thickness averaged over {mill.STEP_AVERAGE:g} s of strip, and its spread against "
             "the same length before the change (worst of the seeds):", "",
             "| position controller | settled, ideal sensors [s] | limit [s] | overshoot [um] "
             "| realistic: mean dev. after the limit [um] | spread after / before [um RMS] |",
             "|---|---|---|---|---|---|"]
    for c in CONTROLLERS:
        m = {k: max((step[k] for step in steps[c]), key=abs) for k in steps[c][0]}
        lines.append(f"| {c} | {_seconds(ideal[c]['settle_s'])} | {ideal[c]['limit_s']:.2f} | "
                     f"{m['overshoot_um']:.3f} | {m['mean_after_um']:.3f} | "
                     f"{m['rms_after_um']:.3f} / {m['rms_before_um']:.3f} |")
    lines.append("")
    track = {c: table[f"monitor, {c}"]["track_rms_um"] for c in CONTROLLERS}
    ratio = {c: table[f"monitor, {c}"]["h_2sigma_um"] / table[f"position, {c}"]["h_2sigma_um"]
             for c in CONTROLLERS}
    lines += [f"In the monitor mode the adaptive controller follows its reference to "
              f"{track['adaptive']:.3f} um RMS, the PID to {track['pid']:.3f} um; the exit "
              f"thickness 2 sigma is {ratio['adaptive']:.2f} of position-only with the adaptive "
              f"controller, {ratio['pid']:.2f} with the PID.", ""]
    summary = {"table": table, "steps": steps, "ideal_steps": ideal, "track_rms_um": track,
               "ratio": ratio}
    return lines, summary


def _seconds(value: float) -> str:
    return "never" if math.isinf(value) else f"{value:.2f}"


def noise_section(coil, results: list[dict], figures: Path) -> tuple[list[str], dict]:
    """What each sensor puts into the gap: the quiet coil's thickness spread, and its spectrum
    against the gauge's noise (the noise transfer)."""
    cases = noise_cases(coil)
    spread = {}
    columns = {}
    for case, out in zip(cases, results):
        t = out["columns"]["time"]
        inside = t >= NOISE_FROM
        h = out["columns"]["stand.h"][inside] - coil.h_target
        spread[(case.options.controller, case.extra["label"])] = 2e6 * float(np.std(h))
        columns[(case.options.controller, case.extra["label"])] = out["columns"]
    figure, gains = mill_figures.noise_transfer(columns, noise_coil(coil), NOISE_FROM,
                                                figures / "mill-noise-transfer.png")
    lines = ["## Noise transfer: what the sensors put into the gap", "",
             f"{coil.name} without disturbances at its first speed and target, monitor AGC, "
             f"from {NOISE_FROM:g} s (the monitor has learnt the springback by then) to "
             f"{NOISE_STOP:g} s: the spread of the exit thickness with each sensor alone at its "
             "realistic values (seed 1).", "",
             "| sensors | " + " | ".join(f"h dev. 2 sigma, {c} [um]" for c in CONTROLLERS) + " |",
             "|---|" + "---|" * len(CONTROLLERS)]
    for label in NOISE_CASES:
        lines.append(f"| {label} | " + " | ".join(f"{spread[(c, label)]:.3f}"
                                                   for c in CONTROLLERS) + " |")
    lines += ["", f"![noise transfer](figures/{figure.name})", "",
              "The gain from each sensor's noise to the exit thickness (adaptive controller; "
              "the ideal run's thickness taken off, Welch spectra). The gauge's noise reaches "
              "the gap only through the monitor's slow estimates, attenuated at every frequency "
              f"(largest gain {gains['thickness gauge']:.2f}, at the lowest frequencies). The "
              "load cell's error passes on in full below the gaugemeter loop's bandwidth (a "
              "gaugemeter cannot tell a force reading's error from a change of the gap) and is "
              "attenuated above it; near 1/(2 tau), where the gauge sees it again half a period "
              "late, the monitor adds its delayed copy (largest gain "
              f"{gains['load cell']:.2f}, at the lowest frequencies). That is the price of the "
              "gaugemeter's speed, and why the gauge loop runs no faster than the load cell "
              "allows (`orchestrator/mill/stand.py`).", ""]
    return lines, {"spread": spread, "gains": gains}


def modulus_cases(coil) -> list[Case]:
    """The monitor mode (adaptive, realistic sensors, seed 1) on mills of
    :data:`MODULUS_RATIOS` times the modulus the gauge controller models."""
    real = coil.with_options(sensors="realistic")
    M = coil.stand_params()["M"]
    return [Case(real, "monitor", mill.Options(sets={"stand": {"M": ratio * M}}, seed=1),
                 extra={"ratio": ratio}) for ratio in MODULUS_RATIOS]


def modulus_section(coil, results: list[dict]) -> list[str]:
    lines = [f"## How exact the mill modulus must be ({coil.name}, monitor AGC)", "",
             "The gauge controller reads the mill's stretch as `F_m / M_model`, `M_model` the "
             "mill file's `M`; here the mill itself is softer or stiffer than that (adaptive "
             "position controller, realistic sensors, seed 1):", "",
             "| mill modulus / M_model | h dev. 2 sigma [um] | force range +- [%] | "
             "force max dev. [%] |", "|---|---|---|---|"]
    away = []
    for case, out in zip(modulus_cases(coil), results):
        m = out["metrics"]
        lines.append(f"| {case.extra['ratio']:.2f} | {m['h_2sigma_um']:.3f} | "
                     f"{m['F_range_pct']:.2f} | {m['F_max_dev_pct']:.2f} |")
        if m["F_max_dev_pct"] > RUNAWAY_PCT:
            away.append(case.extra["ratio"])
    verdict = (f"at {min(away):.2f} times its model the loop runs away (the force leaves its "
               f"set-up by more than {RUNAWAY_PCT:.0f} %)" if away else
               "no loop runs away on these mills")
    return lines + ["", "A softer mill than its model is under-compensated: the force changes "
                    "of the coating weight pass on to the strip in part. A stiffer one is "
                    "over-compensated: the gaugemeter takes the strip for thicker than it is "
                    "and closes the gap, the strip stiffens under the larger force, and "
                    f"{verdict}. The kiss test (`agc-cosim identify stand --kiss`, "
                    "docs/commissioning.md) gives the modulus to put in the mill file.", ""]


def trap_section(coil, results: list[dict]) -> list[str]:
    lines = [f"## The eccentricity trap of gaugemeter AGC ({coil.name}, eccentricity alone)", "",
             "| mode | h dev. 2 sigma [um] | force range +- [%] |", "|---|---|---|"]
    for case, out in zip(trap_cases(coil), results):
        m = out["metrics"]
        lines.append(f"| {case.extra['label']} | {m['h_2sigma_um']:.3f} | "
                     f"{m['F_range_pct']:.2f} |")
    return lines + [""]


def generate(fmu_dir, output: Path, jobs: int = 2, coils=None) -> dict:
    """Write the report into ``output`` (figures beside it) on ``coils`` (default: the shipped
    ones; the first also gives the noise, trap and force-step sections); its figures."""
    from orchestrator.mill import coil as coil_files

    output = Path(output)
    figures = output.parent / "figures"
    figures.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    shipped = list(coils) if coils else [coil_files.load(n) for n in coil_files.coil_names()]
    first = shipped[0]
    plan = [(coil, coil_cases(coil)) for coil in shipped]
    everything = [case for _, cases in plan for case in cases] + noise_cases(first) \
        + trap_cases(first) + modulus_cases(first)
    results = run_cases(fmu_dir, everything, jobs)
    lines = ["# The mill around the cylinder: electrode, roll stand, gauge and force control", "",
             "Generated by `agc-cosim mill-report` (do not edit). Every run goes through the "
             "FMUs in the project's master (Gauss-Seidel, 1 ms) with realistic sensors: the "
             "plant's encoder (0.1 um, 0.05 um of noise) and pressure transducer (40 kPa), the "
             "stand's thickness gauge (0.2 um at 20 ms of averaging, 0.1 um resolution) and "
             "load cell (0.1 % of 1 MN at 100 Hz). Steady-coil figures from `t_settle` to the "
             "target change; thickness deviation is `stand.h - h_target` (2 sigma around its "
             "mean, max of the magnitude), porosity against the set-up exit porosity.", ""]
    report = {}
    k = 0
    for coil, cases in plan:
        section, report[coil.name] = coil_section(coil, results[k:k + len(cases)], figures)
        lines += section
        k += len(cases)
    lines += ["## What the paper's controller is worth for thickness", "",
              "| coil | monitor AGC, adaptive [um] | monitor AGC, PID [um] | position only [um] "
              "| adaptive / position only |", "|---|---|---|---|---|"]
    for coil in shipped:
        t = report[coil.name]["table"]
        lines.append(f"| {coil.name} | {t['monitor, adaptive']['h_2sigma_um']:.3f} | "
                     f"{t['monitor, pid']['h_2sigma_um']:.3f} | "
                     f"{t['position, adaptive']['h_2sigma_um']:.3f} | "
                     f"{report[coil.name]['ratio']['adaptive']:.2f} |")
    lines += ["", "Exit thickness 2 sigma, worst of the seeds. The adaptive controller's "
              "feedforward, told the roll force and the gap's stiffness, follows its reference "
              "closely enough for a gauge loop twice as fast as the PID allows (Ki_gm 25 "
              "against 12 1/s at more phase margin: `orchestrator/mill/stand.py` derives both, "
              "and why the load cell's noise asks for no faster), and the faster gaugemeter "
              "rejects more of the coating weight. With the "
              "gap held (position only) the strip sets the thickness and both controllers give "
              "the same; the gaugemeter alone cannot see the eccentricity, so both run it at "
              "12 1/s.", ""]
    n_noise = len(noise_cases(first))
    section, report["noise"] = noise_section(first, results[k:k + n_noise], figures)
    lines += section
    k += n_noise
    n_trap = len(trap_cases(first))
    lines += trap_section(first, results[k:k + n_trap])
    k += n_trap
    lines += modulus_section(first, results[k:])
    step, path = mill_figures.force_step(fmu_dir, first, figures)
    report["force_step"] = step
    lines += ["## Fixed-force rolling: step response (+5 % set-point at 0.5 s)", "",
              f"{first.name} without disturbances, realistic sensors: within 0.5 % of the new "
              f"force after {step['settle_0.5pct_s']:.3f} s, overshoot "
              f"{step['overshoot_pct']:.3f} %. Rejection of the coating weight: the `force` rows "
              "above.", "", f"![force step](figures/{path.name})", "",
              f"_{len(everything) + 1} runs, {time.perf_counter() - start:.0f} s to generate._",
              ""]
    output.write_text("\n".join(lines))
    return report
