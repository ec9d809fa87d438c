"""orchestrator.metrics on constructed signals with known answers."""
import json
import math

import numpy as np
import pytest

from orchestrator import metrics

T = np.linspace(0.0, 3.0, 3001)  # 1 ms samples


def test_peak_and_value_at():
    e = -2e-6 * np.sin(2 * np.pi * T)
    assert metrics.peak_abs(e) == pytest.approx(2e-6)
    assert metrics.abs_at(T, e, 0.25) == pytest.approx(2e-6)
    assert metrics.abs_at(T, 1e-6 * T, 2.0005) == pytest.approx(2.0005e-6)  # interpolated
    assert math.isnan(metrics.abs_at(T, e, 4.0))
    assert math.isnan(metrics.peak_abs([]))


def test_settle_time_of_an_exponential():
    tau, e0 = 0.1, 1e-3
    e = e0 * np.exp(-T / tau)
    expected = tau * math.log(e0 / metrics.TOLERANCE)  # |e| = 1 um at 0.6908 s
    assert metrics.settle_time(T, e) == pytest.approx(expected, abs=1.001e-3)
    assert metrics.settle_time(T, e) > expected


def test_settle_time_edge_cases():
    assert metrics.settle_time(T, np.zeros_like(T)) == 0.0
    assert metrics.settle_time(T, np.full_like(T, 2e-6)) == math.inf
    e = np.zeros_like(T)
    e[1500] = 5e-6  # a late excursion resets the settle time
    assert metrics.settle_time(T, e) == pytest.approx(T[1501])
    e[1600] = np.nan  # NaN never counts as settled
    assert metrics.settle_time(T, e) == pytest.approx(T[1601])


def test_iae():
    assert metrics.iae(T, np.full_like(T, -2e-6)) == pytest.approx(6e-6)
    tau = 0.1
    exact = 1e-3 * tau * (1 - math.exp(-3.0 / tau))
    assert metrics.iae(T, 1e-3 * np.exp(-T / tau)) == pytest.approx(exact, rel=1e-4)


def test_chattering_counts_direction_changes_per_second():
    f = 5.0  # a smooth 5 Hz sine changes direction 10 times a second
    assert metrics.chattering(T, np.sin(2 * np.pi * f * T)) == pytest.approx(2 * f, abs=0.5)
    relay = np.where(np.arange(T.size) % 2, 1.0, -1.0)  # flips every sample
    assert metrics.chattering(T, relay) == pytest.approx(1000, rel=0.01)
    assert metrics.chattering(T, np.ones_like(T)) == 0.0
    ramp = np.where(T < 1.0, np.sin(50 * T), 0.3)  # after t_from only the constant counts
    assert metrics.chattering(T, ramp, t_from=1.5) == 0.0
    assert math.isnan(metrics.chattering(T, relay, t_from=math.inf))


def test_load_response():
    t_load = 2.5
    e = np.where(T >= t_load, 40e-6 * np.exp(-(T - t_load) / 0.05), 0.0)
    peak, recovery = metrics.load_response(T, e, t_load)
    assert peak == pytest.approx(40e-6)
    assert recovery == pytest.approx(0.05 * math.log(40), abs=1.001e-3)


def test_closed_loop_uses_x_minus_x_d_of_the_same_row():
    x_d = 5e-4 * (1 - np.exp(-T / 0.1))
    x = x_d + 3e-6 * np.exp(-T / 0.2)
    v = 2.0 * np.exp(-T)
    m = metrics.closed_loop(T, x, x_d, v)
    assert m["peak_abs_e_m"] == pytest.approx(3e-6)
    assert m["settle_time_s"] == pytest.approx(0.2 * math.log(3), abs=1.001e-3)
    assert m["abs_e_at_2s_m"] == pytest.approx(3e-6 * math.exp(-10), rel=1e-3)
    assert m["peak_abs_v_V"] == pytest.approx(2.0)
    assert m["chattering_per_s"] == 0.0  # a monotone command never turns
    assert "load_peak_abs_e_m" not in m
    relay = 0.5 * np.where(np.arange(T.size) % 2, 1.0, -1.0)   # never settles: second half
    limit_cycle = metrics.closed_loop(T, x_d + 1e-4, x_d, np.where(T > 1.5, relay, 0.0))
    assert limit_cycle["settle_time_s"] == math.inf
    assert limit_cycle["chattering_per_s"] == pytest.approx(1000, rel=0.01)
    with_load = metrics.closed_loop(T, x, x_d, v, t_load=2.5)
    assert with_load["load_peak_abs_e_m"] == pytest.approx(3e-6 * math.exp(-12.5), rel=1e-3)


def test_tables():
    table = {"pid": {"peak_abs_e_m": 3.2e-6, "settle_time_s": math.inf,
                     "chattering_per_s": math.nan}}
    md = metrics.to_markdown(table)
    assert md.splitlines()[0].startswith("| controller | peak abs e [um] | settle [s]")
    assert "| pid | 3.2 | never | n/a |" in md
    assert json.loads(metrics.to_json(table))["pid"] == {
        "peak_abs_e_m": 3.2e-6, "settle_time_s": "never", "chattering_per_s": None}
