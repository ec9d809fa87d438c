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


def test_chatter_rms_separates_smooth_from_switching():
    smooth = 0.3 + 0.5 * np.sin(2 * np.pi * 1.0 * T)        # a 1 Hz command, volts
    switching = smooth + 0.01 * (-1.0) ** np.arange(T.size)  # plus +-10 mV every sample
    assert metrics.chatter_rms(T, smooth, 2.0) < 1e-3
    assert metrics.chatter_rms(T, switching, 2.0) == pytest.approx(0.01, rel=0.05)
    assert metrics.chatter_rms(T, np.where(T < 1.0, switching, smooth), 0.0, 1.0) \
        == pytest.approx(0.01, rel=0.05)
    assert math.isnan(metrics.chatter_rms(T, switching, 1.0, 1.01))  # shorter than the window


def test_limit_cycle_on_constructed_signals():
    t_from = T[-1] - 0.5
    relay = 0.3 + 0.4 * np.sign(np.sin(2 * np.pi * 25 * T))          # across the dead band
    hunting = 3e-6 * np.sin(2 * np.pi * 25 * T - 1.0)
    assert metrics.limit_cycle(T, hunting, relay, t_from)["cycle"]
    # the same swing in v alone (e inside 1 um) is still a limit cycle
    assert metrics.limit_cycle(T, 0.1 * hunting, relay, t_from)["cycle"]
    # a steady offset (backstepping stuck in the dead band) leaves the band once: no cycle
    assert not metrics.limit_cycle(T, np.full(T.size, 93e-6), np.full(T.size, 0.2), t_from)["cycle"]
    # a transient that dies out in the first half of the window
    decaying = 0.3 + 0.4 * np.sin(2 * np.pi * 25 * T) * np.exp(-40 * (T - t_from).clip(0))
    lc = metrics.limit_cycle(T, np.zeros(T.size), decaying, t_from)
    assert lc["v_pp"] > metrics.LC_V_PP and not lc["cycle"]
    # small noise changes sign often but swings by a few mV
    rng = np.random.default_rng(0)
    noise = 0.2 + 1e-3 * rng.standard_normal(T.size)
    assert not metrics.limit_cycle(T, np.zeros(T.size), noise, t_from)["cycle"]
    # e leaving the band repeatedly with a smooth command
    assert metrics.limit_cycle(T, 2e-6 * np.sin(2 * np.pi * 5 * T), np.full(T.size, 0.2),
                              t_from)["e_excursions"] >= 2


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
    assert m["chatter_rms_V"] < 1e-4 and not m["limit_cycle"]  # a smooth command
    assert "load_peak_abs_e_m" not in m
    relay = 0.5 * np.where(np.arange(T.size) % 2, 1.0, -1.0)   # never settles: second half
    limit_cycle = metrics.closed_loop(T, x_d + 1e-4, x_d, np.where(T > 1.5, relay, 0.0))
    assert limit_cycle["settle_time_s"] == math.inf
    assert limit_cycle["chatter_rms_V"] == pytest.approx(0.5, rel=0.05)
    assert limit_cycle["limit_cycle"]
    with_load = metrics.closed_loop(T, x, x_d, v, t_load=2.5)
    assert with_load["load_peak_abs_e_m"] == pytest.approx(3e-6 * math.exp(-12.5), rel=1e-3)


def test_tables():
    table = {"pid": {"peak_abs_e_m": 3.2e-6, "settle_time_s": math.inf,
                     "chatter_rms_V": math.nan}}
    md = metrics.to_markdown(table)
    assert md.splitlines()[0].startswith("| controller | peak abs e [um] | settle [s]")
    assert "| pid | 3.2 | never | n/a |" in md
    assert json.loads(metrics.to_json(table))["pid"] == {
        "peak_abs_e_m": 3.2e-6, "settle_time_s": "never", "chatter_rms_V": None}
