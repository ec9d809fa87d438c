"""orchestrator.studies.report_figures: the report's figures, from made-up runs of the report's
configurations (the report itself runs in tests/test_report.py)."""
import matplotlib.pyplot as plt
import numpy as np

from orchestrator.experiment import plots
from orchestrator.studies import report_figures
from orchestrator.studies.report_cases import Case, Config

T = np.linspace(0.0, 3.0, 3001)
X_D = 5e-4 * (1 - np.exp(-10 * T))
#: peak |e| of each configuration's run, m
PEAKS = {Config("adaptive", "default", sensors="realistic"): 5e-8,
         Config("backstepping", "default", sensors="realistic"): 3e-4,
         Config("pid", "default", sensors="realistic"): 3.7e-6,
         Config("adaptive", "default"): 1e-9,
         Config("pid", "default"): 3.5e-6,
         Config("adaptive", "paper"): 1.8e-3,
         Config("backstepping", "paper"): 5e-4,
         Config("pid", "paper"): 3.5e-6}   # the PID's paper gains are its default ones


def outcome(peak):
    x = X_D + peak * np.exp(-T) * np.cos(7 * T)
    v = 0.25 + 1.4 * np.exp(-((T - 0.3) / 0.2) ** 2)
    return {"names": ["time", "plant.x", "controller.x_d", "controller.v"],
            "data": np.column_stack([T, x, X_D, v])}


def results():
    """``{(Config, Case): outcome}`` as the report has them: an equal gain set, one run."""
    out = {}
    for scenario in ("step-up", "step-down"):
        runs = {c: outcome(p) for c, p in PEAKS.items()}
        runs[Config("pid", "paper")] = runs[Config("pid", "default")]
        out.update({(c, Case(scenario)): o for c, o in runs.items()})
    return out


def test_one_colour_per_controller_and_gain_set():
    assert report_figures.colour(Config("adaptive", "default")) == plots.COLOURS["adaptive"]
    assert report_figures.colour(Config("pid", "default")) == plots.COLOURS["pid"]
    # the same run, the same colour: the PID's paper gains are its default gains
    assert report_figures.colour(Config("pid", "paper")) == plots.COLOURS["pid"]
    family = {c: report_figures.colour(c) for c in PEAKS if c.gains != "default"}
    assert len(set(family.values()) | set(plots.COLOURS.values())) == 5


def test_the_figures_are_written_with_the_report_colours(tmp_path, monkeypatch):
    drawn = {}
    real = plots.plot_runs

    def spy(runs, path, **kwargs):
        drawn[path.name] = kwargs["colours"]
        return real(runs, path, **kwargs)

    monkeypatch.setattr(plots, "plot_runs", spy)
    written = report_figures.figures(results(), tmp_path)
    names = [path.name for _, path in written]
    assert names == ["step-up.png", "step-up-paper.png", "step-down.png", "step-down-paper.png",
                     "abs-error.png"]
    assert all((tmp_path / n).read_bytes()[:4] == b"\x89PNG" for n in names)
    assert drawn["step-up.png"] == {"adaptive": "tab:red", "backstepping": "tab:blue",
                                    "pid": "tab:green"}
    paper = drawn["step-up-paper.png"]
    assert paper["pid / paper (= default)"] == "tab:green"
    assert paper["adaptive / paper"] != paper["backstepping / paper"]


def test_the_error_figure_is_a_grid_of_steps_by_sensor_sets_on_a_log_scale():
    from orchestrator.master.results import Result

    runs = {}
    for (c, k), o in results().items():
        runs.setdefault(k.scenario, {})[c] = Result(o["names"], o["data"])
    fig = report_figures.abs_error_figure(runs, ["step-up", "step-down"])
    axes = fig.axes
    assert [ax.get_title() for ax in axes] == [
        "step-up, realistic sensors", "step-up, ideal sensors",
        "step-down, realistic sensors", "step-down, ideal sensors"]
    assert all(ax.get_yscale() == "log" for ax in axes)
    assert axes[0].get_ylim() == report_figures.ERROR_LIMITS
    realistic = {line.get_label(): line for line in axes[0].get_lines()}
    ideal = {line.get_label(): line for line in axes[1].get_lines()}
    assert {"adaptive / default", "backstepping / default", "pid / default"} <= set(realistic)
    assert "adaptive / paper" not in realistic  # the paper's gain sets ran with ideal sensors
    # the PID's paper gains are its default run: drawn once
    assert "pid / default" in ideal and not [n for n in ideal if n.startswith("pid / paper")]
    assert realistic["adaptive / default"].get_color() == plots.COLOURS["adaptive"]
    assert ideal["adaptive / default"].get_color() == plots.COLOURS["adaptive"]
    peak = {n: np.max(line.get_ydata()) for n, line in realistic.items()
            if n in ("adaptive / default", "pid / default")}
    assert peak["adaptive / default"] < 0.1 < 1 < peak["pid / default"]  # um
    assert realistic["adaptive / default"].get_zorder() > realistic["pid / default"].get_zorder()
    (legend,) = fig.legends
    entries = [t.get_text() for t in legend.get_texts()]
    assert entries[:2] == ["adaptive / default", "adaptive / paper"]
    assert entries[-2:] == ["1 um", "the paper's settle time"] and len(set(entries)) == len(entries)
    plt.close(fig)
