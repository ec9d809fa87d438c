"""The figures of ``agc-cosim report`` (orchestrator.studies.report): the paper's Figures 5 and 6 and
the load step for the default and the paper gains, abs(e) on a log scale, and the adaptive
controller's estimates over a minute of steps."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from orchestrator.studies.report_cases import SETTLE_BY


def figures(results: dict, folder: Path) -> list[tuple[str, Path]]:
    """The paper's Figures 5 and 6 (and the load step) for the default and the paper gains,
    plus ``abs-error.png``: |e| on a log scale against the 1 um band (plots.py has none)."""
    from orchestrator.experiment import plots, scenario as scenarios
    from orchestrator.master.results import Result

    folder.mkdir(parents=True, exist_ok=True)
    runs = {}
    for (c, k), out in results.items():
        if ("data" in out and not k.factors and c.coupling == "gauss-seidel"
                and k.scenario != "steps-60s"):
            runs.setdefault(k.scenario, {})[c] = Result(out["names"], out["data"])
    written = []
    for scenario, by_config in runs.items():
        s = scenarios.load(scenario)
        for suffix, pick in (("", lambda c: c.gains == "default" and c.sensors == "realistic"),
                             ("-paper", lambda c: c.gains != "default" and c.sensors == "ideal")):
            chosen = {(c.controller if not suffix else c.label): r
                      for c, r in by_config.items() if pick(c)}
            if chosen:
                t = next(iter(chosen.values())).time
                path = plots.plot_runs(chosen, folder / f"{scenario}{suffix}.png",
                                       title=f"{scenario}: {s.description}",
                                       x_ref=(t, s.value_at("controller.x_ref", t)))
                written.append((f"{scenario}, " + ("default gains, realistic sensors"
                                                   if not suffix else "paper gains"), path))
    steps = [s for s in ("step-up", "step-down") if s in runs]
    if steps:
        written.append(("abs e on a log scale", _abs_error(runs, steps, folder / "abs-error.png")))
    minute = {k: Result(out["names"], out["data"]) for (c, k), out in results.items()
              if k.scenario == "steps-60s" and "data" in out}
    if minute:
        written.insert(0, ("the adaptive controller's estimates over a minute of steps",
                           _estimates(minute, folder / "estimates.png")))
    return written


def _estimates(runs: dict, path) -> Path:
    """Dead-band estimates (break points, slopes) and the load estimate over time, with the
    plant's true values dashed, for each run of the minute of steps."""
    import matplotlib.pyplot as plt  # noqa: F401 - orchestrator.experiment.plots set the Agg backend

    from fmu_plant import physics

    fig, axes = plt.subplots(3, 1, sharex=True, figsize=(8, 8), constrained_layout=True)
    for i, (case, r) in enumerate(runs.items()):
        colour, label = f"C{i}", case.label
        truth = {name: physics.DEFAULTS[name] * dict(case.factors).get("break points", 1.0)
                 for name in ("b_r", "b_l")}
        axes[0].plot(r.time, r["controller.theta2_hat"] / r["controller.theta1_hat"],
                     color=colour, lw=1, label=f"b_r estimate, {label}")
        axes[0].plot(r.time, r["controller.theta4_hat"] / r["controller.theta3_hat"],
                     color=colour, lw=1, ls="-.", label=f"b_l estimate, {label}")
        for value in truth.values():
            axes[0].axhline(value, color=colour, ls=":", lw=0.8)
        axes[1].plot(r.time, r["controller.theta1_hat"], color=colour, lw=1,
                     label=f"m_r estimate, {label}")
        axes[1].plot(r.time, r["controller.theta3_hat"], color=colour, lw=1, ls="-.",
                     label=f"m_l estimate, {label}")
        axes[2].plot(r.time, r["controller.F_load_hat"] / 1e3, color=colour, lw=0.8,
                     label=f"F_load_hat, {label}")
    for value in (physics.DEFAULTS["m_r"], physics.DEFAULTS["m_l"]):
        axes[1].axhline(value, color="k", ls=":", lw=0.8)
    axes[0].set_ylabel("break point [V]")
    axes[0].set_title("dead-band learning (dotted: the plant's values); projection bound x4")
    axes[1].set_ylabel("slope [1]")
    axes[2].set_ylabel("load estimate [kN]")
    axes[2].set_title("load estimate (reported, not fed back): within the static friction "
                      "at rest, no load applied")
    axes[2].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="x-small", ncol=2, loc="upper right")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _abs_error(runs, steps, path) -> Path:
    import matplotlib.pyplot as plt  # noqa: F401 - orchestrator.experiment.plots set the Agg backend

    from orchestrator.experiment.plots import COLOURS

    fig, axes = plt.subplots(len(steps), 1, sharex=True, figsize=(8, 3.2 * len(steps)),
                             constrained_layout=True, squeeze=False)
    for ax, scenario in zip(axes[:, 0], steps):
        drawn = set()
        for i, (c, r) in enumerate(runs[scenario].items()):
            if id(r.data) in drawn:  # a gain set equal to another one: the same run
                continue
            drawn.add(id(r.data))
            e = np.abs(r["plant.x"] - r["controller.x_d"])
            ax.semilogy(r.time, np.maximum(e, 1e-12) * 1e6, lw=1, label=c.label,
                        color=COLOURS.get(c.controller) if c.gains == "default" else f"C{i + 3}")
        ax.axhline(1.0, color="k", ls=":", lw=1, label="1 um")
        ax.axvline(SETTLE_BY[scenario], color="k", ls="--", lw=0.8)
        ax.set_ylim(1e-5, 1e4)
        ax.set_ylabel("abs e [um]")
        ax.set_title(f"{scenario}: abs(x - x_d), paper's settle time dashed")
        ax.grid(True, which="major", alpha=0.3)
        ax.legend(fontsize="x-small", ncol=2, loc="upper right")
    axes[-1, 0].set_xlabel("time [s]")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


