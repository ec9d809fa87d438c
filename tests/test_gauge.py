"""fmu_controller.gauge: gaugemeter, set-up, AGC direction, monitor and eccentricity estimate."""
import math
from types import SimpleNamespace

import pytest

from fmu_common.delay import MaterialDelay
from fmu_controller import gauge

P = {spec.name: spec.start for spec in gauge.PARAMETERS}


def start(p=P, **inputs):
    s = SimpleNamespace(h_ref=124e-6, F_m=3e5, x=P["x_setup"], h_gauge=124e-6, s_strip=0.0)
    s.__dict__.update(inputs)
    delay = MaterialDelay(p["gauge_distance_model"])
    gauge.reset(s, p, delay)
    return s, delay


def test_gaugemeter_relation_and_set_up():
    assert gauge.gaugemeter(P, 1e-3, 5e5) == pytest.approx(P["gap_offset_model"] - 1e-3 + 1e-4)
    # a thinner target closes the gap (setup_gain < 0: x grows)
    assert gauge.set_up(P, 122e-6) > gauge.set_up(P, 124e-6)


@pytest.mark.parametrize("mode", [1.0, 2.0])
def test_too_thick_closes_the_gap(mode):
    p = {**P, "mode": mode}
    s, d = start(p, F_m=3.2e5)  # more force than the set-up: the gaugemeter reads thicker
    x0 = s.x_ref
    gauge.update(s, p, d, 0.0, 1e-3)
    assert s.h_gm > s.h_ref and s.x_ref > x0


def test_position_only_ignores_the_strip():
    p = {**P, "mode": 0.0}
    s, d = start(p, F_m=3.5e5)
    for k in range(100):
        gauge.update(s, p, d, k * 1e-3, 1e-3)
    assert s.x_ref == gauge.set_up(p, s.h_ref)


def test_monitor_learns_a_bias_and_an_eccentricity_only_from_rolled_strip():
    """The gauge reads h_gm + bias + e(s - L) of the strip it sees; the estimates converge."""
    p = {**P, "mode": 2.0, "Ki_gm": 0.0, "gauge_distance_model": 0.5, "g_bias": 2.0, "g_ecc": 2.0}
    s, d = start(p)
    D, bias, amp, phase = p["roll_diameter_model"], 0.4e-6, 1e-6, 0.7
    ecc = lambda pos: amp * math.sin(2 * pos / D + phase)  # noqa: E731
    for k in range(20000):
        s.s_strip = 0.5e-3 * k
        s.x = p["x_setup"] + 1e-7 * math.sin(k * 1e-3)
        rolled = s.s_strip - p["gauge_distance_model"]
        h_gm_then = gauge.gaugemeter(p, p["x_setup"] + 1e-7 * math.sin((k - 1000) * 1e-3), s.F_m)
        s.h_gauge = (h_gm_then + bias + ecc(rolled)) if rolled > 0 else s.h_gm
        gauge.update(s, p, d, k * 1e-3, 1e-3)
        if k == 900:  # before the rolled strip reached the gauge: nothing learnt
            assert s.bias_hat == 0.0 and s.a_sin == 0.0
    assert s.bias_hat == pytest.approx(bias, abs=0.02e-6)
    assert s.ecc_hat == pytest.approx(ecc(s.s_strip), abs=0.03e-6)
    assert s.h_est == pytest.approx(s.h_gm + bias + ecc(s.s_strip), abs=0.05e-6)


@pytest.mark.parametrize("change", [{"mode": 3.0}, {"ecc_comp": 0.5}, {"setup_gain": 0.1}])
def test_bad_switches_are_named(change):
    errors = gauge.validate({**P, **change})
    assert errors and next(iter(change)) in errors[0]
