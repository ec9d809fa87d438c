"""orchestrator.experiment.metrics on constructed signals with known answers."""
import json
import math

import numpy as np
import pytest

from orchestrator.experiment import metrics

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
    # a steady offset (backstepping stuck in the dead band): no swing, no cycle
    assert not metrics.limit_cycle(T, np.full(T.size, 93e-6), np.full(T.size, 0.2), t_from)["cycle"]
    # a transient that dies out in the first half of the window
    decaying = 0.3 + 0.4 * np.sin(2 * np.pi * 25 * T) * np.exp(-40 * (T - t_from).clip(0))
    lc = metrics.limit_cycle(T, np.zeros(T.size), decaying, t_from)
    assert lc["v_pp"] > metrics.LC_V_PP and not lc["cycle"]
    # e hunting by 2 um at 5 Hz with a smooth command and the reference at rest
    assert metrics.limit_cycle(T, 2e-6 * np.sin(2 * np.pi * 5 * T), np.full(T.size, 0.2),
                               t_from, x_d=np.full(T.size, 5e-4))["cycle"]


def test_noise_is_not_a_limit_cycle():
    """Regression: sensor noise through a stable loop swings v by far more than
    LC_V_PP and changes its sign every few samples, but repeats nothing."""
    rng = np.random.default_rng(0)
    t_from = T[-1] - 0.5
    for sigma in (1e-3, 0.1, 1.0):            # V: from a few mV to a volt of noise
        noise = 0.2 + sigma * rng.standard_normal(T.size)
        lc = metrics.limit_cycle(T, 0.3e-6 * rng.standard_normal(T.size), noise, t_from)
        assert not lc["cycle"], (sigma, lc)
    # filtered noise (what a loop passes on) is no more periodic
    smooth = np.convolve(rng.standard_normal(T.size + 19), np.ones(20) / 20, mode="valid")
    lc = metrics.limit_cycle(T, np.zeros(T.size), 0.2 + smooth, t_from)
    assert lc["v_pp"] > metrics.LC_V_PP and not lc["cycle"]


def test_a_moving_reference_is_not_scored_as_a_limit_cycle():
    """Regression: an error that follows a sine set-point, or a step still being
    shaped, is the forced response; the old score called it a limit cycle."""
    x_d = 0.25e-3 * (1 - np.cos(2 * np.pi * 0.5 * T))
    e = 5e-6 * np.sin(2 * np.pi * 0.5 * T + 0.3) + 1e-6 * np.sin(2 * np.pi * 1.5 * T)
    v = 3.0 * np.sin(2 * np.pi * 0.5 * T + 1.0)
    lc = metrics.limit_cycle(T, e, v, T[-1] - 0.5, x_d=x_d)
    assert not lc["cycle"] and not lc["judged"]
    # once the reference rests, the window is judged: a 10 Hz hunting of the loop is a cycle
    at_rest = np.where(T < 2.0, x_d, x_d[T < 2.0][-1])
    hunting = 3e-6 * np.sin(2 * np.pi * 10 * T)
    lc = metrics.limit_cycle(T, hunting, v, T[-1] - 0.5, x_d=at_rest)
    assert lc["judged"] and lc["cycle"]


def test_a_long_communication_step_is_judged_on_enough_samples():
    """Regression: at a 0.3 s step the last 0.5 s hold two samples; the bang-bang
    loop (+-10 V, e from -0.3 to 2.2 mm) must still score as a limit cycle."""
    t = np.linspace(0.0, 3.0, 11)
    e = np.array([0, -0.176, 2.021, -0.355, 2.081, -0.231, 2.214, -0.096, 1.51, -0.8, 1.645]) * 1e-3
    v = np.array([0, 0, 10, -10, 10, -10, 10, -10, 6.7, -10, 10.0])
    x_d = np.array([0, 0.176, 0.424, 0.489, 0.499, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5]) * 1e-3
    lc = metrics.limit_cycle(t, e, v, t[-1] - metrics.LC_WINDOW, x_d=x_d)
    assert lc["cycle"] and lc["samples"] >= metrics.LC_MIN_SAMPLES - 1
    assert metrics.closed_loop(t, x_d + e, x_d, v)["limit_cycle"]


def test_empty_windows_give_nan_not_an_error():
    """Regression: an F_load event at t = 0 leaves nothing before the load:
    settle_time raised IndexError."""
    assert math.isnan(metrics.settle_time([], []))
    m = metrics.closed_loop(T, np.zeros(T.size), np.zeros(T.size), np.zeros(T.size), t_load=0.0)
    assert math.isnan(m["peak_abs_e_m"]) and math.isnan(m["settle_time_s"])
    assert m["load_peak_abs_e_m"] == 0.0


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


@pytest.mark.parametrize("controller", ["PidController", "BacksteppingController"])
def test_real_loops_on_a_sine_set_point_are_not_limit_cycles(fmu_dir, controller):
    """Regression: PID and backstepping following a 0.5 Hz sine were scored
    "limit cycle: yes". A noisy measurement of the same stable PID loop is not one either."""
    from conftest import require_fmu
    from orchestrator.master.system import agc_system

    system = agc_system(require_fmu(fmu_dir, "AgcPlant"), require_fmu(fmu_dir, controller))
    result = system.run(3.0, 1e-3, progress=False, input_functions={
        "controller.x_ref": lambda t: 0.25e-3 * (1 - math.cos(2 * math.pi * 0.5 * t))})
    x, x_d, v = result["plant.x"], result["controller.x_d"], result["controller.v"]
    assert np.ptp(v[-500:]) > metrics.LC_V_PP          # the command does swing
    assert not metrics.from_result(result)["limit_cycle"]
    if controller == "PidController":   # + 1 um RMS sensor noise, as the PID sees it (Kp e)
        rng = np.random.default_rng(1)
        noisy = v + 8e4 * 1e-6 * rng.standard_normal(v.size)
        settled = system.run(3.0, 1e-3, inputs={"controller.x_ref": 5e-4}, progress=False)
        e = settled["plant.x"] - settled["controller.x_d"] + 1e-6 * rng.standard_normal(v.size)
        lc = metrics.limit_cycle(settled.time, e, settled["controller.v"] + noisy - v,
                                 2.5, x_d=settled["controller.x_d"])
        assert lc["judged"] and lc["v_pp"] > metrics.LC_V_PP and not lc["cycle"], lc


def test_oscillates_is_limit_cycle_over_the_last_window():
    """The convenience every caller uses is the one score over the last LC_WINDOW s."""
    t = np.arange(0.0, 3.0 + 5e-4, 1e-3)
    relay = 0.3 * np.sign(np.sin(2 * np.pi * 20 * t))
    e = np.zeros_like(t)
    assert metrics.oscillates(t, e, relay)
    assert metrics.oscillates(t, e, relay) == metrics.limit_cycle(
        t, e, relay, t[-1] - metrics.LC_WINDOW)["cycle"]
    assert not metrics.oscillates(t, e, np.where(t < 2.4, relay, 0.0))  # stopped before the window
