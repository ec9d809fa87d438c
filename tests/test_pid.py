"""The PID baseline (fmu_controller.pid): law details and the closed loop on the nominal plant."""
from types import SimpleNamespace

import numpy as np
import pytest

from fmu_common.variables import defaults
from fmu_controller import pid
from orchestrator.experiment import metrics
from orchestrator.experiment.direct import simulate

P = defaults(pid.PARAMETERS)


def started(x_ref=0.0, x=0.0, **over):
    p = dict(P, **over)
    s = SimpleNamespace()
    pid.reset(s, p, x_ref, x, 0.0, 0.0)
    return s, p


def step_run(up=True, gains=None):
    if up:
        return simulate(pid, gains, None, lambda t: 0.5e-3, lambda t: 0.0, x_ref0=0.0)
    return simulate(pid, gains, None, lambda t: 0.0, lambda t: 0.0, plant_start=(0.5e-3, 0, 0, 0))


def test_paper_gains_are_the_default_gains():
    # the paper gives no PID gains: "paper" must not pretend otherwise
    assert pid.GAIN_SETS["paper"] == pid.GAIN_SETS["default"] == {"Kp": 8e4, "Ki": 2.4e6, "Kd": 0.0}


def test_command_is_proportional_integral_and_derivative_on_the_error_rate():
    s, p = started(Kp=1e4, Ki=1e6, Kd=50.0)
    s.x_d, s.x_d_dot = 1e-4, 2e-4
    pid.update(s, p, 1e-4, 0.6e-4, 1e-4, 0.0, 1e-3)
    assert s.v == pytest.approx(1e4 * 0.4e-4 + 0.0 + 50.0 * (2e-4 - 1e-4))
    assert s.e == pytest.approx(-0.4e-4)
    assert s.v_i == pytest.approx(1e6 * 0.4e-4 * 1e-3)     # integrated after the command


@pytest.mark.parametrize("eps, integrates", [(1e-5, False), (-1e-5, True)])
def test_conditional_integration_freezes_only_while_pushing_into_saturation(eps, integrates):
    s, p = started(v_max=1.0)
    s.v_i, s.x_d = 5.0, eps          # 5 V of integral, -0.8 V .. +0.8 V of P: saturated upwards
    pid.update(s, p, eps, 0.0, 0.0, 0.0, 1e-3)
    assert s.v == 1.0
    assert (s.v_i != 5.0) is integrates
    if integrates:
        assert s.v_i == pytest.approx(5.0 + p["Ki"] * eps * 1e-3)


def test_command_is_saturated():
    s, p = started()
    s.x_d = 1.0
    pid.update(s, p, 1.0, 0.0, 0.0, 0.0, 1e-3)
    assert s.v == P["v_max"]
    s.x_d = -1.0
    pid.update(s, p, -1.0, 0.0, 0.0, 0.0, 1e-3)
    assert s.v == -P["v_max"]


def test_at_rest_on_the_set_point_nothing_moves():
    s, p = started(x_ref=2e-3, x=2e-3)
    for _ in range(100):
        pid.update(s, p, 2e-3, 2e-3, 0.0, 0.0, 1e-3)
    assert s.v == 0.0 and s.v_i == 0.0 and s.e == 0.0


# Nominal plant, 1 ms, 3 s. Measured: step up peak |e| 3.71 um, |e| < 1 um from 0.66 s,
# |e(2 s)| 0.08 nm, peak |v| 1.64 V; step down 4.24 um, 0.68 s, 0.08 nm, 1.77 V.
@pytest.mark.parametrize("up, peak, settle, v_peak", [(True, 4.0e-6, 0.70, 1.7),
                                                      (False, 4.5e-6, 0.72, 1.85)])
def test_step_on_the_nominal_plant(up, peak, settle, v_peak):
    r = step_run(up)
    t, e = r["time"], r["e"]
    assert metrics.peak_abs(e) < peak
    assert metrics.settle_time(t, e) < settle
    assert metrics.abs_at(t, e, 2.0) < 1e-9 and metrics.abs_at(t, e, 3.0) < 1e-10
    assert metrics.peak_abs(r["v"]) < v_peak
    assert abs(r["x"][-1] - (0.5e-3 if up else 0.0)) < 1e-10


def test_gains_beyond_the_documented_limits_ring_at_the_oil_column_mode():
    # a 2 mm/s ramp keeps the piston sliding, so the dead band cannot hide an unstable loop
    ramp = lambda t: 0.5e-3 + 2e-3 * t  # noqa: E731

    def ringing(gains):
        r = simulate(pid, gains, None, ramp, lambda t: 0.0, x_ref0=0.0)
        v = r["v"][-500:]
        return v.max() - v.min()

    assert ringing(None) < 1e-3
    assert ringing({"Kp": 3e5}) > 0.5        # above the linear stability limit 2.2e5 V/m
    assert ringing({"Kd": 100.0}) > 0.5      # above the derivative limit of 44 V.s/m


def test_integrator_pushes_through_the_dead_band_and_friction():
    # P alone (Ki = 0) stops where Kp |e| falls inside the dead band: several um off
    r = simulate(pid, {"Ki": 0.0}, None, lambda t: 0.5e-3, lambda t: 0.0, x_ref0=0.0)
    assert 1e-6 < metrics.abs_at(r["time"], r["e"], 3.0) < 0.3 / P["Kp"] + 1e-7
    assert np.all(np.isfinite(r["v"]))
