"""Tests of the measurement model (:mod:`fmu_plant.sensors`)."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from fmu_common.variables import defaults
from fmu_plant import sensors

IDEAL = defaults(sensors.PARAMETERS)
REALISTIC = dict(IDEAL, **sensors.SENSOR_SETS["realistic"])


def fresh(p, x=0.0, xdot=0.0, p_L=0.0):
    s = SimpleNamespace(**{v.name: v.start for v in sensors.STATES + sensors.OUTPUTS})
    sensors.reset(s, p, x, xdot, p_L)
    return s


def samples(p, xs, xdot=0.0, p_L=1e6, dt=1e-3):
    s = fresh(p, xs[0], xdot, p_L)
    out = [(s.x_m, s.xdot_m, s.p_L_m)]
    for x in xs[1:]:
        sensors.measure(s, p, x, xdot, p_L, dt)
        out.append((s.x_m, s.xdot_m, s.p_L_m))
    return np.array(out)


def test_ideal_sensors_are_the_identity_bit_for_bit():
    s = fresh(IDEAL, 1.234567e-4, -3.3e-3, 1.7e6)
    assert (s.x_m, s.xdot_m, s.p_L_m) == (1.234567e-4, -3.3e-3, 1.7e6)
    for x, xdot, p_L in ((1e-4 / 3, 2e-3 / 7, 1e6 / 3), (0.1, -1.0, -5e5)):
        sensors.measure(s, IDEAL, x, xdot, p_L, 1e-3)
        assert (s.x_m, s.xdot_m, s.p_L_m) == (x, xdot, p_L)


def test_encoder_quantises_and_velocity_is_its_difference_quotient():
    p = dict(IDEAL, x_quantum=1e-7)
    xs = np.array([0.0, 0.26e-7, 0.74e-7, 2.49e-7, 2.51e-7])
    out = samples(p, xs, xdot=99.0)
    assert np.allclose(out[:, 0], [0.0, 0.0, 1e-7, 2e-7, 3e-7], rtol=0, atol=1e-18)
    assert out[0, 1] == 99.0                                  # no previous reading: the true one
    assert np.allclose(out[1:, 1], np.diff(out[:, 0]) / 1e-3, rtol=0, atol=1e-15)
    assert np.all(out[:, 2] == 1e6)                           # pressure untouched


def test_noise_has_the_set_deviations_and_is_reproducible():
    n = 20000
    out = samples(REALISTIC, np.full(n, 1e-4))
    assert np.std(out[:, 2]) == pytest.approx(REALISTIC["p_L_noise"], rel=0.03)
    assert abs(np.mean(out[:, 2]) - 1e6) < 4 * REALISTIC["p_L_noise"] / np.sqrt(n)
    # quantised noise of half a count: readings on the neighbouring counts, mean unbiased
    assert np.allclose(out[:, 0] / 1e-7, np.round(out[:, 0] / 1e-7), atol=1e-6)
    assert abs(np.mean(out[:, 0]) - 1e-4) < 0.01e-7
    assert np.array_equal(out, samples(REALISTIC, np.full(n, 1e-4)))
    other = samples(dict(REALISTIC, sensor_seed=2.0), np.full(n, 1e-4))
    assert not np.array_equal(out[:, 2], other[:, 2])
    assert abs(np.corrcoef(out[:, 2], other[:, 2])[0, 1]) < 0.05


def test_the_generator_state_is_the_counter_restored_bit_for_bit():
    s = fresh(REALISTIC, 0.0, 0.0, 0.0)
    for k in range(5):
        sensors.measure(s, REALISTIC, k * 1e-6, 0.0, 1e5, 1e-3)
    saved = dict(vars(s))
    first = []
    for k in range(5):
        sensors.measure(s, REALISTIC, 1e-5, 0.0, 1e5, 1e-3)
        first.append((s.x_m, s.xdot_m, s.p_L_m))
    s = SimpleNamespace(**saved)
    again = []
    for k in range(5):
        sensors.measure(s, REALISTIC, 1e-5, 0.0, 1e5, 1e-3)
        again.append((s.x_m, s.xdot_m, s.p_L_m))
    assert first == again


@pytest.mark.parametrize("delay", [1, 2])
def test_extra_delay_outputs_the_sample_that_many_samples_back(delay):
    p = dict(IDEAL, sensor_delay=float(delay))
    xs = np.arange(6) * 1e-6
    out = samples(p, xs)
    expected = np.concatenate([np.full(delay, xs[0]), xs[:len(xs) - delay]])
    assert np.array_equal(out[:, 0], expected)


@pytest.mark.parametrize("name, value", [("sensor_delay", 3.0), ("sensor_delay", 0.5),
                                         ("sensor_seed", 1.5), ("x_noise", -1e-9)])
def test_impossible_values_are_named(name, value):
    errors = sensors.validate(dict(IDEAL, **{name: value}))
    assert errors and name in errors[0]


def test_normal_pairs_are_standard_normal():
    z = np.array([sensors.normal_pair(5, k) for k in range(20000)])
    assert np.allclose(np.mean(z, axis=0), 0.0, atol=0.03)
    assert np.allclose(np.std(z, axis=0), 1.0, atol=0.03)
    assert abs(np.corrcoef(z.T)[0, 1]) < 0.03


def test_a_point_closer_than_the_minimum_interval_holds_the_sample():
    """A host's short step (a rounding remainder, a variable step near an event) takes no
    sample: outputs, delay line and noise counter hold, and the next sample's quotient spans
    the whole time since the last one, never a count over the short step."""
    p = dict(REALISTIC, sensor_delay=1.0)
    s = fresh(p, 0.0, 0.0, 1e6)
    for k in range(1, 4):
        sensors.measure(s, p, k * 1e-7, 0.0, 1e6, 1e-3)
    held = dict(vars(s))
    sensors.measure(s, p, 9e-7, 0.0, 2e6, 2.2e-13)            # 4.6e5 m/s if divided
    assert {k: v for k, v in vars(s).items() if k != "sensor_age"} == \
        {k: v for k, v in held.items() if k != "sensor_age"}
    assert s.sensor_age == 2.2e-13
    last = s.x_enc_last
    sensors.measure(s, p, 4e-7, 0.0, 1e6, 1e-3)
    assert s.sensor_count == held["sensor_count"] + 1 and s.sensor_age == 0.0
    assert s.xdot_m_d1 == (s.x_enc_last - last) / (1e-3 + 2.2e-13)   # over the whole interval
    assert abs(s.xdot_m_d1) < (REALISTIC["x_quantum"] + 17.2 * REALISTIC["x_noise"]) / 1e-3 \
        + 1e-7 / 1e-3


def test_short_steps_add_up_to_a_sample():
    p = dict(REALISTIC)
    s = fresh(p)
    dt = sensors.MIN_INTERVAL / 4
    counts = []
    for _ in range(9):
        sensors.measure(s, p, 0.0, 0.0, 0.0, dt)
        counts.append(s.sensor_count)
    assert counts == [1.0, 1.0, 1.0, 2.0, 2.0, 2.0, 2.0, 3.0, 3.0]   # one every 4th point


def test_ideal_sensors_never_hold():
    s = fresh(IDEAL)
    sensors.measure(s, IDEAL, 1.5e-4, 2e-3, 3e5, 1e-13)
    assert (s.x_m, s.xdot_m, s.p_L_m) == (1.5e-4, 2e-3, 3e5)
