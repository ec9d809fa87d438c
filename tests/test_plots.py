"""orchestrator.experiment.plots: the comparison figure is written with the Agg backend."""
import matplotlib
import numpy as np

from orchestrator.experiment import plots
from orchestrator.master.results import Result


def fake(scale):
    t = np.linspace(0.0, 3.0, 301)
    x_d = 5e-4 * (1 - np.exp(-10 * t))
    data = np.column_stack([t, scale * np.exp(-t), x_d, x_d + scale * 1e-6 * np.sin(t)])
    return Result(["time", "controller.v", "controller.x_d", "plant.x"], data)


def test_figure_of_three_runs(tmp_path):
    runs = {"adaptive": fake(1.0), "backstepping": fake(2.0), "pid": fake(3.0)}
    t = runs["pid"].time
    path = plots.plot_runs(runs, tmp_path / "out" / "cmp.png", title="step-up",
                           x_ref=(t, np.full_like(t, 5e-4)))
    assert matplotlib.get_backend().lower() == "agg"
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000
