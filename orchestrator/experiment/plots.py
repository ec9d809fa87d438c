"""Figures of closed-loop runs, like the paper's Figures 5 and 6 (matplotlib, Agg backend).

Three panels over time: tracking (reference ``x_d`` and piston ``x``, mm), tracking error
``e = x - x_d`` (um, from the same rows) and the control input ``v`` (V); one colour per run.
"""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only: no display needed, safe in CI and worker processes
import matplotlib.pyplot as plt  # noqa: E402

COLOURS = {"adaptive": "tab:red", "backstepping": "tab:blue", "pid": "tab:green"}


def plot_runs(runs: dict, path, title: str = "", x_ref=None, plant: str = "plant",
              controller: str = "controller") -> Path:
    """Write the three-panel figure of ``runs`` (``{label: Result}``) to ``path``.

    ``x_ref``, if given, is ``(t, values)`` of the raw set-point, drawn dashed.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, (ax_x, ax_e, ax_v) = plt.subplots(3, 1, sharex=True, figsize=(8, 9),
                                           constrained_layout=True)
    if x_ref is not None:
        ax_x.plot(x_ref[0], 1e3 * x_ref[1], "k:", lw=1, label="x_ref (raw)")
    for i, (label, result) in enumerate(runs.items()):
        colour = COLOURS.get(label, f"C{i}")
        t = result.time
        x, x_d = result[f"{plant}.x"], result[f"{controller}.x_d"]
        if i == 0:
            ax_x.plot(t, 1e3 * x_d, "k--", lw=1, label="x_d (shaped)")
        ax_x.plot(t, 1e3 * x, color=colour, lw=1.2, label=label)
        ax_e.plot(t, 1e6 * (x - x_d), color=colour, lw=1, label=label)
        ax_v.plot(t, result[f"{controller}.v"], color=colour, lw=1, label=label)
    ax_x.set_ylabel("position [mm]")
    ax_e.set_ylabel("error x - x_d [um]")
    ax_v.set_ylabel("control input v [V]")
    ax_v.set_xlabel("time [s]")
    for ax in (ax_x, ax_e, ax_v):
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize="small")
    if title:
        ax_x.set_title(title)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
