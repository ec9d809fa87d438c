"""Tests of the adaptive backstepping law (:mod:`fmu_controller.adaptive`)."""
from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from fmu_common.units import BASE_UNITS
from fmu_common.variables import defaults
from fmu_controller import adaptive, common, prefilter
from fmu_plant import physics
from orchestrator.direct import simulate

P = defaults(adaptive.PARAMETERS)
PLANT = physics.DEFAULTS
INTERFACE_GAINS = ("k1", "k2", "k3", "mu0", "lambda1", "delta0", "delta1", "delta2", "gamma1",
                   "gamma2", "gamma3", "gamma4", "Gamma", "e0")
INTERFACE_ESTIMATES = ("z_hat", "sigma0_hat", "sigma1_hat", "sigma2_hat", "beta_hat",
                       "alpha2_hat", "alpha3_hat", "D_hat", "theta1_hat", "theta2_hat",
                       "theta3_hat", "theta4_hat")


def fresh(p=P, x_ref=0.0, x=0.0, xdot=0.0, p_L=0.0):
    s = SimpleNamespace()
    adaptive.reset(s, p, x_ref, x, xdot, p_L)
    return s


def test_rows_follow_the_interface():
    names = [v.name for v in adaptive.PARAMETERS + adaptive.STATES + adaptive.OUTPUTS]
    port_names = [v.name for v in common.INPUTS + common.OUTPUTS]
    assert len(set(names + port_names)) == len(names) + len(port_names)
    assert set(INTERFACE_GAINS) <= {v.name for v in adaptive.PARAMETERS}
    assert set(INTERFACE_ESTIMATES) <= {v.name for v in adaptive.OUTPUTS}
    assert set(common.PREFILTER_STATES) <= set(adaptive.STATES)
    for spec in adaptive.PARAMETERS + adaptive.STATES + adaptive.OUTPUTS:
        assert spec.unit in BASE_UNITS, spec
    for name, gains in adaptive.GAIN_SETS.items():
        p = dict(P, **gains)
        assert set(gains) <= set(P), name
        assert adaptive.validate(p) == [], name


def test_paper_gain_set_is_the_papers_section_4():
    paper = adaptive.GAIN_SETS["paper"]
    assert (paper["k1"], paper["k2"], paper["k3"]) == (12.0, 25.0, 41.0)
    assert (paper["mu0"], paper["lambda1"]) == (0.01, 13.0)
    assert (paper["delta0"], paper["delta1"], paper["delta2"]) == (0.05, 0.03, 0.08)
    assert (paper["gamma1"], paper["gamma2"], paper["gamma3"], paper["gamma4"]) == (
        0.02, 0.04, 0.02, 0.05)
    # the paper's structure: full cancellation, no load estimate, no dead-band learning
    assert (paper["kappa"], paper["omega_L"], paper["Gamma_u"]) == (1.0, 0.0, 0.0)


@pytest.mark.parametrize("name, value", [("k1", -1.0), ("gamma1", -0.1), ("e0", 0.0),
                                         ("v_max", 0.0), ("kappa", 1.5), ("proj_ratio", 0.5),
                                         ("F_s", 1000.0), ("sample_delay", 0.5),
                                         ("sample_delay", 2.0), ("sample_delay", -1.0)])
def test_validate_names_impossible_values(name, value):
    errors = adaptive.validate(dict(P, **{name: value}))
    assert errors and name in errors[0]


def test_reset_sets_every_state_and_nominal_estimates():
    s = fresh(x_ref=1e-4, x=2e-4)
    for spec in adaptive.STATES + adaptive.OUTPUTS + common.OUTPUTS:
        assert math.isfinite(getattr(s, spec.name)), spec.name
    alpha1, alpha2, _ = adaptive.coefficients(P)
    assert s.beta_hat * alpha1 == pytest.approx(1.0)
    assert s.alpha2_hat == pytest.approx(alpha2)
    assert s.theta2_hat / s.theta1_hat == pytest.approx(P["b_r"])
    assert s.theta4_hat / s.theta3_hat == pytest.approx(P["b_l"])
    assert (s.x_d, s.x_d_dot, s.v) == (1e-4, 0.0, 0.0)
    assert s.e == pytest.approx(1e-4)


@pytest.mark.parametrize("m_r, m_l, b_r, b_l", [(1.0, 0.95, 0.25, -0.30),
                                                 (1.3, 0.7, 0.05, -0.6)])
def test_dead_zone_inverse_is_identity_outside_a_band_of_width_e0(m_r, m_l, b_r, b_l):
    e0 = 1e-3
    for u in np.concatenate([np.linspace(-8.0, -5 * e0, 300), np.linspace(5 * e0, 8.0, 300)]):
        v, _ = adaptive.dead_zone_inverse(u, m_r, m_r * b_r, m_l, m_l * b_l, e0)
        # the blend of the two branches decays as exp(-2|u|/e0): 5e-5 at |u| = 5 e0
        assert physics.dead_zone(v, m_r, m_l, b_r, b_l) == pytest.approx(
            u, rel=1e-4, abs=1e-4 * (b_r - b_l))
    # inside the band the composition is not the identity: DI(0) lies in the dead band
    v0, phi0 = adaptive.dead_zone_inverse(0.0, m_r, m_r * b_r, m_l, m_l * b_l, e0)
    assert b_l < v0 < b_r and phi0 == 0.5
    assert physics.dead_zone(v0, m_r, m_l, b_r, b_l) == 0.0


def test_command_is_saturated_and_the_error_is_taken_at_the_sample():
    s = fresh()
    adaptive.update(s, P, 0.0, -5e-3, 0.0, 0.0, 1e-3)   # 5 mm below the set-point
    assert s.v == P["v_max"]
    assert s.e == pytest.approx(-5e-3)


def test_reference_advances_by_one_step_of_the_prefilter():
    s = fresh()
    adaptive.update(s, P, 1e-3, 0.0, 0.0, 0.0, 1e-3)
    assert s.x_d == pytest.approx(1e-3 * prefilter.step_response(1e-3, P["ref_omega"]))
    assert s.e == 0.0  # x_d(t) at the sample was the rest value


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
    names = [v.name for v in adaptive.STATES + adaptive.OUTPUTS] + ["v", "x_d", "e"]

    def step(vec):
        s = SimpleNamespace(**dict(zip(names, vec[4:])))
        previous = s.v
        adaptive.update(s, pc, 0.0, vec[0], vec[1], vec[2], dt)
        plant = physics.advance(tuple(vec[:4]), (previous if delay else s.v, 0.0), dt, pp)
        return np.array(list(plant) + [getattr(s, n) for n in names])

    s = fresh(pc)
    vec = np.array([0.0] * 4 + [getattr(s, n) for n in names])
    for _ in range(50):
        vec = step(vec)
    memory = DYNAMIC + (("v",) if delay else ())
    keep = [0, 1, 2] + [4 + names.index(n) for n in memory]    # x, xdot, p_L and the memory
    h = np.maximum(np.abs(vec), 1.0) * 1e-7
    h[:3] = (1e-9, 1e-8, 1.0)
    jac = np.empty((len(keep), len(keep)))
    for j, i in enumerate(keep):
        d = np.zeros_like(vec)
        d[i] = h[i]
        jac[:, j] = ((step(vec + d) - step(vec - d)) / (2 * h[i]))[keep]
    return float(max(abs(np.linalg.eigvals(jac))))


def test_sampled_loop_is_stable_over_slope_and_bulk_modulus_errors():
    """Default gains: stable over +-20 % slope and beta_e; the paper's full cancellation
    (kappa = 1) and the default gains doubled are not (the 339 Hz mode sampled at 1 kHz)."""
    grid = [(s, b) for s in (0.8, 1.0, 1.2) for b in (0.8, 1.0, 1.2)]
    default = adaptive.GAIN_SETS["default"]
    assert max(spectral_radius(default, s, b) for s, b in grid) < 1.0
    assert spectral_radius(dict(default, kappa=1.0), 1.2, 1.2) > 1.0
    assert spectral_radius(dict(default, k1=240.0, k2=500.0, k3=820.0), 1.0, 1.0) > 1.0


def test_predictor_restores_the_loop_in_a_jacobi_master():
    """sample_delay = 1 in a Jacobi master (command applied one sample later): with the model
    exact the loop is the Gauss-Seidel loop one sample later (the same eigenvalues plus 0),
    and it stays stable over +-20 % beta_e. Without the predictor, or with it in a
    Gauss-Seidel master, the loop is unstable. (Slope and beta_e +20 % together reach about
    1.11 here, without the dead-band learning that the full loop has.)"""
    default = adaptive.GAIN_SETS["default"]
    jacobi = dict(default, sample_delay=1.0)
    assert spectral_radius(jacobi, 1.0, 1.0, delay=1) == pytest.approx(
        spectral_radius(default, 1.0, 1.0), rel=1e-4)
    assert max(spectral_radius(jacobi, 1.0, b, delay=1) for b in (0.8, 1.2)) < 1.0
    assert spectral_radius(default, 1.0, 1.0, delay=1) > 1.0
    assert spectral_radius(jacobi, 1.0, 1.0) > 1.0
