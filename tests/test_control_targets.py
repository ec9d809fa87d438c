"""The control targets (issue 7) for the adaptive controller with its default gains.

Closed loop of :func:`orchestrator.direct.simulate`: plant by RK4, controller sampled every
1 ms with zero-order hold, ``e = x - x_d``. Bounds are the targets; every number asserted is
computed from the trajectory. Each target is met twice: in a Gauss-Seidel loop (``delay=0``,
the command applied over the step it is computed for) and in a Jacobi loop (``delay=1``, as
libcosim runs it) with the controller's ``sample_delay = 1``; the FMU in the project's Jacobi
master is the same loop.

Chattering is measured as the high-pass RMS of the command after settling: ``v`` minus its
20 ms moving average. Below 5 mV (0.05 % of the drive range, 2 % of the 0.25 V dead band) the
command is smooth; the paper's structure with mu0 = 1e-5 m/s relays across the dead band at
about 300 mV.
"""
from __future__ import annotations

import itertools
from types import SimpleNamespace

import numpy as np
import pytest

from conftest import require_fmu
from fmu_common.variables import defaults
from fmu_controller import adaptive
from fmu_plant import physics
from orchestrator.direct import simulate

PLANT = physics.DEFAULTS
NOMINAL = defaults(adaptive.PARAMETERS)     # the controller's parameters
STEP = 0.5e-3          # m, the 0.5 mm step
TOL = 1e-6            # |e| < 1 um
CHATTER = 5e-3        # V, high-pass RMS of v
FRICTION = ("sigma0", "sigma1", "sigma2", "F_c", "F_s")
DELAYS = pytest.mark.parametrize("delay", [0, 1], ids=["gauss-seidel", "jacobi"])


def step_run(direction, plant=None, gains="default", t_end=3.0, delay=0):
    """The 0.5 mm step; ``delay``: the loop's (0 Gauss-Seidel, 1 Jacobi) and the controller's
    ``sample_delay``."""
    p = dict(adaptive.GAIN_SETS[gains], sample_delay=float(delay))
    if direction == "up":
        return simulate(adaptive, p, plant, lambda t: STEP, lambda t: 0.0, t_end=t_end,
                        x_ref0=0.0, delay=delay)
    return simulate(adaptive, p, plant, lambda t: 0.0, lambda t: 0.0, t_end=t_end,
                    plant_start=(STEP, 0.0, 0.0, 0.0), delay=delay)


def last_outside(t, e, tol=TOL):
    """The last time with ``|e| >= tol`` (-inf if none)."""
    bad = np.flatnonzero(np.abs(e) >= tol)
    return t[bad[-1]] if bad.size else -np.inf


def high_pass_rms(t, v, t_from, window=20):
    v = v[t >= t_from]
    mean = np.convolve(v, np.ones(window) / window, mode="valid")
    return float(np.std(v[window - 1:] - mean))


def plant_with(friction=1.0, break_points=1.0, slopes=1.0, beta_e=1.0):
    p = {name: PLANT[name] * friction for name in FRICTION}
    p.update(b_r=PLANT["b_r"] * break_points, b_l=PLANT["b_l"] * break_points,
             m_r=PLANT["m_r"] * slopes, m_l=PLANT["m_l"] * slopes,
             beta_e=PLANT["beta_e"] * beta_e)
    return p


@DELAYS
@pytest.mark.parametrize("direction, settled_from", [("up", 2.0), ("down", 2.2)])
def test_nominal_steps(direction, settled_from, delay):
    run = step_run(direction, delay=delay)
    t, e, v = run["time"], run["e"], run["v"]
    assert np.max(np.abs(e)) <= 0.02e-3
    assert last_outside(t, e) < settled_from
    assert high_pass_rms(t, v, settled_from) < CHATTER
    assert np.max(np.abs(v)) <= 10.0  # v_max
    assert abs(run["x"][-1] - (STEP if direction == "up" else 0.0)) < TOL


SINGLE = [dict(friction=f) for f in (1.3, 0.7)] + [dict(break_points=b) for b in (1.3, 0.7)] \
    + [dict(slopes=s) for s in (0.8, 1.2)] + [dict(beta_e=b) for b in (1.2, 0.8)]
COMBINED = [dict(friction=f, break_points=b, slopes=s, beta_e=k) for f, b, s, k
            in itertools.product((1.3, 0.7), (1.3, 0.7), (0.8, 1.2), (1.2, 0.8))]


def check_model_error(direction, error, delay):
    run = step_run(direction, plant_with(**error), delay=delay)
    t, e, v = run["time"], run["e"], run["v"]
    assert last_outside(t, e) < 2.5, error
    # no limit cycle: after 2.5 s neither v nor e oscillates
    assert high_pass_rms(t, v, 2.5) < CHATTER, error
    assert np.ptp(e[t >= 2.5]) < 0.2 * TOL, error


@DELAYS
@pytest.mark.parametrize("error", SINGLE, ids=str)
@pytest.mark.parametrize("direction", ["up", "down"])
def test_model_error_alone(direction, error, delay):
    check_model_error(direction, error, delay)


@DELAYS
@pytest.mark.parametrize("error", COMBINED, ids=str)
@pytest.mark.parametrize("direction", ["up", "down"])
def test_model_errors_combined(direction, error, delay):
    check_model_error(direction, error, delay)


@DELAYS
def test_load_step(delay):
    F_load, t_load = 2e5, 2.5
    run = simulate(adaptive, dict(adaptive.GAIN_SETS["default"], sample_delay=float(delay)),
                   None, lambda t: STEP, lambda t: F_load if t >= t_load else 0.0, t_end=5.0,
                   x_ref0=0.0, delay=delay)
    t, e, v = run["time"], run["e"], run["v"]
    after = t >= t_load
    peak = np.max(np.abs(e[after]))
    assert peak < 50e-6
    assert last_outside(t, e) < t_load + 0.5
    assert high_pass_rms(t, v, t_load + 0.5) < CHATTER
    # the physical floor: no sampled controller beats the static compression of the oil column
    k_oil = 4.0 * PLANT["beta_e"] * PLANT["A_c"] ** 2 / PLANT["V_t"]
    assert peak > F_load / k_oil
    # the lumped force is recovered; at rest its split into friction and load is not
    # observable (the observer's switching term moves z_hat, the load estimate the rest)
    last = SimpleNamespace(**{name: run[name][-1] for name in ("z_hat", "sigma0_hat",
                                                                "sigma1_hat", "sigma2_hat")})
    F_f_hat = adaptive.friction_estimate(last, run["xdot"][-1], NOMINAL)[0]
    assert run["F_load_hat"][-1] + F_f_hat == pytest.approx(F_load + run["F_f"][-1], rel=0.01)


def test_paper_structure_tracks_the_nominal_plant_but_loses_the_load():
    """GAIN_SETS["paper_structure"] (kappa = 1, no load estimate, no dead-band learning) meets
    the nominal step targets; under the 200 kN step it has nothing to hold the load with."""
    run = step_run("up", gains="paper_structure")
    assert np.max(np.abs(run["e"])) <= 0.02e-3 and last_outside(run["time"], run["e"]) < 2.0
    loaded = simulate(adaptive, adaptive.GAIN_SETS["paper_structure"], None, lambda t: STEP,
                      lambda t: 2e5 if t >= 2.5 else 0.0, t_end=3.5, x_ref0=0.0)
    assert np.max(np.abs(loaded["e"][loaded["time"] >= 2.5])) > 1e-3   # loses track


def test_jacobi_loop_needs_the_predictor():
    """Without sample_delay the Jacobi loop is unstable: v saturates, x ends far off."""
    p = adaptive.GAIN_SETS["default"]
    run = simulate(adaptive, p, None, lambda t: STEP, lambda t: 0.0, t_end=1.0, x_ref0=0.0,
                   delay=1)
    assert np.max(np.abs(run["v"])) == NOMINAL["v_max"]
    assert np.max(np.abs(run["e"][run["time"] >= 0.5])) > 100e-6


def test_fmu_in_a_jacobi_master_reaches_the_set_point(fmu_dir):
    """AdaptiveBacksteppingController.fmu with sample_delay = 1 in the project's fmpy master,
    coupling="jacobi" (libcosim's scheme): the 0.5 mm set-point within 1 um at 3 s, on the
    trajectory of the FMI-free Jacobi loop."""
    from orchestrator.system import agc_system

    system = agc_system(require_fmu(fmu_dir, "AgcPlant"),
                        require_fmu(fmu_dir, "AdaptiveBacksteppingController"),
                        controller_start={"sample_delay": 1.0})
    result = system.run(3.0, 1e-3, inputs={"controller.x_ref": STEP}, coupling="jacobi",
                        record=["plant.x"], progress=False)
    x = np.asarray(result["plant.x"])
    assert abs(x[-1] - STEP) < TOL
    # the controller initialises on x_ref: its prefilter starts at rest on the set-point
    direct = simulate(adaptive, {"sample_delay": 1.0}, None, lambda t: STEP, lambda t: 0.0,
                      t_end=3.0, x_ref0=STEP, delay=1)
    assert np.allclose(x, direct["x"], rtol=0.0, atol=1e-12)
