"""The mill around the cylinder: ``compare --scenario coil-...`` and ``agc-cosim mill-report``.

``compare_coil`` runs a coil of :data:`orchestrator.mill.coil.COILS` in the four modes, writes one CSV
per mode, ``metrics.md``/``metrics.json`` and a figure of thickness and porosity along the coil.
``mill-report`` writes ``docs/mill.md`` with those tables and figures for every coil, the
thickness-target change, the force loop's step response and the eccentricity trap.
"""
from __future__ import annotations

import json
import math
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from orchestrator.mill import coil as coils, stand as mill  # noqa: E402

COLUMNS = (("h_2sigma_um", "h dev. 2 sigma [um]", 3), ("h_max_um", "h dev. max [um]", 3),
           ("h_mean_um", "h mean dev. [um]", 3), ("eps_2sigma_pp", "porosity 2 sigma [pp]", 3),
           ("eps_max_pp", "porosity max dev. [pp]", 3), ("F_range_pct", "force range +- [%]", 2),
           ("F_max_dev_pct", "force max dev. [%]", 2))


def markdown(table: dict) -> str:
    lines = ["| mode | " + " | ".join(c[1] for c in COLUMNS) + " |",
             "|---|" + "---|" * len(COLUMNS)]
    for mode, row in table.items():
        lines.append(f"| {mode} | " + " | ".join(f"{row[k]:.{d}f}" for k, _, d in COLUMNS) + " |")
    return "\n".join(lines) + "\n"


def plot_coil(runs: dict, coil: dict, path, title="") -> Path:
    """Thickness and porosity deviation along the coil (strip position), one line per mode."""
    s = mill.setup(coil)
    fig, (ax_h, ax_e, ax_f) = plt.subplots(3, 1, sharex=True, figsize=(9, 8),
                                           constrained_layout=True)
    for i, (mode, result) in enumerate(runs.items()):
        x = result["stand.s_strip"]
        ax_h.plot(x, 1e6 * (result["stand.h"] - mill.target_at(coil, result.time)), lw=0.9,
                  color=f"C{i}", label=mode)
        ax_e.plot(x, 100 * (result["stand.eps"] - s["eps"]), lw=0.9, color=f"C{i}", label=mode)
        ax_f.plot(x, 1e-3 * result["stand.F"], lw=0.9, color=f"C{i}", label=mode)
    ax_h.set_ylabel("exit thickness - target [um]")
    ax_e.set_ylabel("porosity - set-up [pp]")
    ax_f.set_ylabel("roll force [kN]")
    ax_f.set_xlabel("strip position at the gap [m]")
    for ax in (ax_h, ax_e, ax_f):
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize="small", ncol=4)
    ax_h.set_title(title)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def compare_coil(fmu_dir, name: str, out: Path, coupling="gauss-seidel"):
    """Run coil ``name`` in every mode into ``out``; ``(table, runs, figure path)``."""
    coil = coils.COILS[name]
    out.mkdir(parents=True, exist_ok=True)
    runs, table = {}, {}
    for mode in coils.MODES:
        runs[mode] = mill.run_coil(fmu_dir, coil, mode, coupling=coupling)
        runs[mode].write_csv(out / f"{name}-{mode}.csv")
        table[mode] = mill.metrics(runs[mode], coil)
    figure = plot_coil(runs, coil, out / f"{name}.png", f"{name}: thickness, porosity and force along the coil")
    (out / "metrics.md").write_text(markdown(table))
    (out / "metrics.json").write_text(json.dumps(table, indent=2) + "\n")
    return table, runs, figure


def force_step(fmu_dir, coil: dict, folder: Path):
    """The force loop's response to a +5 % set-point step at 1 s on the quiet coil."""
    quiet = mill.quiet(coil)
    s = mill.setup(quiet)
    system = mill.stand_system(fmu_dir, quiet, "force")
    result = system.run(2.0, quiet["step_size"], inputs={"stand.v_strip": 0.5,
                                                          "force.F_ref": s["F"]},
                        events=[(0.5, "force.F_ref", 1.05 * s["F"])],
                        order=["force", "stand", "plant"])
    t, F = result.time, result["stand.F"]
    target = 1.05 * s["F"]
    after = t >= 0.5
    outside = np.nonzero(np.abs(F[after] - target) > 0.005 * s["F"])[0]
    settle = float(t[after][outside[-1] + 1] - 0.5) if len(outside) else 0.0
    overshoot = max(0.0, float(np.max(F[after]) - target) / s["F"] * 100)
    fig, ax = plt.subplots(figsize=(8, 3.5), constrained_layout=True)
    ax.plot(t, 1e-3 * F, label="roll force F")
    ax.plot(t, 1e-3 * result["force.F_d"], "k--", lw=1, label="shaped set-point F_d")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("force [kN]")
    ax.grid(True, alpha=0.3)
    ax.legend()
    path = folder / "mill-force-step.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return {"settle_0.5pct_s": settle, "overshoot_pct": overshoot}, path


def eccentricity_trap(fmu_dir, coil: dict) -> dict:
    """Thickness 2 sigma with eccentricity alone: held gap, gaugemeter, monitor without and with
    the eccentricity estimate."""
    only = {**coil, "stand": {**coil["stand"], "cw_amplitude": 0.0}}
    figures = {}
    for label, mode, extra in (("position", "position", {}), ("gaugemeter", "gaugemeter", {}),
                               ("monitor, no ecc. estimate", "monitor", {"ecc_comp": 0.0}),
                               ("monitor", "monitor", {})):
        system = mill.stand_system(fmu_dir, only, mode)
        system.components["gauge"].start_values.update(extra)
        inputs, events, functions = mill.run_inputs(only, mode)
        result = system.run(only["t_change"], only["step_size"], inputs=inputs, events=events,
                            input_functions=functions, order=["controller", "gauge", "stand",
                                                              "plant"])
        figures[label] = mill.metrics(result, {**only, "t_change": only["t_change"] + 1})
    return figures


def generate(fmu_dir, output: Path) -> None:
    figures_dir = output.parent / "figures"
    figures_dir.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    lines = ["# The mill around the cylinder: electrode, roll stand, gauge and force control", "",
             "Generated by `agc-cosim mill-report` (do not edit). Every run goes through the "
             "FMUs (AgcPlant, PidController, RollStand, GaugeController, ForceController) in the "
             "project's master, Gauss-Seidel, 1 ms. Steady-coil figures from `t_settle` to the "
             "target change; thickness deviation is `stand.h - h_target` (2 sigma around its "
             "mean, max of the magnitude), porosity against the set-up exit porosity.", ""]
    for name, coil in coils.COILS.items():
        table, runs, figure = compare_coil(fmu_dir, name, Path("results") / name)
        target = figures_dir / f"mill-{name}.png"
        target.write_bytes(figure.read_bytes())
        quiet = mill.quiet(coil)
        steps = {mode: mill.step_metrics(mill.run_coil(fmu_dir, quiet, mode), quiet)
                 for mode in ("position", "gaugemeter", "monitor")}
        lines += [f"## {name}", "", coil["description"] + ".", "", markdown(table),
                  f"![{name}](figures/{target.name})", "",
                  "Thickness-target change on the same coil without disturbances (within "
                  "0.1 um of the new target; limit two transport delays + 0.5 s):", "",
                  "| mode | settled after [s] | limit [s] | overshoot [um] |", "|---|---|---|---|"]
        for mode, m in steps.items():
            settle = "never" if math.isinf(m["settle_s"]) else f"{m['settle_s']:.3f}"
            lines.append(f"| {mode} | {settle} | {m['limit_s']:.2f} | {m['overshoot_um']:.3f} |")
        lines.append("")
    coil = coils.COILS["coil-30"]
    trap = eccentricity_trap(fmu_dir, coil)
    lines += ["## The eccentricity trap of gaugemeter AGC (coil-30, eccentricity alone)", "",
              "| mode | h dev. 2 sigma [um] | force range +- [%] |", "|---|---|---|"]
    lines += [f"| {k} | {v['h_2sigma_um']:.3f} | {v['F_range_pct']:.2f} |" for k, v in trap.items()]
    step, path = force_step(fmu_dir, coil, figures_dir)
    lines += ["", "## Fixed-force rolling: step response (+5 % set-point at 0.5 s)", "",
              f"Within 0.5 % of the new force after {step['settle_0.5pct_s']:.3f} s, overshoot "
              f"{step['overshoot_pct']:.3f} %. Rejection of the coating weight: see the `force` "
              "rows above (the force stays within the range shown while the coating weight "
              "varies by +-2 %).", "", f"![force step](figures/{path.name})", "",
              f"_{time.perf_counter() - start:.0f} s to generate._", ""]
    output.write_text("\n".join(lines))
