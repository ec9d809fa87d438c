"""fmu_plant.mill_sensors: the thickness gauge and the load cell, for any step the host takes."""
from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from fmu_common.variables import defaults
from fmu_plant import mill_sensors

IDEAL = defaults(mill_sensors.PARAMETERS)
REALISTIC = dict(IDEAL, **mill_sensors.SENSOR_SETS["realistic"])


def fresh(p, h=124e-6, F=3e5):
    s = SimpleNamespace(**{v.name: v.start for v in mill_sensors.STATES + mill_sensors.OUTPUTS})
    mill_sensors.reset(s, p, h, F)
    return s


def record(p, steps, h=124e-6, F=3e5):
    """``(h_gauge_m, F_m)`` after each step of ``steps`` (their lengths), the inputs held."""
    s = fresh(p, h, F)
    out = []
    for dt in steps:
        mill_sensors.measure(s, p, h, F, dt)
        out.append((s.h_gauge_m, s.F_m))
    return np.array(out)


def test_ideal_sensors_are_the_identity_bit_for_bit():
    s = fresh(IDEAL, 1.23456e-4, 2.9e5 / 3)
    assert (s.h_gauge_m, s.F_m) == (1.23456e-4, 2.9e5 / 3)
    for h, F, dt in ((1e-4 / 3, 1e5 / 7, 1e-3), (2e-4, 0.0, 1e-13), (1.1e-4, 5e6, 2.0)):
        mill_sensors.measure(s, IDEAL, h, F, dt)
        assert (s.h_gauge_m, s.F_m) == (h, F)


def test_the_noise_has_the_set_deviations_and_correlation_times():
    p = dict(REALISTIC, gauge_quantum=0.0)
    out = record(p, [1e-3] * 40000)
    gauge, load = out[:, 0] - 124e-6, out[:, 1] - 3e5
    assert np.std(gauge) == pytest.approx(0.2e-6, rel=0.1)
    assert np.std(load) == pytest.approx(1e3, rel=0.1)       # 0.1 % of 1 MN
    for x, tau in ((gauge, 0.02), (load, 1 / (2 * math.pi * 100.0))):
        lag = max(1, int(round(tau / 1e-3)))
        r = np.corrcoef(x[:-lag], x[lag:])[0, 1]
        assert r == pytest.approx(math.exp(-lag * 1e-3 / tau), abs=0.05)


def test_the_noise_is_a_property_of_the_sensor_not_of_the_step():
    p = dict(REALISTIC, gauge_quantum=0.0)
    coarse = record(p, [2e-3] * 20000)
    fine = record(p, [2.5e-4] * 160000)
    for k in (0, 1):
        assert np.std(fine[:, k]) == pytest.approx(np.std(coarse[:, k]), rel=0.12)


def test_a_micro_step_moves_neither_the_lag_nor_the_noise():
    p = dict(REALISTIC, gauge_quantum=0.0)
    s = fresh(p)
    for _ in range(50):
        mill_sensors.measure(s, p, 124e-6, 3e5, 1e-3)
    before = (s.h_gauge_m, s.F_m)
    mill_sensors.measure(s, p, 130e-6, 4e5, 2.2e-13)   # OMSimulator's last step, new inputs
    # one draw of noise over 2.2e-13 s moves a reading by sigma sqrt(2 dt/tau): 1e-12 m, 0.02 N
    assert s.h_gauge_m == pytest.approx(before[0], abs=1e-11)
    assert s.F_m == pytest.approx(before[1], abs=0.1)
    assert all(math.isfinite(v) for v in (s.h_gauge_m, s.F_m))


def test_the_lags_follow_a_step_of_the_true_value():
    p = dict(IDEAL, gauge_tau=0.02, load_cell_bandwidth=100.0)
    s = fresh(p, 124e-6, 3e5)
    mill_sensors.measure(s, p, 125e-6, 4e5, 0.02)
    assert s.h_gauge_m == pytest.approx(125e-6 - 1e-6 * math.exp(-1.0), rel=1e-12)
    assert s.F_m == pytest.approx(4e5 - 1e5 * math.exp(-0.02 * 2 * math.pi * 100), rel=1e-12)


def test_the_gauge_reads_in_its_resolution_and_a_seed_reproduces():
    p = dict(REALISTIC)
    a, b = record(p, [1e-3] * 500), record(p, [1e-3] * 500)
    assert np.array_equal(a, b)
    steps = a[:, 0] / 0.1e-6
    assert np.allclose(steps, np.round(steps), atol=1e-6)
    other = record(dict(p, mill_sensor_seed=9.0), [1e-3] * 500)
    assert not np.array_equal(a, other)


@pytest.mark.parametrize("change, word", [({"gauge_noise": -1e-7}, "gauge_noise"),
                                          ({"mill_sensor_seed": 1.5}, "mill_sensor_seed"),
                                          ({"load_cell_range": 0.0}, "load_cell_range")])
def test_impossible_values_are_named(change, word):
    assert any(word in e for e in mill_sensors.validate(dict(IDEAL, **change)))
    assert mill_sensors.validate(REALISTIC) == []
