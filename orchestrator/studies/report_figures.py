"""The figures of ``agc-cosim report`` (orchestrator.studies.report): the paper's Figures 5 and 6 and
the load step for the default and the paper gains, abs(e) on a log scale, and the adaptive
controller's estimates over a minute of steps.

One colour per controller and gain set in every figure (:func:`colour`): the adaptive family in
reds, backstepping in blues, the PID green; the sensor set is told by the panel, not the colour.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from orchestrator.studies.report_cases import SETTLE_BY

#: (controller, gain set) -> colour, the same in every figure of the report
PALETTE = {("adaptive", "default"): "tab:red", ("adaptive", "full_state"): "tab:orange",
           ("adaptive", "paper_structure"): "tab:pink", ("adaptive", "paper"): "tab:brown",
           ("backstepping", "default"): "tab:blue", ("backstepping", "paper"): "tab:cyan",
           ("pid", "default"): "tab:green", ("pid", "paper"): "tab:olive"}
#: the error figure's limits, um: from below the ideal sensors' floor to a lost loop
ERROR_LIMITS = (1e-5, 1e5)


def colour(config) -> str:
    """The colour of ``config`` (a :class:`~.report_cases.Config`) in the report's figures: a
    gain set equal to the default one is the default's colour (the same run)."""
    from orchestrator.experiment.loop import gain_set

    gains = config.gains
    if gain_set(config.controller, gains) == gain_set(config.controller, "default"):
        gains = "default"
    return PALETTE.get((config.controller, gains), "tab:gray")


def figures(results: dict, folder: Path) -> list[tuple[str, Path]]:
    """The paper's Figures 5 and 6 (and the load step) for the default and the paper gains,
    plus ``abs-error.png``: |e| on a log scale against the 1 um band, every step by sensor set."""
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
            picked = {(c.controller if not suffix else c.label): c for c in by_config if pick(c)}
            if picked:
                chosen = {label: by_config[c] for label, c in picked.items()}
                t = next(iter(chosen.values())).time
                path = plots.plot_runs(chosen, folder / f"{scenario}{suffix}.png",
                                       title=f"{scenario}: {s.description}",
                                       x_ref=(t, s.value_at("controller.x_ref", t)),
                                       colours={label: colour(c) for label, c in picked.items()})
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
        tint, label = f"C{i}", case.label
        truth = {name: physics.DEFAULTS[name] * dict(case.factors).get("break points", 1.0)
                 for name in ("b_r", "b_l")}
        axes[0].plot(r.time, r["controller.theta2_hat"] / r["controller.theta1_hat"],
                     color=tint, lw=1, label=f"b_r estimate, {label}")
        axes[0].plot(r.time, r["controller.theta4_hat"] / r["controller.theta3_hat"],
                     color=tint, lw=1, ls="-.", label=f"b_l estimate, {label}")
        for value in truth.values():
            axes[0].axhline(value, color=tint, ls=":", lw=0.8)
        axes[1].plot(r.time, r["controller.theta1_hat"], color=tint, lw=1,
                     label=f"m_r estimate, {label}")
        axes[1].plot(r.time, r["controller.theta3_hat"], color=tint, lw=1, ls="-.",
                     label=f"m_l estimate, {label}")
        axes[2].plot(r.time, r["controller.F_load_hat"] / 1e3, color=tint, lw=0.6,
                     alpha=0.7, label=f"F_load_hat, {label}")
    for value in (physics.DEFAULTS["m_r"], physics.DEFAULTS["m_l"]):
        axes[1].axhline(value, color="k", ls=":", lw=0.8)
    for sign in (1, -1):  # what friction alone holds at rest: the estimate's honest band
        axes[2].axhline(sign * physics.DEFAULTS["F_s"] / 1e3, color="k", ls=":", lw=0.8,
                        label="static friction +-F_s" if sign > 0 else None)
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

    fig = abs_error_figure(runs, steps)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def abs_error_figure(runs: dict, steps):
    """|e| on a log scale, one row per step of ``steps`` and one column per sensor set, so that
    each panel holds a few runs; one legend for the figure, one colour per controller and gain
    set. ``runs``: ``{scenario: {Config: Result}}``."""
    import matplotlib.pyplot as plt  # noqa: F401 - orchestrator.experiment.plots set the Agg backend

    sensor_sets = [s for s in ("realistic", "ideal")
                   if any(c.sensors == s for scenario in steps for c in runs[scenario])]
    fig, axes = plt.subplots(len(steps), len(sensor_sets), sharex=True, sharey=True,
                             figsize=(5.2 * len(sensor_sets), 3.3 * len(steps) + 1.1),
                             constrained_layout=True, squeeze=False)
    handles = {}
    for row, scenario in zip(axes, steps):
        for ax, sensors in zip(row, sensor_sets):
            errors = {}
            for c, r in runs[scenario].items():
                if c.sensors == sensors and all(r.data is not d for d, _ in errors.values()):
                    errors[c] = r.data, np.abs(r["plant.x"] - r["controller.x_d"]) * 1e6
            largest_first = sorted(errors, key=lambda c: -float(errors[c][1].max()))
            for c, (_, e) in errors.items():  # (a gain set equal to another: one run, drawn once)
                name = c.label.replace(" / realistic sensors", "")
                handles[name], = ax.semilogy(runs[scenario][c].time,
                                             np.clip(e, *ERROR_LIMITS), lw=0.9,
                                             color=colour(c), label=name,
                                             zorder=2 + largest_first.index(c))
            handles["1 um"] = ax.axhline(1.0, color="k", ls=":", lw=1, label="1 um")
            handles["the paper's settle time"] = ax.axvline(
                SETTLE_BY[scenario], color="k", ls="--", lw=0.8, label="the paper's settle time")
            ax.set_ylim(*ERROR_LIMITS)
            ax.set_title(f"{scenario}, {sensors} sensors", fontsize="medium")
            ax.grid(True, which="major", alpha=0.3)
        row[0].set_ylabel("|x - x_d| [um]")
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    order = [f"{c} / {g}" for c, g in PALETTE]  # by controller, then gain set; lines last
    names = sorted(handles, key=lambda n: (order.index(n.split(" (")[0])
                                           if n.split(" (")[0] in order else len(order), n))
    fig.legend([handles[n] for n in names], names, loc="outside lower center", ncol=4,
               fontsize="small")
    return fig
