"""Figures of closed-loop runs, like the paper's Figures 5 and 6 (matplotlib, Agg backend).

Three panels over time, one colour per run: tracking (the raw set-point, the shaped reference
``x_d`` and each run's piston ``x``, mm), the tracking error ``|e| = |x - x_d|`` on a log scale
(um: a controller at 0.05 um and one at 4 um lie two decades apart, not on one flat line) and the
control input ``v`` (V).

A run whose error grows to a sizeable part of the move (:data:`OFF_RANGE` of the reference's
span) has left the loop's range. The position and input panels are scaled to the reference and
to the runs that track it, and grown to hold the runs that left as long as the others keep at
least 1/:data:`SQUEEZE` of the panel; beyond that a run that left is drawn clipped at the
panel's edge, thin and behind the others, with a triangle where it first leaves the view on each
side and its extreme values in the legend (a +-10 V chatter beside a 1.6 V command, a 3 mm drift
beside a 0.5 mm step). The log error panel draws every run whole: it says how far each one is
off.
"""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only: no display needed, safe in CI and worker processes
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

COLOURS = {"adaptive": "tab:red", "backstepping": "tab:blue", "pid": "tab:green"}
#: a run whose largest |x - x_d| exceeds this part of the reference's span has left the loop
OFF_RANGE = 0.2
#: the span of a reference that holds still, for :data:`OFF_RANGE` (m)
MIN_SPAN = 1e-4
#: the most decades the error panel shows below its top
ERROR_DECADES = 8
#: a run that would squeeze the others into less than 1/SQUEEZE of a panel is drawn clipped
SQUEEZE = 2.0
#: what a clipped run's legend entry says
OFF_SCALE = "off scale"


def off_range(runs: dict, plant: str = "plant", controller: str = "controller",
              x_ref=None) -> list[str]:
    """The labels of the runs of ``runs`` (``{label: Result}``) that have left the loop's range:
    their largest ``|x - x_d|`` is over :data:`OFF_RANGE` of the reference's span."""
    span = MIN_SPAN
    for result in runs.values():
        span = max(span, np.ptp(result[f"{controller}.x_d"]))
    if x_ref is not None:
        span = max(span, np.ptp(x_ref[1]))
    return [label for label, r in runs.items()
            if np.max(np.abs(r[f"{plant}.x"] - r[f"{controller}.x_d"])) > OFF_RANGE * span]


def draw_runs(runs: dict, title: str = "", x_ref=None, plant: str = "plant",
              controller: str = "controller", colours=None):
    """The three-panel figure of ``runs`` (``{label: Result}``), a matplotlib ``Figure``.

    ``x_ref``, if given, is ``(t, values)`` of the raw set-point, drawn dotted; ``colours``
    (``{label: colour}``) overrides :data:`COLOURS`.
    """
    fig, (ax_x, ax_e, ax_v) = plt.subplots(3, 1, sharex=True, figsize=(8, 9),
                                           constrained_layout=True)
    left = set(off_range(runs, plant, controller, x_ref))
    tracking = [label for label in runs if label not in left] or list(runs)
    colours = {label: (colours or {}).get(label, COLOURS.get(label, f"C{i}"))
               for i, label in enumerate(runs)}
    first = next(iter(runs.values()))
    references = [(first.time, 1e3 * first[f"{controller}.x_d"])]
    if x_ref is not None:
        ax_x.plot(x_ref[0], 1e3 * np.asarray(x_ref[1]), "k:", lw=1, label="x_ref (raw)")
        references.append((x_ref[0], 1e3 * np.asarray(x_ref[1], dtype=float)))
    ax_x.plot(*references[0], "k--", lw=1, label="x_d (shaped)")
    _panel(ax_x, {label: (r.time, 1e3 * r[f"{plant}.x"]) for label, r in runs.items()},
           colours, tracking, "mm", [y for _, y in references])
    _panel(ax_v, {label: (r.time, r[f"{controller}.v"]) for label, r in runs.items()},
           colours, tracking, "V", [np.zeros(1)])
    errors = {label: 1e6 * np.abs(r[f"{plant}.x"] - r[f"{controller}.x_d"])
              for label, r in runs.items()}
    low, high = _decades(errors.values())
    largest_first = sorted(runs, key=lambda label: -float(np.max(errors[label])))
    for label, r in runs.items():  # the smaller errors drawn over the larger
        ax_e.plot(r.time, np.maximum(errors[label], low), color=colours[label], lw=1,
                  label=label, zorder=2 + largest_first.index(label))
    ax_e.set_yscale("log")
    ax_e.set_ylim(low, high)
    ax_x.set_ylabel("position [mm]")
    ax_e.set_ylabel("error |x - x_d| [um]")
    ax_v.set_ylabel("control input v [V]")
    ax_v.set_xlabel("time [s]")
    for ax in (ax_x, ax_e, ax_v):
        ax.grid(True, which="major", alpha=0.3)
        ax.legend(loc="best", fontsize="small")
    if title:
        ax_x.set_title(title)
    return fig


def plot_runs(runs: dict, path, title: str = "", x_ref=None, plant: str = "plant",
              controller: str = "controller", colours=None) -> Path:
    """Write the figure of :func:`draw_runs` to ``path`` (PNG); the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig = draw_runs(runs, title, x_ref, plant, controller, colours)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _panel(ax, series: dict, colours: dict, tracking: list, unit: str, extra=()) -> None:
    """Draw ``series`` (``{label: (t, y)}``) on the linear axes ``ax``, scaled to the
    ``tracking`` runs and ``extra`` arrays; a run that would squeeze them into less than
    1/:data:`SQUEEZE` of the panel is drawn clipped, thin and behind, with a triangle where it
    first leaves the view and its extremes in its legend entry."""
    view = _view([series[label][1] for label in tracking] + list(extra))
    whole = _view([y for _, y in series.values()] + list(extra))
    if whole[1] - whole[0] <= SQUEEZE * (view[1] - view[0]):
        view = whole  # everything fits without flattening the runs that track
    for label, (t, y) in series.items():
        low, high = float(np.min(y)), float(np.max(y))
        if view[0] <= low and high <= view[1]:
            ax.plot(t, y, color=colours[label], lw=1.2, label=label, zorder=3)
            continue
        ax.plot(t, y, color=colours[label], lw=0.6, alpha=0.3, zorder=1,
                label=f"{label} ({OFF_SCALE}: {low:.3g} to {high:.3g} {unit})")
        for side, beyond, marker in ((1, y > view[1], "^"), (0, y < view[0], "v")):
            if beyond.any():  # where it first leaves the view on this side
                ax.plot([t[np.argmax(beyond)]], [view[side]], marker, color=colours[label],
                        ms=9, clip_on=False, zorder=4)
    ax.set_ylim(*view)


def _view(arrays, margin: float = 0.08) -> tuple[float, float]:
    """The limits that show all of ``arrays``, with ``margin`` of their span on each side."""
    low = min(float(np.min(a)) for a in arrays)
    high = max(float(np.max(a)) for a in arrays)
    pad = margin * (high - low) or max(abs(high), 1e-9) * margin
    return low - pad, high + pad


def _decades(errors) -> tuple[float, float]:
    """Log limits for the error panel: from a decade under the quietest run's median (its
    noise floor; a zero crossing dips below, to the bottom) to the decade over the largest
    error, at most :data:`ERROR_DECADES` decades."""
    errors = [np.asarray(e, dtype=float) for e in errors]
    peak = max(max(float(e.max()) for e in errors), 1e-12)
    quiet = min(float(np.median(e[len(e) // 2:])) for e in errors)
    high = 10 ** np.ceil(np.log10(peak))
    low = 10 ** (np.round(np.log10(max(quiet, 1e-300))) - 1)
    return min(max(low, high / 10 ** ERROR_DECADES), high / 100), high
