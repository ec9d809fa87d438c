"""RollStand, GaugeController and ForceController as built, driven through fmpy.

Contract (validates with no problem), the stand's outputs against its physics, the gauge delay
through the FMU, the state round trip (get/set and serialised, bit for bit, the delay buffer
included) and bad parameters refused at initialisation with their names.
"""
import math

import pytest
from fmpy.validation import validate_fmu

from conftest import require_fmu
from fmu_plant import mill_sensors, stand

NEW = ("RollStand", "GaugeController", "ForceController")
X0 = 1.0007334e-3  # set-up position of the default graphite anode for 124 um


@pytest.fixture(scope="module")
def paths(fmu_dir):
    return {name: require_fmu(fmu_dir, name) for name in NEW}


@pytest.mark.parametrize("name", NEW)
def test_validates_with_no_problem(paths, name):
    assert validate_fmu(str(paths[name])) == []


def drive_stand(h, steps, dt=1e-3):
    for k in range(steps):
        h.set(x=X0 + 2e-6 * (k % 50) / 50)
        assert h.step(dt) == 0


def test_stand_outputs_follow_the_physics_and_the_gauge_lags_by_the_distance(paths, opened):
    p = {**stand.DEFAULTS, "gauge_distance": 0.2, "cw_amplitude": 0.02, "cw_wavelength": 0.3}
    h = opened(paths["RollStand"], {"gauge_distance": 0.2, "cw_amplitude": 0.02,
                                    "cw_wavelength": 0.3, "x": X0, "v_strip": 0.5})
    history = []
    for k in range(1000):
        x = X0 + 1e-6 * (k % 7) / 7
        h.set(x=x)
        assert h.step(1e-3) == 0
        s = h.get("s_strip")
        expected = stand.roll_dict(x, s, p, stand.coating_profile(p))
        F, k_F, x_F, h_out = h.get("F", "k_F", "x_F", "h")
        assert (F, k_F, x_F) == pytest.approx((expected["F"], expected["k_F"], x), rel=1e-12)
        history.append((s, h_out))
    s_now = history[-1][0]
    # 0.2 m at 0.5 m/s: the gauge reads what was rolled 400 steps ago
    s_then, h_then = history[-401]
    assert s_then == pytest.approx(s_now - 0.2, abs=1e-12)
    assert h.get("h_gauge") == pytest.approx(h_then, rel=1e-12)
    assert h.get("tau_gauge") == pytest.approx(0.4, rel=1e-9)


@pytest.mark.parametrize("name, start, inputs", [
    ("RollStand", {"cw_amplitude": 0.02, "ecc_amplitude": 1e-6, "gauge_distance": 0.05,
                   **mill_sensors.SENSOR_SETS["realistic"]},
     lambda k: {"x": X0 + 1e-7 * (k % 9)}),
    ("GaugeController", {"gauge_distance_model": 0.05},
     lambda k: {"F_m": 3e5 + 100 * (k % 5), "x": X0, "h_gauge": 124e-6 + 1e-8 * (k % 3),
                "s_strip": 0.5e-3 * k}),
    ("ForceController", {"F_ref": 3e5},
     lambda k: {"F_m": 2.9e5 + 10 * (k % 4), "p_L": 2.6e6, "F_ref": 3e5 + 1e4 * (k > 50)}),
])
def test_state_round_trip_is_bit_exact(paths, opened, name, start, inputs):
    h = opened(paths[name], start)
    outputs = [v.name for v in h.md.modelVariables if v.causality in ("output", "local")]
    for k in range(150):
        h.set(**inputs(k))
        assert h.step(1e-3) == 0
    state, t_saved = h.fmu.getFMUstate(), h.time
    blob = h.fmu.serializeFMUstate(state)
    for k in range(150, 300):
        h.set(**inputs(k))
        assert h.step(1e-3) == 0
    first = h.get(*outputs)
    for restore in (lambda: h.fmu.setFMUstate(state),
                    lambda: h.fmu.setFMUstate(h.fmu.deSerializeFMUstate(blob))):
        restore()
        h.time = t_saved
        for k in range(150, 300):
            h.set(**inputs(k))
            assert h.step(1e-3) == 0
        assert h.get(*outputs) == first
    h.fmu.freeFMUstate(state)


@pytest.mark.parametrize("name, value, word", [
    ("eps_0", 1.2, "eps_0"), ("eps_0", -0.1, "eps_0"), ("eps_min", 0.6, "eps_min"),
    ("M", 0.0, "M"), ("M", -5e9, "M"), ("width", -0.3, "width"), ("cw_amplitude", 1.0,
                                                                 "cw_amplitude"),
    ("gauge_noise", -1e-7, "gauge_noise"), ("mill_sensor_seed", 0.5, "mill_sensor_seed")])
def test_bad_stand_parameters_are_refused_with_their_name(paths, opened, name, value, word):
    h = opened(paths["RollStand"], {name: value})
    # refused at ExitInitializationMode, the first call that sees them all: logged there, and
    # every output NaN from then on, so a host that reads them sees no plausible numbers
    assert any(f"{word} = " in e for e in h.errors())
    assert all(math.isnan(v) for v in h.get("F", "h", "h_gauge_m", "F_m"))
    assert h.step(1e-3) != 0


def test_fmpy_sees_nan_not_zeros_for_impossible_parameters(paths):
    """fmpy's simulate_fmu turns the FMU's logging off (pythonfmu then drops even its errors):
    the rows it returns must not look like a stand that ran."""
    from fmpy import simulate_fmu

    rows = simulate_fmu(str(paths["RollStand"]), start_values={"eps_0": 1.2}, stop_time=0.01,
                        step_size=1e-3, output=["F", "h"])
    assert len(rows) >= 1 and all(math.isnan(v) for v in rows[0].tolist()[1:])


def test_the_gauge_delay_is_the_threaded_strips_from_the_start(paths, opened):
    """Before any strip rolled since the start reaches the gauge, it reads the strip threaded in
    at the initial speed: the delay is gauge_distance / v_strip, not a placeholder."""
    h = opened(paths["RollStand"], {"gauge_distance": 1.0, "x": X0, "v_strip": 0.5})
    assert h.get("tau_gauge") == pytest.approx(2.0, rel=1e-12)
    for _ in range(100):
        assert h.step(1e-3) == 0
    assert h.get("tau_gauge") == pytest.approx(2.0, rel=1e-9)
    still = opened(paths["RollStand"], {"gauge_distance": 1.0, "x": X0, "v_strip": 0.0})
    for _ in range(10):
        assert still.step(1e-3) == 0
    assert still.get("tau_gauge") == pytest.approx(0.01, rel=1e-9)  # at rest: the time since t0


@pytest.mark.parametrize("name, start, word", [
    ("GaugeController", {"mode": 3.0}, "mode"), ("GaugeController", {"setup_gain": 0.2}, "setup_gain"),
    ("ForceController", {"force_source": 2.0}, "force_source"), ("ForceController", {"Kp_F": -1.0}, "Kp_F")])
def test_bad_controller_parameters_are_refused(paths, opened, name, start, word):
    h = opened(paths[name], start)
    assert h.step(1e-3) != 0
    assert any(f"{word} = " in e for e in h.errors())
