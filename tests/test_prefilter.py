"""The reference prefilter (fmu_controller.prefilter): exact ZOH discretisation of w^4/(s+w)^4."""
import math
from types import SimpleNamespace

import pytest

from fmu_controller import prefilter


def closed_form(t, w):
    """Unit-step response from rest and its first three derivatives."""
    wt = w * t
    ex = math.exp(-wt)
    return (prefilter.step_response(t, w),
            w * ex * wt ** 3 / 6.0,
            w * w * ex * (wt ** 2 / 2.0 - wt ** 3 / 6.0),
            w ** 3 * ex * (wt - wt ** 2 + wt ** 3 / 6.0))


@pytest.mark.parametrize("omega", [10.0, 3.0, 40.0])
def test_step_response_matches_the_closed_form(omega):
    r, dt = prefilter.at_rest(0.0), 1e-3
    for k in range(1, 3001):
        r = prefilter.step(r, 1.0, omega, dt)
        if k % 250 == 0:
            want = closed_form(k * dt, omega)
            for got, exact, scale in zip(r, want, (1.0, omega, omega ** 2, omega ** 3)):
                assert got == pytest.approx(exact, abs=1e-12 * scale)


@pytest.mark.parametrize("dt", [1e-4, 1e-3, 7e-3, 0.05, 0.3])
def test_exact_regardless_of_the_step_size(dt):
    omega, r, t = 10.0, prefilter.at_rest(0.0), 0.0
    while t < 1.2 - 1e-12:
        r = prefilter.step(r, 0.5e-3, omega, dt)
        t += dt
    assert r[0] == pytest.approx(0.5e-3 * prefilter.step_response(t, omega), abs=1e-16)
    assert r[1] == pytest.approx(0.5e-3 * closed_form(t, omega)[1], abs=1e-15)


@pytest.mark.parametrize("x_ref", [0.0, 0.5e-3, -2e-3, 0.01])
def test_at_rest_on_the_initial_set_point_there_is_no_transient(x_ref):
    r = prefilter.at_rest(x_ref)
    for _ in range(3000):
        r = prefilter.step(r, x_ref, 10.0, 1e-3)
    assert r[0] == pytest.approx(x_ref, abs=1e-15 * max(1.0, abs(x_ref)))
    assert max(abs(d) for d in r[1:]) < 1e-15


def test_state_helpers_on_an_attribute_container():
    s = SimpleNamespace()
    prefilter.store(s, prefilter.at_rest(2e-3))
    assert prefilter.load(s) == (2e-3, 0.0, 0.0, 0.0)
    prefilter.advance(s, 3e-3, 10.0, 1e-3)
    assert prefilter.load(s) == prefilter.step((2e-3, 0.0, 0.0, 0.0), 3e-3, 10.0, 1e-3)
    assert s.x_d > 2e-3 and s.x_d_dddot > 0.0
