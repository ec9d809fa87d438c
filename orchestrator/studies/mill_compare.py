"""A coil in the four modes of the stand, side by side: ``agc-cosim compare --scenario COIL``.

:func:`compare_coil` runs a coil (:class:`orchestrator.mill.coil.Coil`, shipped or the user's
own file) in every mode of :data:`orchestrator.mill.coil.MODES` with one position controller,
writes one CSV per mode, ``metrics.md``/``metrics.json`` and a figure of thickness, porosity
and force along the coil. :func:`run_cases` runs many such runs in worker processes (the mill
report's), each returning its metrics and the columns a figure needs.
"""
from __future__ import annotations

import json
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field, replace
from multiprocessing import get_context
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from orchestrator.mill import coil as coils, stand as mill  # noqa: E402
from orchestrator.mill.coil import Coil  # noqa: E402

COLUMNS = (("h_2sigma_um", "h dev. 2 sigma [um]", 3), ("h_max_um", "h dev. max [um]", 3),
           ("h_mean_um", "h mean dev. [um]", 3), ("eps_2sigma_pp", "porosity 2 sigma [pp]", 3),
           ("eps_max_pp", "porosity max dev. [pp]", 3), ("F_range_pct", "force range +- [%]", 2),
           ("F_max_dev_pct", "force max dev. [%]", 2))
#: what a run hands back besides its metrics: the signals the figures draw
KEPT = ("time", "stand.s_strip", "stand.h", "stand.eps", "stand.F", "stand.F_m", "stand.h_gauge_m",
        "stand.h_gauge", "stand.tau_gauge")


def markdown(table: dict, label: str = "mode") -> str:
    """The metrics table, one row per key of ``table``."""
    lines = [f"| {label} | " + " | ".join(c[1] for c in COLUMNS) + " |",
             "|---|" + "---|" * len(COLUMNS)]
    for key, row in table.items():
        lines.append(f"| {key} | " + " | ".join(f"{row[k]:.{d}f}" for k, _, d in COLUMNS) + " |")
    return "\n".join(lines) + "\n"


def plot_coil(runs: dict, coil: Coil, path, title="") -> Path:
    """Thickness, porosity and force along the coil (strip position), one line per run."""
    s = mill.setup(coil)
    fig, (ax_h, ax_e, ax_f) = plt.subplots(3, 1, sharex=True, figsize=(9, 8),
                                           constrained_layout=True)
    for i, (label, result) in enumerate(runs.items()):
        x = result["stand.s_strip"]
        ax_h.plot(x, 1e6 * (result["stand.h"] - mill.target_at(coil, result["time"])), lw=0.8,
                  color=f"C{i}", label=label)
        ax_e.plot(x, 100 * (result["stand.eps"] - s["eps"]), lw=0.8, color=f"C{i}", label=label)
        ax_f.plot(x, 1e-3 * result["stand.F"], lw=0.8, color=f"C{i}", label=label)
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


def compare_coil(fmu_dir, coil: Coil, out: Path, coupling: str = "gauss-seidel",
                 options: mill.Options = mill.Options()):
    """Run ``coil`` in every mode into ``out``; ``(table, runs, figure path)``."""
    out.mkdir(parents=True, exist_ok=True)
    runs, table = {}, {}
    for mode in coils.MODES:
        result = mill.run_coil(fmu_dir, coil, mode, coupling=coupling, options=options)
        result.write_csv(out / f"{coil.name}-{mode}.csv")
        runs[mode] = result
        table[mode] = mill.metrics(result, coil)
    sensors = coil.sensors or "ideal"
    figure = plot_coil(runs, coil, out / f"{coil.name}.png",
                       f"{coil.name}, {options.controller} position controller, {sensors} "
                       "sensors: thickness, porosity and force along the coil")
    (out / "metrics.md").write_text(markdown(table))
    (out / "metrics.json").write_text(json.dumps(table, indent=2) + "\n")
    return table, runs, figure


@dataclass(frozen=True)
class Case:
    """One run of the mill report: a coil in a mode, with its options."""

    coil: Coil
    mode: str
    options: mill.Options = mill.Options()
    quiet: bool = False          # without coating-weight variation and eccentricity
    keep: tuple = KEPT           # the columns handed back
    extra: dict = field(default_factory=dict)   # a label's own data, handed back as it is


def run_case(fmu_dir, case: Case) -> dict:
    """``{"metrics", "step", "columns"}`` of one :class:`Case` (in a worker process)."""
    coil = case.coil.quiet() if case.quiet else case.coil
    result = mill.run_coil(fmu_dir, coil, case.mode, options=case.options, progress=False)
    out = {"metrics": mill.metrics(result, coil),
           "columns": {name: np.array(result[name]) if name != "time" else
                       np.array(result.time) for name in case.keep if name == "time"
                       or name in result}}
    if len(coil.target) > 1 and coil.t_change < coil.stop_time:
        out["step"] = mill.step_metrics(result, coil)
    if "controller.x_d" in result:   # how closely the position loop follows its reference
        inside = mill.window(coil, result.time)
        track = (result["plant.x"] - result["controller.x_d"])[inside]
        out["metrics"]["track_rms_um"] = 1e6 * float(np.sqrt(np.mean(track ** 2)))
    return out


def run_cases(fmu_dir, cases, jobs: int = 2) -> list[dict]:
    """:func:`run_case` of every case, in ``jobs`` worker processes (in order)."""
    cases = list(cases)
    if jobs <= 1 or len(cases) <= 1:
        return [run_case(fmu_dir, case) for case in cases]
    with ProcessPoolExecutor(jobs, mp_context=get_context("spawn")) as pool:
        return list(pool.map(run_case, [fmu_dir] * len(cases), cases))


def with_sensors(case: Case, sensors: str | None, seed: int | None) -> Case:
    """``case`` with the coil's sensor set and the seed of the noise."""
    return replace(case, coil=case.coil.with_options(sensors=sensors),
                   options=replace(case.options, seed=seed))
