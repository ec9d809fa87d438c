"""orchestrator.mill.stand: the stand system's wiring, its couplings and the coil metrics."""
import math
from dataclasses import replace

import numpy as np
import pytest

from conftest import require_fmu
from orchestrator.mill import coil, stand as mill
from orchestrator.master.fmi import CosimError
from orchestrator.master.results import Result

COIL = coil.load("coil-30")


def test_unknown_mode_and_controller_are_refused(tmp_path):
    with pytest.raises(CosimError, match="unknown mode 'fast'"):
        mill.stand_system(tmp_path, COIL, "fast")
    with pytest.raises(CosimError, match="no integral action"):
        mill.stand_system(tmp_path, COIL, "monitor", mill.Options(controller="backstepping"))


def test_the_systems_wire_the_measured_signals_and_the_chosen_controller(tmp_path):
    adaptive = mill.stand_system(tmp_path, COIL, "monitor")
    assert adaptive.components["controller"].path.name == "AdaptiveBacksteppingController.fmu"
    assert ("stand.F_m", "controller.F_load") in adaptive.connections
    assert ("stand.F_m", "gauge.F_m") in adaptive.connections
    assert ("plant.x_m", "gauge.x") in adaptive.connections
    assert ("stand.h_gauge_m", "gauge.h_gauge") in adaptive.connections
    s = mill.setup(COIL)
    starts = adaptive.components["controller"].start_values
    assert starts["k_load"] == pytest.approx(s["k_F"]) and starts["ref_omega"] == 300.0
    assert adaptive.components["gauge"].start_values["Ki_gm"] == 25.0
    pid = mill.stand_system(tmp_path, COIL, "gaugemeter", mill.Options(controller="pid"))
    assert pid.components["controller"].path.name == "PidController.fmu"
    assert not any(t == "controller.F_load" for _, t in pid.connections)
    assert "Ki_gm" not in pid.components["gauge"].start_values
    force = mill.stand_system(tmp_path, COIL, "force")
    assert ("stand.F_m", "force.F_m") in force.connections and "controller" not in force.components


def test_set_values_win_over_the_coil_and_the_set_up(tmp_path):
    options = mill.Options(sets={"stand": {"M": 4e9}, "gauge": {"Ki_gm": 20.0},
                                 "plant": {"A_c": 0.12}}, seed=3)
    system = mill.stand_system(tmp_path, COIL.with_options(sensors="realistic"), "monitor",
                               options)
    stand_starts = system.components["stand"].start_values
    assert stand_starts["M"] == 4e9 and stand_starts["mill_sensor_seed"] == 3.0
    assert stand_starts["gauge_noise"] == 0.2e-6
    assert system.components["gauge"].start_values["Ki_gm"] == 20.0
    plant = system.components["plant"].start_values
    assert plant["p_L_start"] == pytest.approx(mill.setup(COIL)["F"] / 0.12)
    assert plant["sensor_seed"] == 3.0 and plant["x_quantum"] == 1e-7


def test_setup_is_consistent_with_the_target():
    s = mill.setup(COIL)
    assert s["gain"] < 0 and 0 < s["eps"] < 1 and s["F"] > 0


@pytest.mark.parametrize("coupling", ["gauss-seidel", "jacobi"])
def test_the_stand_runs_in_both_couplings_and_holds_the_gap(fmu_dir, coupling):
    for name in mill.stand_fmus():
        require_fmu(fmu_dir, name)
    short = replace(COIL.quiet(), stop_time=1.0, target=COIL.target[:1], speed=COIL.speed[:1])
    result = mill.run_coil(fmu_dir, short, "monitor", coupling=coupling)
    h = result["stand.h"]
    assert np.all(np.isfinite(h))
    assert abs(h[-1] - COIL.h_target) < 1.5e-6   # the springback not yet learnt by then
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
    tc = COIL.t_change
    dh = COIL.h_change - COIL.h_target
    h = COIL.h_target + dh * (t >= tc) * (1 - np.exp(-(t - tc).clip(0) / 0.2))
    m = mill.step_metrics(synthetic(h, t * 0, t * 0, t), COIL)
    assert m["settle_s"] == pytest.approx(0.2 * math.log(2e-6 / 0.1e-6), abs=2e-3)
    # the 0.1 s average of a first-order response lags it by a little under 0.05 s
    assert m["settle_s"] < m["settle_avg_s"] < m["settle_s"] + 0.06
    assert m["overshoot_um"] == 0.0 and m["limit_s"] == pytest.approx(4.3)
    noisy = h + 0.15e-6 * np.sin(2 * math.pi * 40 * t)    # a fast jitter of 0.15 um
    m = mill.step_metrics(synthetic(noisy, t * 0, t * 0, t), COIL)
    assert m["settle_s"] > 6.0 and m["settle_avg_s"] < 1.0   # the raw one only at the end
