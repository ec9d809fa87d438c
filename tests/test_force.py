"""fmu_controller.force: the fixed-force law, sign by sign."""
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.linalg import expm

from fmu_controller import force

P = {spec.name: spec.start for spec in force.PARAMETERS}


def state(**inputs):
    s = SimpleNamespace(F_ref=3e5, F_m=3e5, p_L=0.0)
    s.__dict__.update(inputs)
    force.reset(s, P)
    return s


def test_prefilter_step_is_exact():
    omega, dt = 20.0, 1e-3
    a = np.array([[0.0, 1.0], [-omega**2, -2 * omega]])
    b = np.array([0.0, omega**2])
    m = np.zeros((3, 3))
    m[:2, :2], m[:2, 2] = a * 0.37, b * 0.37
    e = expm(m)
    y0 = np.array([1.0, -3.0])
    expected = e[:2, :2] @ y0 + e[:2, 2] * 5.0
    y, yd = 1.0, -3.0
    for _ in range(370):
        y, yd = force.prefilter_step(y, yd, 5.0, omega, dt)
    assert (y, yd) == pytest.approx(tuple(expected), rel=1e-9)


def test_holding_command_delivers_the_leakage_flow():
    F = 3e5
    v = force.holding_command(F, P)
    u = P["m_r"] * (v - P["b_r"])
    flow = P["D_p"] * P["K_m"] * u
    assert flow == pytest.approx(P["C_t"] * F / P["A_c"], rel=1e-12)
    assert force.holding_command(0.0, P) == 0.0
    assert force.holding_command(-F, P) < P["b_l"]


def test_too_little_force_drives_the_piston_out_and_integrates():
    s = state(F_m=2.9e5)
    v0 = s.v
    force.update(s, P, 1e-3)
    assert s.v > v0 and s.v_i > 0 and s.e_F == pytest.approx(-1e4)


def test_the_integral_stops_at_the_limit():
    s = state(F_m=0.0)
    for _ in range(2000):
        force.update(s, P, 1e-3)
    assert s.v == P["v_max"]
    frozen = s.v_i
    force.update(s, P, 1e-3)
    assert s.v_i == frozen


def test_pressure_source_uses_the_piston_area():
    p = {**P, "force_source": 1.0}
    assert force.measured_force(p, 0.0, 2e6) == pytest.approx(P["A_c"] * 2e6)
    assert force.measured_force(P, 123.0, 2e6) == 123.0


def test_switches_must_be_zero_or_one():
    assert force.validate({**P, "force_source": 0.5})
    assert force.validate(P) == []


def test_loop_on_the_derivation_model_settles():
    """The derivation's model, dF/dt = k_eff/A_c (D_p K_m DZ(v) - C_t F/A_c), k_eff = 2.67e9 N/m
    (graphite anode and oil column in series), sampled at 1 ms: a +5 % set-point step settles
    to 0.1 % with under 2 % overshoot."""
    k_eff = 2.67e9
    s = state(F_m=3e5, F_ref=3e5)
    F, peak = 3e5, 3e5
    s.F_ref = 3.15e5
    for _ in range(1500):
        s.F_m = F
        force.update(s, P, 1e-3)
        u = P["m_r"] * (s.v - P["b_r"]) if s.v >= P["b_r"] else (
            P["m_l"] * (s.v - P["b_l"]) if s.v <= P["b_l"] else 0.0)
        for _ in range(10):
            F += 1e-4 * k_eff / P["A_c"] * (P["D_p"] * P["K_m"] * u - P["C_t"] * F / P["A_c"])
        peak = max(peak, F)
    assert F == pytest.approx(3.15e5, rel=1e-3)
    assert (peak - 3.15e5) / 1.5e4 < 0.02
