"""orchestrator.mill.stand: the stand system's wiring, its couplings and the coil metrics."""
import math

import numpy as np
import pytest

from conftest import require_fmu
from orchestrator.mill import coil, stand as mill
from orchestrator.master.fmi import CosimError
from orchestrator.master.results import Result

COIL = coil.COILS["coil-30"]


def test_unknown_mode_is_refused(tmp_path):
    with pytest.raises(CosimError, match="unknown mode"):
        mill.stand_system(tmp_path, COIL, "fast")


def test_setup_is_consistent_with_the_target():
    s = mill.setup(COIL)
    assert s["gain"] < 0 and 0 < s["eps"] < 1 and s["F"] > 0


@pytest.mark.parametrize("coupling", ["gauss-seidel", "jacobi"])
def test_the_stand_runs_in_both_couplings_and_holds_the_gap(fmu_dir, coupling):
    for name in mill.STAND_FMUS:
        require_fmu(fmu_dir, name)
    result = mill.run_coil(fmu_dir, mill.quiet(COIL), "monitor", coupling=coupling,
                           stop_time=1.0)
    h = result["stand.h"]
    assert np.all(np.isfinite(h))
    assert abs(h[-1] - COIL["h_target"]) < 1.5e-6   # the springback not yet learnt by then
    # the plant applied the force the stand solved at the position it got
    assert np.all(result["stand.x_F"][1:] > 0.0)


def synthetic(h, eps, F, t):
    names = ["time", "stand.h", "stand.eps", "stand.F", "stand.tau_gauge"]
    return Result(names, np.column_stack([t, h, eps, F, np.full_like(t, 2.0)]))


def test_metrics_of_a_known_signal():
    s = mill.setup(COIL)
    t = np.arange(0.0, 20.0, 1e-3)
    h = mill.target_at(COIL, t) + 1e-6 * np.sin(2 * math.pi * t)
    result = synthetic(h, np.full_like(t, s["eps"] + 0.001), s["F"] * (1 + 0.01 * np.sin(t)), t)
    m = mill.metrics(result, COIL)
    assert m["h_2sigma_um"] == pytest.approx(math.sqrt(2), rel=1e-2)
    assert m["h_max_um"] == pytest.approx(1.0, rel=1e-3)
    assert m["eps_max_pp"] == pytest.approx(0.1, rel=1e-6)
    assert m["F_range_pct"] == pytest.approx(1.0, rel=1e-2)


def test_step_metrics_of_a_first_order_response():
    t = np.arange(0.0, 20.0, 1e-3)
    tc = COIL["t_change"]
    dh = COIL["h_change"] - COIL["h_target"]
    h = COIL["h_target"] + dh * (t >= tc) * (1 - np.exp(-(t - tc).clip(0) / 0.2))
    m = mill.step_metrics(synthetic(h, t * 0, t * 0, t), COIL)
    assert m["settle_s"] == pytest.approx(0.2 * math.log(2e-6 / 0.1e-6), abs=2e-3)
    assert m["overshoot_um"] == 0.0 and m["limit_s"] == 4.5
