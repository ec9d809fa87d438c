"""Tests of the adaptive controller's default path (:mod:`fmu_controller.adaptive`,
``state_feedback = 0``); the full-state path is tested in test_adaptive_full_state.py."""
from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from fmu_common.units import BASE_UNITS
from fmu_common.variables import defaults
from fmu_controller import adaptive, common, prefilter
from fmu_plant import physics
from loop_jacobian import one_step_map, spectral_radius_at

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
                                         ("F_s", 1000.0), ("state_feedback", 0.5),
                                         ("sample_delay", 2.0), ("sample_delay", -1.0),
                                         ("learn_window", 2.5)])
def test_validate_names_impossible_values(name, value):
    errors = adaptive.validate(dict(P, **{name: value}))
    assert errors and name in errors[0]


def test_reset_sets_every_state_and_nominal_estimates():
    """Bumpless start: the prefilter starts at rest on the measured x, not on x_ref."""
    s = fresh(x_ref=1e-4, x=2e-4)
    for spec in adaptive.STATES + adaptive.OUTPUTS + common.OUTPUTS:
        assert math.isfinite(getattr(s, spec.name)), spec.name
    alpha1, alpha2, _ = adaptive.coefficients(P)
    assert s.beta_hat * alpha1 == pytest.approx(1.0)
    assert s.alpha2_hat == pytest.approx(alpha2)
    assert s.theta2_hat / s.theta1_hat == pytest.approx(P["b_r"])
    assert s.theta4_hat / s.theta3_hat == pytest.approx(P["b_l"])
    assert (s.x_d, s.x_d_dot, s.v) == (2e-4, 0.0, 0.0)
    assert s.e == 0.0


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


@pytest.mark.parametrize("delay", [0.0, 0.5, 1.0])
def test_feedforward_is_the_exact_volume_over_the_interval_the_command_acts_on(delay):
    """u_ff D_p K_m dt is the volume the reference needs over [t + d dt, t + (d+1) dt]:
    A_c dx_d + dp_d/k_p + C_t int p_d, p_d = (m_c x_d'' + F_f,d)/A_c (friction off here)."""
    p = dict(P, sample_delay=delay, sigma0=1e-9, sigma1=0.0, sigma2=0.0)
    dt, omega, step = 1e-3, P["ref_omega"], 5e-4
    r = prefilter.step(prefilter.at_rest(0.0), step, omega, 0.1)      # 0.1 s into a step
    u_ff, _, _ = adaptive.feedforward(p, r, step, 0.0, dt)
    t_a, t_b = 0.1 + delay * dt, 0.1 + (delay + 1.0) * dt

    def x_d(t, h=1e-5):                 # the closed form and its second derivative
        f = [step * prefilter.step_response(t + k * h, omega) for k in (-1, 0, 1)]
        return f[1], (f[0] - 2.0 * f[1] + f[2]) / h ** 2

    (x_a, a_a), (x_b, a_b) = x_d(t_a), x_d(t_b)
    k_p = 4.0 * P["beta_e"] / P["V_t"]
    p_a, p_b = P["m_c"] * a_a / P["A_c"], P["m_c"] * a_b / P["A_c"]
    volume = P["A_c"] * (x_b - x_a) + (p_b - p_a) / k_p + P["C_t"] * 0.5 * (p_a + p_b) * dt
    assert u_ff * P["D_p"] * P["K_m"] * dt == pytest.approx(volume, rel=1e-5)


def test_a_known_load_adds_its_leakage_and_the_oils_compression_for_its_stiffness():
    """Step 7: under F_load the feedforward delivers the leakage at its pressure, and for each
    metre of reference against k_load the oil's compression V_t k dx / (4 beta_e A_c), on top
    of the free piston's flow; unwired (both 0) it is the free piston's, bit for bit."""
    p = dict(P, sample_delay=0.0)
    dt, omega, step = 1e-3, P["ref_omega"], 5e-4
    r = prefilter.step(prefilter.at_rest(0.0), step, omega, 0.1)
    free, _, _ = adaptive.feedforward(p, r, step, 0.0, dt)
    assert adaptive.feedforward(p, r, step, 0.0, dt, 0.0, 0.0)[0] == free
    F, k = 3e5, 3.8e9
    loaded, _, _ = adaptive.feedforward(p, r, step, 0.0, dt, F, 0.0)
    leak = P["C_t"] * F / P["A_c"] / (P["D_p"] * P["K_m"])            # 2.5 V at 300 kN
    assert loaded - free == pytest.approx(leak, rel=1e-9)
    stiff, _, _ = adaptive.feedforward(p, r, step, 0.0, dt, F, k)
    r_b = prefilter.step(r, step, omega, dt)
    dx = r_b[0] - r[0]
    compression = P["V_t"] * k * dx / (4 * P["beta_e"] * P["A_c"] * dt)
    leak_along = P["C_t"] * 0.5 * k * dx / P["A_c"]
    assert (stiff - loaded) * P["D_p"] * P["K_m"] == pytest.approx(compression + leak_along,
                                                                   rel=1e-6)


def test_the_load_puts_the_inverse_on_the_branch_the_pressure_holds():
    """Under 300 kN the pump delivers forward whichever way the gap moves: with the load cell
    on F_load a reference moving down keeps the right branch (the free piston's law took the
    left one, a step of the command across the 0.55 V band)."""
    s, loaded = fresh(), fresh()
    loaded.F_load = 3e5
    adaptive.reset(loaded, P, 0.0, 0.0, 0.0, 3e5 / P["A_c"])
    for _ in range(100):       # 0.1 s into a 0.5 mm step down, tracked exactly
        adaptive.update(s, P, -5e-4, s.x_d, 0.0, 0.0, 1e-3)
        adaptive.update(loaded, P, -5e-4, loaded.x_d, 0.0, 3e5 / P["A_c"], 1e-3)
    assert s.u_ff < -0.1 and s.v < P["b_l"]
    assert loaded.u_ff > 2.0 and loaded.v > P["b_r"] + 2.0


def test_inverse_stays_on_the_feedforward_branch_under_noise():
    """Moving up (u_ff > 0), a feedback that asks for less flow than the feedforward never
    flips the inverse across the band: v stays near the right break point, not at b_l."""
    s = fresh()
    for k in range(200):                     # 0.2 s into a 0.5 mm step, tracking exactly
        adaptive.update(s, P, 5e-4, s.x_d, 0.0, 0.0, 1e-3)
    assert s.u_ff > 0.1
    for noise in (-0.3e-6, 0.3e-6, -0.6e-6):
        t = SimpleNamespace(**vars(s))
        adaptive.update(t, P, 5e-4, t.x_d + noise, 0.0, 0.0, 1e-3)
        assert t.v > P["b_r"], noise


def _window(p, v, u_true, s=None):
    """One learning window of a held ``v`` on a plant that delivers ``u_true`` [V of u]."""
    s = s or fresh(p)
    x, dt = 0.0, 1e-3
    s.v = s.v_last = v
    adaptive.update(s, p, 0.0, x, 0.0, 0.0, dt)
    for _ in range(int(p["learn_window"]) + 1):
        x += u_true * p["D_p"] * p["K_m"] / p["A_c"] * dt
        s.v = s.v_last = v                    # the command held, whatever the law computed
        adaptive.update(s, p, 0.0, x, 0.0, 0.0, dt)
    return s


def test_dead_band_learning_moves_only_on_errors_above_its_dead_zone():
    """A window on the right branch whose delivered flow says b_r = 0.35 V moves theta2 up;
    one that differs from the estimate by less than learn_dead_zone moves nothing."""
    p = dict(P, Gamma_u=1e3)
    s = _window(p, 1.0, 1.0 - 0.35)
    assert s.u_delivered == pytest.approx(0.65, rel=1e-6)
    assert s.theta2_hat / s.theta1_hat > P["b_r"] + 0.05
    s = _window(p, 1.0, 1.0 - P["b_r"] - 0.5 * P["learn_dead_zone"])
    assert (s.theta1_hat, s.theta2_hat) == (P["m_r"], P["m_r"] * P["b_r"])
    s = _window(p, 0.0, 0.0)                 # inside the band: nothing to learn from
    assert (s.theta3_hat, s.theta4_hat) == (P["m_l"], P["m_l"] * P["b_l"])


# The sampled loop linearised at rest (dead band removed, learning off): plant presliding on
# its bristles or sliding with viscous friction only (the least damped case), Jacobian of the
# one-step map by central differences; Kp and Ki scaled together by `factor`.
def spectral_radius(factor=1.0, beta_e=1.0, dt=1e-3, delay=0, regime="sliding"):
    pc = dict(P, Kp=P["Kp"] * factor, Ki=P["Ki"] * factor, Gamma_u=0.0, b_r=0.0, b_l=0.0,
              m_r=1.0, m_l=1.0)
    pp = dict(PLANT, b_r=0.0, b_l=0.0, m_r=1.0, m_l=1.0, beta_e=PLANT["beta_e"] * beta_e)
    if regime == "sliding":
        pp.update(sigma0=1.0, sigma1=0.0, F_c=1e6, F_s=1e6)
    step, names, vec = one_step_map(adaptive, pc, pp, dt, delay)
    memory = ("v_i", "v") if delay else ("v_i",)
    plant = [0, 1, 2, 3] if regime == "presliding" else [0, 1, 2]
    keep = plant + [4 + names.index(n) for n in memory]
    return spectral_radius_at(step, vec, keep, (1e-10, 1e-9, 1e-1, 1e-12)[:len(plant)],
                              conserved=regime == "presliding")


@pytest.mark.parametrize("dt", [1e-3, 5e-4])
@pytest.mark.parametrize("delay", [0, 1])
def test_position_loop_is_stable_over_0_to_1_sample_of_delay(dt, delay):
    """The default gains in either master and at either step, over beta_e x0.8..1.2 and both
    friction regimes: stable (the margins of the module docstring)."""
    for beta_e in (0.8, 1.0, 1.2):
        for regime in ("sliding", "presliding"):
            assert spectral_radius(1.0, beta_e, dt, delay, regime) < 1.0, (beta_e, regime)


def test_gain_margins_are_those_of_the_docstring():
    """1 ms, sliding: Gauss-Seidel unstable between x2.7 and x2.9 of the gains nominally, and
    between x1.9 and x2.1 with beta_e x0.8; a Jacobi master still stable at x6."""
    assert spectral_radius(2.7) < 1.0 < spectral_radius(2.9)
    assert spectral_radius(1.9, 0.8) < 1.0 < spectral_radius(2.1, 0.8)
    assert spectral_radius(6.0, 1.0, delay=1) < 1.0


def test_the_default_path_never_reads_xdot():
    """xdot may be left unconnected or be a noisy encoder difference: a sequence of samples
    with any xdot gives the same commands and states, bit for bit."""
    runs = []
    for xdot in (0.0, 1.0, -7.5):
        s = fresh()
        out = []
        for k in range(300):
            x = 5e-4 * prefilter.step_response(k * 1e-3, 10.0) + 1e-7 * math.sin(k)
            adaptive.update(s, P, 5e-4, x, xdot * math.cos(k), 1e5 + 3e4 * math.sin(3 * k),
                            1e-3)
            out.append(tuple(getattr(s, n.name) for n in adaptive.STATES + adaptive.OUTPUTS
                             if n.name != "xdot_last") + (s.v,))
        runs.append(out)
    assert runs[0] == runs[1] == runs[2]


def test_half_a_sample_of_feedforward_lead_serves_both_couplings():
    """The docstring's step 2, measured on the 0.5 mm step with ideal sensors: the default
    d = 0.5 is within 0.03 um of peak error in a Gauss-Seidel and a Jacobi loop; the d exact
    for the loop gives about 0.01 um, the one exact for the other loop about 0.04 um."""
    from orchestrator.experiment.direct import simulate

    def peak(d, coupling):
        r = simulate(adaptive, {"sample_delay": d}, None, lambda t: 5e-4, lambda t: 0.0,
                     t_end=1.5, coupling=coupling)
        return float(np.max(np.abs(r["e"])))

    for exact, wrong, coupling in ((0.0, 1.0, "gauss-seidel"), (1.0, 0.0, "jacobi")):
        assert peak(exact, coupling) < 0.012e-6 < 0.03e-6 < peak(wrong, coupling), coupling
        assert peak(0.5, coupling) < 0.025e-6, coupling
