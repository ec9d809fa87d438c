"""orchestrator.experiment.plots: the comparison figure, as matplotlib draws it (Agg backend).

The runs are made up to the scale of the step-up with realistic sensors: the adaptive
controller within 0.05 um, the PID's 3.7 um peak, backstepping chattering at +-10 V and
drifting off the reference.
"""
import matplotlib
import numpy as np
import pytest

from orchestrator.experiment import plots
from orchestrator.master.results import Result

T = np.linspace(0.0, 3.0, 3001)
X_D = 5e-4 * (1 - np.exp(-10 * T))
SMOOTH_V = 0.25 + 1.4 * np.exp(-((T - 0.3) / 0.2) ** 2)


def run(x, v) -> Result:
    return Result(["time", "controller.v", "controller.x_d", "plant.x"],
                  np.column_stack([T, v, X_D, x]))


def step_runs(drift=3e-3):
    """adaptive, backstepping (drifting to ``drift`` m, chattering) and PID."""
    chatter = 10.0 * np.sign(np.sin(2 * np.pi * 400 * T))
    return {"adaptive": run(X_D + 5e-8 * np.sin(2 * np.pi * 37 * T), SMOOTH_V),
            "backstepping": run(drift * T / T[-1], chatter),
            "pid": run(X_D + 3.7e-6 * np.exp(-2 * T) * np.cos(9 * T), SMOOTH_V * 1.02)}


def panels(runs, **kwargs):
    fig = plots.draw_runs(runs, x_ref=(T, np.full_like(T, 5e-4)), **kwargs)
    ax_x, ax_e, ax_v = fig.axes
    lines = {ax: {line.get_label(): line for line in ax.get_lines()} for ax in fig.axes}
    return fig, ax_x, ax_e, ax_v, lines


def line_of(lines, label):
    """The line whose legend entry starts with ``label``."""
    found = [line for name, line in lines.items() if name.split(" (")[0] == label]
    assert len(found) == 1, list(lines)
    return found[0]


def markers(ax):
    return [line for line in ax.get_lines() if line.get_marker() in ("^", "v")]


def test_figure_of_three_runs_is_written(tmp_path):
    path = plots.plot_runs(step_runs(), tmp_path / "out" / "cmp.png", title="step-up",
                           x_ref=(T, np.full_like(T, 5e-4)))
    assert matplotlib.get_backend().lower() == "agg"
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000


def test_the_error_panel_is_log_abs_e_and_tells_adaptive_from_pid():
    fig, _, ax_e, _, lines = panels(step_runs())
    assert ax_e.get_yscale() == "log"
    low, high = ax_e.get_ylim()
    adaptive = line_of(lines[ax_e], "adaptive").get_ydata()
    pid = line_of(lines[ax_e], "pid").get_ydata()
    backstepping = line_of(lines[ax_e], "backstepping").get_ydata()
    assert np.max(adaptive) == pytest.approx(0.05, rel=0.01)  # um, |e| itself
    assert np.max(pid) == pytest.approx(3.7, rel=0.01)
    assert low < 0.01 and high >= np.max(backstepping) > 1e3  # every run whole, on one scale
    # two decades apart, where a linear axis up to 3 mm draws both as the zero line
    assert np.log10(np.max(pid) / np.max(adaptive)) > 1.8
    # the smaller errors drawn over the larger
    zorder = {label: line_of(lines[ax_e], label).get_zorder() for label in step_runs()}
    assert zorder["adaptive"] > zorder["pid"] > zorder["backstepping"]
    matplotlib.pyplot.close(fig)


def test_a_run_that_leaves_the_loop_is_clipped_marked_and_said():
    fig, ax_x, _, ax_v, lines = panels(step_runs(drift=3e-3))
    assert plots.off_range(step_runs()) == ["backstepping"]
    # the position and input panels keep the scale of the runs that track
    assert ax_x.get_ylim()[1] < 0.6 and ax_x.get_ylim()[0] > -0.1  # mm, not 3 mm
    assert ax_v.get_ylim()[1] < 2.0 and ax_v.get_ylim()[0] > -0.5  # V, not +-10 V
    for ax, unit, extremes in ((ax_x, "mm", "0 to 3 mm"), (ax_v, "V", "-10 to 10 V")):
        clipped = line_of(lines[ax], "backstepping")
        assert clipped.get_label() == f"backstepping ({plots.OFF_SCALE}: {extremes})", unit
        tracking = [line_of(lines[ax], c) for c in ("adaptive", "pid")]
        assert clipped.get_alpha() < 1 and all(clipped.get_zorder() < t.get_zorder()
                                              for t in tracking)
        assert all(t.get_label() in ("adaptive", "pid") for t in tracking)
    # a triangle where it first leaves the view: above in position, both sides in v
    (up,) = markers(ax_x)
    assert up.get_marker() == "^" and up.get_ydata()[0] == ax_x.get_ylim()[1]
    assert 0.5 < up.get_xdata()[0] < 0.6  # 3 mm over 3 s passes 0.54 mm at about 0.54 s
    assert {m.get_marker() for m in markers(ax_v)} == {"^", "v"}
    assert all(m.get_clip_on() is False for m in markers(ax_x) + markers(ax_v))
    matplotlib.pyplot.close(fig)


def test_a_drift_that_squeezes_nothing_is_drawn_whole():
    # drifting to 0.68 mm off a 0.5 mm step: the view grows a little, nothing is flattened
    fig, ax_x, _, ax_v, lines = panels(step_runs(drift=6.8e-4))
    assert ax_x.get_ylim()[1] > 0.68
    assert line_of(lines[ax_x], "backstepping").get_label() == "backstepping"
    assert not markers(ax_x)
    assert ax_v.get_ylim()[1] < 2.0 and markers(ax_v)  # its +-10 V chatter still would
    matplotlib.pyplot.close(fig)


def test_runs_that_all_leave_are_drawn_whole():
    runs = {"backstepping": step_runs()["backstepping"]}
    fig, ax_x, _, ax_v, lines = panels(runs)
    assert ax_x.get_ylim()[1] > 3.0 and ax_v.get_ylim() == pytest.approx((-11.6, 11.6))
    assert not markers(ax_x) and not markers(ax_v)
    assert all(plots.OFF_SCALE not in name for ax in fig.axes for name in lines[ax])
    matplotlib.pyplot.close(fig)


def test_colours_follow_the_controller_or_the_caller():
    fig, ax_x, _, _, lines = panels(step_runs(), colours={"pid": "tab:olive"})
    assert line_of(lines[ax_x], "adaptive").get_color() == plots.COLOURS["adaptive"]
    assert line_of(lines[ax_x], "pid").get_color() == "tab:olive"
    matplotlib.pyplot.close(fig)
