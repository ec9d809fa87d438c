"""AgcPlant.fmu as built, driven through fmpy: contract, physics, state, bad input."""
import math
import subprocess
import sys

import numpy as np
import pytest
from fmpy.validation import validate_fmu
from scipy.integrate import solve_ivp

from conftest import require_fmu
from fmu_plant import physics

P = dict(physics.DEFAULTS)
NAN, INF = float("nan"), float("inf")


@pytest.fixture(scope="module")
def plant(fmu_dir):
    return require_fmu(fmu_dir, "AgcPlant")


@pytest.fixture
def harness(plant, opened):
    return lambda start_values=None, name="plant": opened(plant, start_values, name)


def held(h, v, seconds, dt=1e-3, F_load=0.0):
    h.set(v=v, F_load=F_load)
    for _ in range(round(seconds / dt)):
        assert h.step(dt) == 0


def test_validates_with_no_problem(plant):
    assert validate_fmu(str(plant)) == []
    result = subprocess.run([sys.executable, "-m", "fmpy", "validate", str(plant)],
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr


def test_fmpy_simulate_runs_alone_and_with_an_input_file(plant, tmp_path):
    alone = subprocess.run([sys.executable, "-m", "fmpy", "simulate", str(plant),
                            "--output-file", str(tmp_path / "alone.csv")], capture_output=True, text=True)
    assert alone.returncode == 0, alone.stderr
    inputs = tmp_path / "in.csv"
    inputs.write_text('"time","v","F_load"\n0,1.0,50000\n3,1.0,50000\n')
    out = tmp_path / "out.csv"
    run = subprocess.run([sys.executable, "-m", "fmpy", "simulate", str(plant),
                          "--input-file", str(inputs), "--output-file", str(out)],
                         capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    data = np.genfromtxt(out, delimiter=",", names=True)
    assert data["xdot"][-1] == pytest.approx(physics.steady_velocity(1.0, 5e4, P), rel=1e-4)


@pytest.mark.parametrize("F_load", [0.0, 1e5])
def test_held_one_volt_gives_the_steady_flow_balance_velocity(harness, F_load):
    h = harness()
    held(h, 1.0, 3.0, F_load=F_load)
    xdot, p_L, F_f = h.get("xdot", "p_L", "F_f")
    assert p_L == pytest.approx((F_f + F_load) / P["A_c"], rel=1e-6)
    q = P["D_p"] * P["K_m"] * P["m_r"] * (1.0 - P["b_r"])
    assert xdot == pytest.approx((q - P["C_t"] * p_L) / P["A_c"], rel=1e-6)
    if F_load == 0.0:
        assert xdot == pytest.approx(0.61e-3, rel=0.02)


@pytest.mark.parametrize("v", [0.2, -0.25, 0.0, 0.2499])
def test_inside_the_dead_band_there_is_no_flow(harness, v):
    h = harness()
    held(h, v, 0.5)
    x, u, q_L, p_L = h.get("x", "u", "q_L", "p_L")
    assert (u, q_L, x, p_L) == (0.0, 0.0, 0.0, 0.0)


@pytest.mark.parametrize("v", [0.6, 1.5, 2.65, 5.0, -1.0, -3.0])
def test_steady_friction_follows_the_stribeck_curve(harness, v):
    h = harness()
    held(h, v, 2.0)
    xdot, F_f = h.get("xdot", "F_f")
    strib = P["F_c"] + (P["F_s"] - P["F_c"]) * math.exp(-abs(xdot / P["v_s"]) ** P["stribeck_exponent"])
    assert F_f == pytest.approx(math.copysign(strib, xdot) + P["sigma2"] * xdot, rel=1e-6)


def test_small_signal_oscillation_is_the_oil_column_mode(harness):
    h = harness()
    held(h, 5.0, 1.0, dt=1e-3)                      # sliding steadily at about 4 mm/s
    h.set(F_load=1000.0)
    dt, xdot = 2e-5, []
    for _ in range(1500):                           # 30 ms, about 10 periods
        assert h.step(dt) == 0
        xdot.append(h.get("xdot"))
    signal = np.array(xdot) - np.mean(xdot)
    crossings = np.flatnonzero(np.diff(np.sign(signal)) != 0)
    period = 2 * np.mean(np.diff(crossings)) * dt
    expected = math.sqrt(4 * P["beta_e"] * P["A_c"] ** 2 / (P["V_t"] * P["m_c"]))
    assert 2 * math.pi / period == pytest.approx(expected, rel=0.04)


def varied_v(t):
    return 1.5 * math.sin(2 * math.pi * 1.3 * t) + 0.4 * math.sin(2 * math.pi * 5.1 * t) - 0.2


def test_agrees_with_solve_ivp_on_a_varied_profile(harness):
    h, ref = harness(), np.zeros(4)
    for k in range(600):
        v = varied_v(k * 1e-3)
        h.set(v=v)
        assert h.step(1e-3) == 0
        sol = solve_ivp(lambda t, y: physics.derivatives(t, y, (v, 0.0), P),
                        (k * 1e-3, (k + 1) * 1e-3), ref, method="LSODA",
                        rtol=1e-11, atol=[1e-13, 1e-11, 1e-3, 1e-15])
        ref = sol.y[:, -1]
        x, p_L = h.get("x", "p_L")
        assert abs(x - ref[0]) < 1e-8 and abs(p_L - ref[2]) < 100.0, k


def test_trajectory_does_not_depend_on_the_communication_step(harness):
    coarse, fine = harness(name="coarse"), harness(name="fine")
    for k in range(500):
        v = varied_v(k * 1e-3)
        coarse.set(v=v)
        fine.set(v=v)
        assert coarse.step(1e-3) == 0
        for _ in range(10):
            assert fine.step(1e-4) == 0
        assert abs(coarse.get("x") - fine.get("x")) < 1e-8


def test_state_save_run_restore_rerun_is_bit_identical(harness):
    h = harness()
    held(h, 2.0, 0.1)
    names = ("x", "xdot", "p_L", "z", "F_f", "u", "q_L")
    state, t_saved = h.fmu.getFMUstate(), h.time
    blob = h.fmu.serializeFMUstate(state)
    held(h, -1.0, 0.05)
    first = h.get(*names)
    for restore in (lambda: h.fmu.setFMUstate(state),
                    lambda: h.fmu.setFMUstate(h.fmu.deSerializeFMUstate(blob))):
        restore()
        h.time = t_saved
        held(h, -1.0, 0.05)
        assert h.get(*names) == first
    h.fmu.freeFMUstate(state)


@pytest.mark.parametrize("name, value", [("v", NAN), ("v", INF), ("F_load", -INF), ("F_load", NAN),
                                         ("v", 1e300)])
def test_bad_input_is_refused_and_the_state_kept(harness, name, value):
    h = harness()
    held(h, 1.0, 0.02)
    before = h.get("x", "xdot", "p_L", "z")
    h.set(**{name: value})
    assert h.step(1e-3) != 0
    assert any(name in e and repr(value) in e for e in h.errors())
    assert h.get("x", "xdot", "p_L", "z") == before
    assert h.step(1e-3) == 0                         # the last good input is still held


@pytest.mark.parametrize("step", [0.0, -1e-3, NAN])
def test_non_positive_step_is_refused(harness, step):
    h = harness()
    assert h.step(step) != 0
    assert any("communicationStepSize" in e for e in h.errors())


@pytest.mark.parametrize("name, value", [("m_c", 0.0), ("V_t", -1e-3), ("beta_e", 0.0), ("F_s", 1000.0),
                                         ("b_l", 0.1), ("b_r", -0.1), ("m_r", 0.0), ("m_l", -0.5),
                                         ("max_substep", 0.0), ("sigma0", 1e300)])
def test_impossible_parameter_fails_initialisation_with_its_name(harness, name, value):
    h = harness({name: value})
    assert h.step(1e-3) != 0
    assert any(f"{name} = " in e for e in h.errors())


def test_instances_are_independent(harness):
    a, b = harness(name="a"), harness({"m_r": 0.5, "x_start": 1e-3}, name="b")
    a.set(v=1.0)
    b.set(v=1.0)
    for _ in range(200):
        assert a.step(1e-3) == 0 and b.step(1e-3) == 0
    state_a, state_b = (0.0, 0.0, 0.0, 0.0), (1e-3, 0.0, 0.0, 0.0)
    params_b = {**P, "m_r": 0.5, "x_start": 1e-3}
    for _ in range(200):
        state_a = physics.advance(state_a, (1.0, 0.0), 1e-3, P)
        state_b = physics.advance(state_b, (1.0, 0.0), 1e-3, params_b)
    assert a.get("x", "xdot", "p_L", "z") == list(state_a)
    assert b.get("x", "xdot", "p_L", "z") == list(state_b)


def test_a_process_that_ran_the_plant_exits_cleanly(plant):
    script = ("import sys; sys.path.insert(0, sys.argv[2]); from fmu_harness import Harness\n"
              "h = Harness(sys.argv[1]).start(); h.set(v=1.0)\n"
              "assert all(h.step(1e-3) == 0 for _ in range(100)); h.close()\n")
    tests = str(__import__("pathlib").Path(__file__).parent)
    result = subprocess.run([sys.executable, "-c", script, str(plant), tests], capture_output=True,
                            text=True, timeout=120)
    assert result.returncode == 0, result.stderr


def test_load_stiffness_inputs_follow_the_physics(harness):
    """k_load and x_load reach the force balance: the FMU equals physics.advance with them."""
    h = harness()
    u = (1.0, 2e5, 3e9, 1e-4)
    h.set(v=u[0], F_load=u[1], k_load=u[2], x_load=u[3])
    state = (0.0, 0.0, 0.0, 0.0)
    for _ in range(50):
        assert h.step(1e-3) == 0
        state = physics.advance(state, u, 1e-3, P)
    assert h.get("x", "xdot", "p_L", "z") == list(state)


def test_a_rolling_force_of_meganewtons_from_rest_is_integrated(harness):
    """1 MN from rest (an OverflowError before) and 8e5 N (-29.7 m/s after 1 ms before): the
    FMU equals physics.advance, and settles on the leakage creep C_t p_L / A_c."""
    for F_load in (8e5, 1e6):
        h = harness(name=f"F{F_load:g}")
        h.set(F_load=F_load)
        state = (0.0, 0.0, 0.0, 0.0)
        for _ in range(300):
            assert h.step(1e-3) == 0, h.errors()
            state = physics.advance(state, (0.0, F_load, 0.0, 0.0), 1e-3, P)
        assert h.get("x", "xdot", "p_L", "z") == list(state)
        x, xdot, p_L = h.get("x", "xdot", "p_L")
        assert xdot == pytest.approx(-P["C_t"] * p_L / P["A_c"], rel=1e-3)


def test_a_step_beyond_the_work_bound_is_discarded_with_its_cause(harness):
    """1e9 N at 1 ms: Discard naming the bristle rate, nothing changed; shorter steps go on."""
    h = harness()
    held(h, 1.0, 0.01)
    before = h.get("x", "xdot", "p_L", "z", "F_f")
    h.set(F_load=1e9)
    assert h.step(1e-3) == 2                                     # fmi2Discard
    assert "bristle relaxation rate" in h.errors()[-1] and "state kept" in h.errors()[-1]
    assert h.get("x", "xdot", "p_L", "z", "F_f") == before
    for _ in range(10):
        assert h.step(1e-5) == 0
    assert all(map(math.isfinite, h.get("x", "xdot", "p_L", "z", "F_f")))


def test_ideal_sensors_by_default_measure_exactly(harness):
    h = harness({"x_start": 1.5e-4, "p_L_start": 2e5})
    for _ in range(5):
        held(h, 1.0, 0.002)
        x, xdot, p_L, x_m, xdot_m, p_L_m = h.get("x", "xdot", "p_L", "x_m", "xdot_m", "p_L_m")
        assert (x_m, xdot_m, p_L_m) == (x, xdot, p_L)


def test_realistic_sensors_are_the_model_and_restore_bit_for_bit(harness):
    """The realistic set: x_m is fmu_plant.sensors' encoder reading of x, xdot_m its difference
    quotient; getFMUstate/serialisation restore the noise sequence exactly."""
    from types import SimpleNamespace

    from fmu_plant import sensors

    p = dict(sensors.SENSOR_SETS["realistic"], sensor_seed=4.0)
    h = harness(p)
    model = SimpleNamespace(**{v.name: v.start for v in sensors.STATES + sensors.OUTPUTS})
    sensors.reset(model, p, *h.get("x", "xdot", "p_L"))
    names = ("x_m", "xdot_m", "p_L_m")
    assert list(h.get(*names)) == [model.x_m, model.xdot_m, model.p_L_m]
    for _ in range(20):
        held(h, 1.0, 1e-3)
        sensors.measure(model, p, *h.get("x", "xdot", "p_L"), 1e-3)
        assert list(h.get(*names)) == [model.x_m, model.xdot_m, model.p_L_m]
    assert h.get("p_L_m") != h.get("p_L")
    state, t_saved = h.fmu.getFMUstate(), h.time
    blob = h.fmu.serializeFMUstate(state)
    held(h, 1.0, 0.01)
    first = h.get(*names)
    for restore in (lambda: h.fmu.setFMUstate(state),
                    lambda: h.fmu.setFMUstate(h.fmu.deSerializeFMUstate(blob))):
        restore()
        h.time = t_saved
        held(h, 1.0, 0.01)
        assert h.get(*names) == first
    h.fmu.freeFMUstate(state)


@pytest.mark.parametrize("name, value", [("sensor_delay", 5.0), ("x_noise", -1e-9),
                                         ("sensor_seed", 0.5)])
def test_impossible_sensor_parameter_fails_initialisation_with_its_name(harness, name, value):
    h = harness({name: value})
    assert h.step(1e-3) != 0
    assert any(f"{name} = " in e for e in h.errors())
