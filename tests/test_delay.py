"""fmu_common.delay: the gauge's transport delay in material position."""
import json

import pytest

from fmu_common.delay import MaterialDelay


def run(speed, distance=1.0, dt=1e-3, steps=6000):
    """Record h(s) = 1 + 2 s (linear in s: interpolation is exact) along a speed history."""
    d = MaterialDelay(distance)
    s, t = 0.0, 0.0
    d.reset(s, t, 1.0)
    readings = []
    for k in range(steps):
        s += speed(t) * dt
        t += dt
        d.push(s, t, 1.0 + 2.0 * s)
        readings.append((t, s, d.read(s), d.delay(s, t)))
    return d, readings


def test_exact_for_a_varying_speed():
    d, readings = run(lambda t: 0.5 + 0.4 * (t > 2.0) - 0.3 * (t > 4.0))
    for t, s, value, _ in readings:
        if s > 1.0:
            assert value == pytest.approx(1.0 + 2.0 * (s - 1.0), rel=1e-12)
        else:  # the strip threaded in before the start
            assert value == 1.0


def test_delay_is_distance_over_speed_at_constant_speed():
    _, readings = run(lambda t: 0.5)
    assert readings[-1][3] == pytest.approx(2.0, rel=1e-9)


def test_buffer_stays_short_and_survives_json():
    d, _ = run(lambda t: 0.5)
    assert len(d.s) < 2 * 2000 + 200  # 2 s of records at 1 ms, dropped in batches
    copy = MaterialDelay(1.0)
    copy.from_state(json.loads(json.dumps(d.to_state())))
    assert copy.read(d.s[-1]) == d.read(d.s[-1]) and copy.to_state() == d.to_state()


def test_a_stopped_strip_replaces_the_last_record():
    d = MaterialDelay(0.5)
    d.reset(0.0, 0.0, 1.0)
    d.push(0.1, 1.0, 2.0)
    d.push(0.1, 2.0, 3.0)
    assert d.s[-1] == 0.1 and d.value[-1] == 3.0 and len(d.s) == 4   # three from reset
