"""Tests of the FMI-free closed loop (:mod:`orchestrator.experiment.direct`)."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from fmu_common.variables import Var
from fmu_controller import adaptive, common, prefilter
from fmu_plant import physics
from orchestrator.experiment.direct import COLUMNS, simulate

PLANT = physics.DEFAULTS


def constant_law(v_of_t):
    """A law that commands ``v_of_t(k)`` at its k-th sample and only runs the prefilter."""
    def reset(s, p, x_ref, x, xdot, p_L):
        prefilter.store(s, prefilter.at_rest(x_ref))
        s.k, s.v, s.e = 0.0, 0.0, x - s.x_d

    def update(s, p, x_ref, x, xdot, p_L, dt):
        s.v = v_of_t(int(s.k))
        s.e = x - s.x_d
        s.k += 1.0
        prefilter.advance(s, x_ref, p["ref_omega"], dt)

    return SimpleNamespace(PARAMETERS=common.SHARED_PARAMETERS,
                           STATES=common.PREFILTER_STATES, OUTPUTS=(Var("k", "1", 0.0, "n"),),
                           validate=lambda p: [], reset=reset, update=update)


def test_rows_follow_the_convention():
    law = constant_law(lambda k: 2.0 if k < 5 else -1.0)
    run = simulate(law, None, None, lambda t: 1e-3, lambda t: 1e4 * (t >= 0.003),
                   dt=1e-3, t_end=0.01)
    assert set(COLUMNS) <= set(run) and "k" in run
    assert np.allclose(run["time"], np.arange(11) * 1e-3)
    state = (0.0, 0.0, 0.0, 0.0)
    for k in range(11):  # plant state at t_k, v_k held over [t_k, t_k+dt], load sampled at t_k
        assert (run["x"][k], run["xdot"][k], run["p_L"][k], run["z"][k]) == state
        v = 2.0 if k < 5 else -1.0
        assert run["v"][k] == v
        assert run["u"][k] == physics.dead_zone(v, PLANT["m_r"], PLANT["m_l"], PLANT["b_r"],
                                                PLANT["b_l"])
        assert run["F_f"][k] == physics.friction_force(state[1], state[3], PLANT)
        state = physics.advance(state, (v, 1e4 * (k * 1e-3 >= 0.003)), 1e-3, PLANT)
    # x_d(t_k): the exact ZOH prefilter from rest on x_ref0 = x(0) = 0
    expected = [1e-3 * prefilter.step_response(k * 1e-3, 10.0) for k in range(11)]
    assert np.allclose(run["x_d"], expected, rtol=1e-9, atol=1e-18)
    assert np.array_equal(run["e"], run["x"] - run["x_d"])
    assert np.array_equal(run["k"], np.arange(1, 12))  # recorded after the sample


def test_plant_start_and_x_ref0():
    law = constant_law(lambda k: 0.0)
    run = simulate(law, None, {"x_start": 2e-4}, lambda t: 0.0, lambda t: 0.0, t_end=0.002)
    assert run["x"][0] == 2e-4 and run["x_d"][0] == 2e-4   # defaults: plant's x_start
    run = simulate(law, None, None, lambda t: 0.0, lambda t: 0.0, t_end=0.002,
                   plant_start=(1e-4, 0.0, 1e5, 0.0), x_ref0=3e-4)
    assert run["x"][0] == 1e-4 and run["p_L"][0] == 1e5 and run["x_d"][0] == 3e-4


def test_unknown_couplings_and_sensor_values_are_refused():
    law = constant_law(lambda k: 0.0)
    with pytest.raises(ValueError, match="coupling"):
        simulate(law, None, None, lambda t: 0.0, lambda t: 0.0, t_end=0.01, coupling="newton")
    with pytest.raises(ValueError, match="sensor_delay"):
        simulate(law, None, None, lambda t: 0.0, lambda t: 0.0, t_end=0.01,
                 sensors={"sensor_delay": 4.0})


def test_impossible_controller_parameters_are_refused():
    with pytest.raises(ValueError, match="k1"):
        simulate(adaptive, {"k1": -1.0}, None, lambda t: 0.0, lambda t: 0.0, t_end=0.01)


def test_adaptive_outputs_are_recorded():
    run = simulate(adaptive, None, None, lambda t: 5e-4, lambda t: 0.0, t_end=0.05, x_ref0=0.0)
    for spec in adaptive.OUTPUTS:
        assert run[spec.name].shape == run["time"].shape and np.all(np.isfinite(run[spec.name]))


def test_jacobi_delay_applies_the_previous_command():
    """delay=1: over [t_k, t_k+dt] the plant applies v_{k-1} (over the first step the law's
    output after reset), as in a Jacobi master; the v column is still the command computed."""
    law = constant_law(lambda k: 2.0 if k < 5 else -1.0)
    run = simulate(law, None, None, lambda t: 1e-3, lambda t: 0.0, t_end=0.01, delay=1)
    state = (0.0, 0.0, 0.0, 0.0)
    for k in range(11):
        assert (run["x"][k], run["xdot"][k], run["p_L"][k], run["z"][k]) == state
        assert run["v"][k] == (2.0 if k < 5 else -1.0)
        applied = 0.0 if k == 0 else run["v"][k - 1]
        assert run["u"][k] == physics.dead_zone(applied, PLANT["m_r"], PLANT["m_l"],
                                                PLANT["b_r"], PLANT["b_l"])
        state = physics.advance(state, (applied, 0.0), 1e-3, PLANT)
    gauss_seidel = simulate(law, None, None, lambda t: 1e-3, lambda t: 0.0, t_end=0.01)
    assert not np.array_equal(gauss_seidel["x"], run["x"])


def test_plant_first_steps_the_plant_before_the_law_samples():
    """coupling="plant-first": over [t_k, t_k+dt] the plant applies the command computed at the
    previous sample (the law's reset output first); the law's sample k sees the plant at
    t_k+1. Rows: plant state at t_k, x_d of the law's clock t_k."""
    law = constant_law(lambda k: 2.0 if k < 5 else -1.0)
    run = simulate(law, None, None, lambda t: 1e-3, lambda t: 0.0, t_end=0.01,
                   coupling="plant-first")
    state = (0.0, 0.0, 0.0, 0.0)
    for k in range(11):
        assert (run["x"][k], run["xdot"][k], run["p_L"][k], run["z"][k]) == state
        applied = 0.0 if k == 0 else run["v"][k - 1]
        assert run["u"][k] == physics.dead_zone(applied, PLANT["m_r"], PLANT["m_l"],
                                                PLANT["b_r"], PLANT["b_l"])
        state = physics.advance(state, (applied, 0.0), 1e-3, PLANT)
    assert np.allclose(run["x_d"], [1e-3 * prefilter.step_response(k * 1e-3, 10.0)
                                    for k in range(11)], rtol=1e-9, atol=1e-18)


def test_the_law_sees_the_measured_values_and_e_is_the_true_error():
    """With sensors the law's inputs are fmu_plant.sensors' readings (recorded as x_m, xdot_m,
    p_L_m), the recorded x and e are the true ones."""
    from fmu_plant import sensors

    seen = []
    law = constant_law(lambda k: 1.0)
    update = law.update
    law.update = lambda s, p, x_ref, x, xdot, p_L, dt: (seen.append((x, xdot, p_L)),
                                                        update(s, p, x_ref, x, xdot, p_L, dt))
    noisy = dict(sensors.SENSOR_SETS["realistic"], sensor_seed=3.0)
    run = simulate(law, None, None, lambda t: 0.0, lambda t: 0.0, t_end=0.02, sensors=noisy)
    assert np.array_equal(np.array(seen), np.column_stack([run["x_m"], run["xdot_m"],
                                                           run["p_L_m"]]))
    assert not np.array_equal(run["x_m"], run["x"])
    assert np.array_equal(run["e"], run["x"] - run["x_d"])
    ideal = simulate(law, None, None, lambda t: 0.0, lambda t: 0.0, t_end=0.02)
    assert np.array_equal(ideal["x_m"], ideal["x"]) and np.array_equal(ideal["p_L_m"],
                                                                         ideal["p_L"])


@pytest.mark.parametrize("delay", [2, -1, 0.5])
def test_unknown_delays_are_refused(delay):
    with pytest.raises(ValueError, match="delay"):
        simulate(constant_law(lambda k: 0.0), None, None, lambda t: 0.0, lambda t: 0.0,
                 t_end=0.01, delay=delay)
