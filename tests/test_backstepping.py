"""Traditional backstepping (fmu_controller.backstepping): derivation, paper gains, closed loop."""
from types import SimpleNamespace

import numpy as np
import pytest

from fmu_common.variables import defaults
from fmu_controller import backstepping as bs
from fmu_plant import physics
from orchestrator.experiment import metrics
from orchestrator.experiment.direct import simulate

P = defaults(bs.PARAMETERS)
PAPER = bs.GAIN_SETS["paper"]
#: the plant without friction and with no dead band: the model the design assumes
IDEAL = dict(sigma0=1e-6, sigma1=0.0, sigma2=0.0, F_c=1e-6, F_s=1e-6, b_r=0.0, b_l=0.0, m_l=1.0)


def step_run(gains=None, plant=None, up=True):
    if up:
        return simulate(bs, gains, plant, lambda t: 0.5e-3, lambda t: 0.0, x_ref0=0.0)
    return simulate(bs, gains, plant, lambda t: 0.0, lambda t: 0.0, plant_start=(0.5e-3, 0, 0, 0))


def test_coefficients_are_the_plant_equations():
    alpha1, alpha2, alpha3 = bs.coefficients(P)
    d = physics.DEFAULTS
    assert alpha2 == pytest.approx(physics.hydraulic_natural_frequency(d) ** 2, rel=1e-12)
    assert alpha1 == pytest.approx(alpha2 * d["D_p"] * d["K_m"] / d["A_c"], rel=1e-12)
    assert alpha3 == pytest.approx(4 * d["beta_e"] * d["C_t"] / d["V_t"], rel=1e-12)
    # x3' = alpha1 u - alpha2 x2 - alpha3 x3 against the plant's dp_L/dt, with u = v - b_r
    x, u = (0.0, 1e-3, 2e5, 0.0), 1.0
    dp = physics.derivatives(0.0, x, (u + d["b_r"], 0.0), d)[2]
    x3_dot = d["A_c"] / d["m_c"] * dp
    assert x3_dot == pytest.approx(alpha1 * u - alpha2 * x[1] - alpha3 * d["A_c"] * x[2] / d["m_c"])


def test_command_cancels_the_oil_column_and_places_the_error_dynamics():
    # on the design model the z-errors obey z' = A z with A = [[-k1,1,0],[-1,-k2,1],[0,-1,-k3]]
    k1, k2, k3 = 300.0, 200.0, 100.0
    p = dict(P, k1=k1, k2=k2, k3=k3)
    alpha1, alpha2, alpha3 = bs.coefficients(p)
    r = (1e-4, 2e-4, -3e-3, 4e-2)
    x1, x2, x3 = 1.5e-4, 1e-4, 0.2
    u = bs.command(p, x1, x2, x3 * p["m_c"] / p["A_c"], r)
    # numerically differentiate z3 = x3 - x3d along the model with x_d'''' = 0
    def z(x1, x2, x3, r):
        z1 = x1 - r[0]
        x2d = -k1 * z1 + r[1]
        z2 = x2 - x2d
        x3d = -k2 * z2 - z1 + (-k1 * (x2 - r[1]) + r[2])
        return np.array([z1, z2, x3 - x3d])
    h = 1e-7
    f = (x2, x3, alpha1 * u - alpha2 * x2 - alpha3 * x3)
    r2 = (r[0] + h * r[1], r[1] + h * r[2], r[2] + h * r[3], r[3])
    dz = (z(x1 + h * f[0], x2 + h * f[1], x3 + h * f[2], r2) - z(x1, x2, x3, r)) / h
    A = np.array([[-k1, 1, 0], [-1, -k2, 1], [0, -1, -k3]])
    assert dz == pytest.approx(A @ z(x1, x2, x3, r), rel=1e-5, abs=1e-6)


def test_paper_gains_ask_for_millivolts_per_millimetre():
    p = dict(P, **PAPER)
    alpha1 = bs.coefficients(p)[0]
    k1, k2, k3 = PAPER["k1"], PAPER["k2"], PAPER["k3"]
    per_metre = bs.command(p, -1.0, 0.0, 0.0, (0.0, 0.0, 0.0, 0.0))
    assert per_metre == pytest.approx((k3 * (k1 * k2 + 1) + k1) / alpha1)
    assert per_metre == pytest.approx(3.25, rel=0.01)


@pytest.mark.parametrize("up", [True, False])
def test_with_the_paper_gains_the_piston_never_moves(up):
    # 0.5 mm of error asks for 1.6 mV, far inside the 0.25 V / -0.30 V dead band
    r = step_run(PAPER, up=up)
    assert metrics.peak_abs(r["v"]) < 2e-3 < physics.DEFAULTS["b_r"]
    assert np.all(r["u"] == 0.0)
    assert np.ptp(r["x"]) == 0.0
    assert metrics.abs_at(r["time"], r["e"], 3.0) == pytest.approx(0.5e-3, rel=1e-6)


def test_on_the_design_model_it_tracks():
    # no friction, no dead band: what is left is the sampling (measured peak 0.47 um)
    r = step_run(plant=IDEAL)
    assert metrics.peak_abs(r["e"]) < 0.6e-6
    assert metrics.abs_at(r["time"], r["e"], 3.0) < 1e-11


# Nominal plant, default gains k1 = k2 = k3 = 300. Without integral action the piston stops for
# good where the command falls into the dead band while the pressure holds against static
# friction (leakage flow balances the command just above b_r). Measured: step up stuck at
# 93.5 um (peak = final, reached before 2 s), step down peak 107.8 um, 100.8 um at 2 s and 3 s;
# peak |v| 1.81 V / 1.79 V. It never gets below 1 um.
@pytest.mark.parametrize("up, final, peak", [(True, 95e-6, 95e-6), (False, 102e-6, 110e-6)])
def test_default_gains_on_the_nominal_plant_stop_short(up, final, peak):
    r = step_run(up=up)
    t, e = r["time"], r["e"]
    assert metrics.peak_abs(e) < peak
    assert 80e-6 < metrics.abs_at(t, e, 3.0) < final
    assert metrics.abs_at(t, e, 2.0) == pytest.approx(metrics.abs_at(t, e, 3.0), abs=1e-9)
    assert metrics.settle_time(t, e) == float("inf")
    assert metrics.peak_abs(r["v"]) < 1.9
    assert np.sign(e[-1]) == (-1.0 if up else 1.0)   # short of the set-point, no overshoot


def test_saturation_and_reset():
    s = SimpleNamespace()
    bs.reset(s, P, 0.0, 0.0, 0.0, 0.0)
    assert (s.v, s.x_d, s.e) == (0.0, 0.0, 0.0)
    s.x_d = 1e-2
    bs.update(s, P, 1e-2, 0.0, 0.0, 0.0, 1e-3)
    assert s.v == P["v_max"]
