"""Tests of the controller's oil-column model (:mod:`fmu_controller.oil_column`)."""
from __future__ import annotations

import pytest

from fmu_common.variables import defaults
from fmu_controller import adaptive, oil_column
from fmu_plant import physics

P = defaults(adaptive.PARAMETERS)
# The plant without friction (sigma0 z ~ 1e-6 N) and dead band, so that u = v and F = F_load;
# fine RK4 sub-steps so that the integration error is far below what is asserted.
PLANT = dict(physics.DEFAULTS, sigma0=1.0, sigma1=0.0, sigma2=0.0, F_c=1e6, F_s=1e6,
             b_r=0.0, b_l=0.0, m_r=1.0, m_l=1.0, max_substep=1e-5)
STATES = [(0.0, 0.0, 0.0), (2e-4, 3e-3, 1.5e6), (-1e-4, -2e-3, -4e5)]


@pytest.mark.parametrize("state", STATES)
@pytest.mark.parametrize("v, F_load", [(2.0, 0.0), (-1.0, 2e5), (0.0, -5e4)])
def test_prediction_is_the_plant_over_one_step(state, v, F_load):
    dt = 1e-3
    q = P["D_p"] * P["K_m"] * v
    predicted = oil_column.predict(P, *state, q, F_load, dt)
    x, xdot, p_L, _ = physics.advance(state + (0.0,), (v, F_load), dt, PLANT)
    assert predicted[0] == pytest.approx(x, rel=1e-8, abs=1e-14)
    assert predicted[1] == pytest.approx(xdot, rel=1e-8, abs=1e-11)
    assert predicted[2] == pytest.approx(p_L, rel=1e-8, abs=1e-3)


@pytest.mark.parametrize("dt", [1e-3, 2.5e-4])
def test_flow_and_force_invert_the_prediction(dt):
    start, q, F = STATES[1], 1.2e-4, 1.5e5
    end = oil_column.predict(P, *start, q, F, dt)
    q_back, F_back = oil_column.flow_and_force(P, *start, *end, dt)
    assert q_back == pytest.approx(q, rel=1e-9)
    assert F_back == pytest.approx(F, rel=1e-7)


def test_volume_row_is_the_combination_of_the_x_and_p_L_rows():
    k_p = 4.0 * P["beta_e"] / P["V_t"]
    rx, _, rp, volume = oil_column.model_rows(P, 1e-3)
    for a, b, c in zip(rx, rp, volume):
        assert c == pytest.approx(P["A_c"] * a + b / k_p, rel=1e-12, abs=1e-18)
    # without leakage the volume is conserved but for the delivered flow: V+ = V + q dt
    no_leak = oil_column.rows(P["A_c"], P["m_c"], k_p, 0.0, 1e-3)[3]
    assert no_leak == pytest.approx((P["A_c"], 0.0, 1.0 / k_p, 1e-3, 0.0), rel=1e-12,
                                    abs=1e-15)   # rounding of a 1e-4 scale


def test_singular_rows_give_nan_not_an_exception():
    """Regression (a property-test hunt): with A_c = C_t = 1e12 and a 1 us step the two rows are
    singular in floating point; flow_and_force gave a ZeroDivisionError (a logged traceback in
    the FMU)."""
    import math

    p = dict(P, A_c=1e12, C_t=1e12, V_t=4e-3)
    _, b, _, a = oil_column.model_rows(p, 1e-6)
    assert a[3] * b[4] - a[4] * b[3] == 0.0     # the case: singular in floating point
    q, F = oil_column.flow_and_force(p, 0.0, 0.0, 0.0, 1e-6, 1e-3, 1e3, 1e-6)
    assert math.isnan(q) and math.isnan(F)
