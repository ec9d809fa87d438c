"""Tests of the paper's full-state law (:mod:`fmu_controller.adaptive_full_state`), the path of
the adaptive controller with ``state_feedback = 1``: ``P`` is ``GAIN_SETS["full_state"]`` (the
previous default, tuned on ideal sensors) with ``sample_delay = 0`` (Gauss-Seidel)."""
from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from fmu_common.variables import defaults
from fmu_controller import adaptive
from fmu_plant import physics
from loop_jacobian import one_step_map, spectral_radius_at
from orchestrator.experiment.direct import simulate

P = dict(defaults(adaptive.PARAMETERS), **adaptive.GAIN_SETS["full_state"], sample_delay=0.0)
PLANT = physics.DEFAULTS


def fresh(p=P, x_ref=0.0, x=0.0, xdot=0.0, p_L=0.0):
    s = SimpleNamespace()
    adaptive.reset(s, p, x_ref, x, xdot, p_L)
    return s


def test_observer_is_stepped_exactly_at_high_velocity():
    # |x2|/g dt = 0.05 * 5e8/2500 * 1e-3 = 10: forward Euler would multiply z_hat by -9
    p = dict(P, mu0=0.0)
    s = fresh(p)
    s.z_hat = -5e-6
    adaptive.update(s, p, 0.0, 0.0, 0.05, 0.0, 1e-3)
    g = adaptive.stribeck_g(0.05, p)
    assert s.z_hat == pytest.approx(g, rel=1e-3)  # settled on the sliding value g sign(x2)


@pytest.mark.parametrize("omega_L", [1e9, P["omega_L"]])
def test_flow_and_load_are_recovered_from_two_samples_of_the_plant(omega_L):
    """The volume balance gives the delivered dead-zone output, the exact oil-column model the
    force: a plant at rest under a 100 kN load step and a held 2 V command. The load estimate
    is that force through a first-order filter of bandwidth omega_L (1e9: the one-step value)."""
    p = dict(P, Gamma_u=0.0, omega_L=omega_L)
    s = fresh(p)
    state, F_load, v = (0.0, 0.0, 0.0, 0.0), 1e5, 2.0
    for _ in range(3):
        adaptive.update(s, p, 0.0, state[0], state[1], state[2], 1e-3)
        s.v = s.v_last = v                         # hold a known command instead
        state = physics.advance(state, (v, F_load), 1e-3, PLANT)
    adaptive.update(s, p, 0.0, state[0], state[1], state[2], 1e-3)
    u = physics.dead_zone(v, PLANT["m_r"], PLANT["m_l"], PLANT["b_r"], PLANT["b_l"])
    assert s.u_delivered == pytest.approx(u, rel=1e-2)  # friction varies within the step
    # lumped force minus the friction estimate: the load, up to the friction estimate's error,
    # filtered over the three steps measured so far
    filtered = F_load * -math.expm1(-omega_L * 3e-3)
    assert abs(s.F_load_hat - filtered) < PLANT["F_s"]


# Each adaptive law alone, on a plant whose parameter differs from the controller's nominal
# value: the estimate moves towards the true value, i.e. its term of V3 decreases.
BASE = dict(P, **adaptive.GAIN_SETS["paper_structure"])
BASE.update(delta0=0.0, delta1=0.0, delta2=0.0, gamma1=0.0, gamma2=0.0, gamma3=0.0,
            gamma4=0.0, Gamma=0.0)
LAWS = [
    ("sigma0_hat", "delta0", 1e12, "sigma0", 1.3, lambda p: p["sigma0"]),
    ("sigma1_hat", "delta1", 1e12, "sigma1", 1.3, lambda p: p["sigma1"]),
    ("sigma2_hat", "delta2", 1e12, "sigma2", 1.3, lambda p: p["sigma2"]),
    ("sigma2_hat", "delta2", 1e12, "sigma2", 0.7, lambda p: p["sigma2"]),
    ("beta_hat", "gamma1", 1e-12, "K_m", 1.2, lambda p: 1.0 / adaptive.coefficients(p)[0]),
    ("beta_hat", "gamma1", 1e-12, "K_m", 0.8, lambda p: 1.0 / adaptive.coefficients(p)[0]),
    ("alpha2_hat", "gamma2", 1e6, "beta_e", 1.2, lambda p: adaptive.coefficients(p)[1]),
    ("alpha3_hat", "gamma3", 1e-3, "C_t", 3.0, lambda p: adaptive.coefficients(p)[2]),
    ("theta2_hat", "Gamma", 1e-3, "b_r", 1.3, lambda p: p["m_r"] * p["b_r"]),
    ("theta2_hat", "Gamma", 1e-3, "b_r", 0.7, lambda p: p["m_r"] * p["b_r"]),
]


@pytest.mark.parametrize("estimate, gain, value, name, factor, true_value", LAWS)
def test_each_adaptive_law_moves_its_estimate_towards_the_truth(estimate, gain, value, name,
                                                                factor, true_value):
    plant = dict(PLANT, **{name: PLANT[name] * factor})
    run = simulate(adaptive, dict(BASE, **{gain: value}), plant, lambda t: 5e-4,
                   lambda t: 0.0, t_end=0.6)
    start, end = run[estimate][0], run[estimate][-1]
    target = true_value(dict(P, **plant))
    assert abs(end - target) < abs(start - target)
    assert abs(end - start) > 1e-12 * abs(start)  # well above rounding


def test_disturbance_bound_only_grows_while_z3_is_not_zero():
    run = simulate(adaptive, dict(BASE, gamma4=1.0), None, lambda t: 5e-4, lambda t: 0.0,
                   t_end=0.3)
    assert np.all(np.diff(run["D_hat"]) >= 0.0) and run["D_hat"][-1] > 0.0


def test_paper_gains_read_in_si_do_not_track():
    """Documenting GAIN_SETS["paper"]: gamma1 = 0.02 drives beta_hat to its projection bound
    within 50 ms, mu0 = 0.01 m/s drives z_hat to its bound, and with 3 V/m of position gain
    the piston drifts far from the 0.5 mm step (the wrong way, here)."""
    p = dict(P, **adaptive.GAIN_SETS["paper"])
    run = simulate(adaptive, p, None, lambda t: 5e-4, lambda t: 0.0, t_end=3.0)
    alpha1 = adaptive.coefficients(p)[0]
    i50 = int(0.05 / 1e-3)
    assert run["beta_hat"][i50] == pytest.approx(1.0 / (alpha1 * p["proj_ratio"]))
    assert np.max(np.abs(run["z_hat"])) == pytest.approx(
        p["proj_ratio"] * p["F_s"] / p["sigma0"])
    assert np.max(np.abs(run["e"][run["time"] >= 2.0])) > 100e-6   # target: 1 um


# The sampled loop linearised: plant and controller without friction and dead band (their
# linear core), Jacobian of the one-step map by central differences, at rest.
DYNAMIC = ("F_load_hat", "x_last", "xdot_last", "p_L_last", "v_last", "F_f_hat_last")
LINEAR = dict(sigma0=1.0, sigma1=0.0, sigma2=0.0, F_c=1e6, F_s=1e6, b_r=0.0, b_l=0.0,
              m_r=1.0, m_l=1.0)


def spectral_radius(gains, slope, beta_e, dt=1e-3, delay=0):
    """Largest |eigenvalue| of the loop at rest; ``delay=1``: the plant applies the previous
    command (a Jacobi master), which then is a state of the loop too."""
    pc = dict(P, **gains)
    pc.update(LINEAR, mu0=0.0, Gamma_u=0.0)
    pp = dict(PLANT, **LINEAR)
    pp.update(m_r=slope, m_l=slope, beta_e=PLANT["beta_e"] * beta_e)
    step, names, vec = one_step_map(adaptive, pc, pp, dt, delay)
    for _ in range(50):
        vec = step(vec)
    memory = DYNAMIC + (("v",) if delay else ())
    keep = [0, 1, 2] + [4 + names.index(n) for n in memory]    # x, xdot, p_L and the memory
    return spectral_radius_at(step, vec, keep, (1e-9, 1e-8, 1.0))


def test_sampled_loop_is_stable_over_slope_and_bulk_modulus_errors():
    """Default gains: stable over +-20 % slope and beta_e; the paper's full cancellation
    (kappa = 1) and the default gains doubled are not (the 339 Hz mode sampled at 1 kHz)."""
    grid = [(s, b) for s in (0.8, 1.0, 1.2) for b in (0.8, 1.0, 1.2)]
    default = adaptive.GAIN_SETS["full_state"]
    assert max(spectral_radius(default, s, b) for s, b in grid) < 1.0
    assert spectral_radius(dict(default, kappa=1.0), 1.2, 1.2) > 1.0
    assert spectral_radius(dict(default, k1=240.0, k2=500.0, k3=820.0), 1.0, 1.0) > 1.0


def test_predictor_restores_the_loop_in_a_jacobi_master():
    """sample_delay = 1 in a Jacobi master (command applied one sample later): with the model
    exact the loop is the Gauss-Seidel loop one sample later (the same eigenvalues plus 0),
    and it stays stable over +-20 % beta_e. Without the predictor, or with it in a
    Gauss-Seidel master, the loop is unstable. (Slope and beta_e +20 % together reach about
    1.11 here, without the dead-band learning that the full loop has.)"""
    default = dict(adaptive.GAIN_SETS["full_state"], sample_delay=0.0)
    jacobi = dict(default, sample_delay=1.0)
    assert spectral_radius(jacobi, 1.0, 1.0, delay=1) == pytest.approx(
        spectral_radius(default, 1.0, 1.0), rel=1e-4)
    assert max(spectral_radius(jacobi, 1.0, b, delay=1) for b in (0.8, 1.2)) < 1.0
    assert spectral_radius(default, 1.0, 1.0, delay=1) > 1.0
    assert spectral_radius(jacobi, 1.0, 1.0) > 1.0
