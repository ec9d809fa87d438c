r"""Adaptive backstepping for the loop a mill has: any master, an encoder, a pressure transducer.

Plain functions on floats: the FMU class ``adaptive_backstepping_fmu.py`` only registers the
rows below and calls :func:`reset` and :func:`update`. Two paths share them:

* ``state_feedback = 1`` (``GAIN_SETS["paper"]``, ``["paper_structure"]``, ``["full_state"]``):
  the paper's law on the measured full state, :mod:`fmu_controller.adaptive_full_state` (its
  derivation is there). Exact with ideal sensors and a matched ``sample_delay``; not robust to
  either (below).
* ``state_feedback = 0`` (the default): the same backstepping model evaluated on the shaped
  reference (feedforward, noise-free), position feedback at the bandwidth the encoder noise
  allows, the dead-zone inverse on the feedforward's branch, and the dead band learned from the
  measured delivered volume with a dead zone in the adaptation. Derived below.

Why the full-state path fails in a real loop (measured, ``tests/test_control_targets.py``):
its command contains ``beta (k3 + ...) A_c/m_c p_L`` (6.1e-6 V/Pa: 40 kPa of transducer noise
is 0.24 V) and ``beta alpha2 xdot`` (1190 V per m/s: one 0.1 um encoder count per 1 ms sample
is 0.12 V): the drive's noise at rest is 0.18-0.19 V; its z2-z3 pair near 1500 rad/s, half the
Nyquist rate, leaves no phase for one more sample of delay (Jacobi: limit cycle at +-10 V
unless ``sample_delay = 1``, and then unstable in a Gauss-Seidel master).

Default path (``state_feedback = 0``)
-------------------------------------
Plant model as in the full-state path (``x3 = A_c p_L/m_c``; ``k_p = 4 beta_e/V_t``)::

    m_c x'' = A_c p_L - F_f - F_load,    p_L' = k_p (D_p K_m DZ(v) - A_c x' - C_t p_L)

1. *Reference model (backstepping with z1 = z2 = z3 = 0).* Along the shaped reference
   ``x_d`` (prefilter, its three derivatives exact) the paper's virtual controls are
   ``x2d = x_d'``, ``x3d = x_d'' + F_f(x_d')/m_c`` and the flow that makes ``z3' = 0`` is the
   model's. Integrated over the interval ``I = [t_a, t_b]`` on which the command computed at
   ``t_k`` acts, the volume balance ``d/dt (A_c x + p_L/k_p) = q - C_t p_L`` gives the exact
   zero-order-hold flow::

       q_ff = [A_c (x_d(t_b) - x_d(t_a)) + (p_d(t_b) - p_d(t_a))/k_p]/dt
              + C_t (p_d(t_a) + p_d(t_b))/2
       p_d  = (m_c x_d'' + F_f,d)/A_c,   F_f,d = LuGre along x_d' (state z_hat, stepped exactly)

   ``u_ff = q_ff/(D_p K_m)``. Nothing measured enters it: it carries no sensor noise. It is the
   paper's ``x2d``, ``x3d`` and ``x3d'`` (velocity flow, pressure for acceleration and friction,
   compressibility and leakage) without the z-feedback; the friction state along the reference
   is the paper's bristle observer driven by ``x_d'`` instead of the noisy measured velocity.
2. *Where the interval lies: one setting for every master.* ``t_a = t_k + d dt``, ``t_b = t_a
   + dt`` with ``d = sample_delay``: 0 in a Gauss-Seidel master (controller, then plant), 1 in a
   Jacobi one (libcosim, ecos) and in a Gauss-Seidel master that steps the plant first (seen
   from the controller's clock). The default ``d = 0.5`` is at most half a sample off in any of
   them: a timing error ``tau`` of the feedforward is a flow error ``A_c x_d'' tau``, which the
   position loop below reduces by its sensitivity ``S(j w) ~ (w/Kv)(w/w_i)`` at the reference's
   10 rad/s (about 0.05): measured 0.02 um of peak error for ``d`` = 0.5 in every coupling
   against 0.009 um for the exact ``d`` (0.04 um for the wrong one; ``tests/test_adaptive.py``).
3. *Position feedback, noise-limited.* ``u_fb = Kp (x_d - x) + Ki int (x_d - x) dt`` (the
   PID baseline's gains, conditional integration): the measured position is the only feedback.
   Margins (the loop linearised at rest, dead band removed: ``spectral_radius`` of
   ``tests/test_adaptive.py``, which asserts the 1 ms entries; the plant sliding with viscous
   friction only is the least damped case, presliding on the bristles is far more damped)::

       gains x (Kp, Ki) at the stability limit    1 ms: GS    1 ms: Jacobi   0.5 ms: GS  Jacobi
       sliding, beta_e nominal                       2.8         > 8            1.5       6.7
       sliding, beta_e x0.8                          2.0         > 8            1.2       4.0
       presliding, beta_e x0.8                       5.9         > 8            3.9       > 8

   One sample more of delay (Jacobi, plant first) does not cost margin here: at the 339 Hz
   mode it turns the loop's phase away from the destabilising side, and the low-frequency
   limit of an integrator behind two samples (``Kv dt < 0.62``) is at x9. What limits ``Kp`` is
   noise: the drive noise is ``Kp`` times the encoder's (0.1 um counts with 0.05 um noise:
   5.5 mV at 8e4 V/m against the 10 mV budget, reached at x1.8). So ``Kp``, ``Ki`` are the PID
   baseline's (8e4 V/m, 2.4e6 V/(m s); ``Kv = Kp D_p K_m/A_c = 67 1/s``): a gain margin of 2 or
   more at 1 ms over 0-1 sample of delay and beta_e x0.8-1.2 (1.2 at 0.5 ms in the worst case).
   The integral absorbs what the model lacks: the load (its leakage flow), friction and dead-band
   errors. Pressure feedback for active damping is left out: with a transducer of this class it
   costs about 0.25 V of drive noise at a damping ratio of 0.2 (CONTROL-NOTES); leakage and
   ``sigma1`` damp the 339 Hz mode within about 30 ms.
4. *Dead-zone inverse on the feedforward's branch.* ``v = phi_r (u_d + theta2)/theta1 + (1 -
   phi_r)(u_d + theta4)/theta3`` with ``u_d = u_ff + u_fb`` and ``phi_r = (1 + tanh(u_ff/e0))/2``:
   the branch follows the sign of the noise-free flow (the direction the reference moves, held
   at rest by the leakage of the friction pressure), never the sign of a noisy total command,
   which at rest would flip the inverse across the 0.55 V band (the relay limit cycle).
5. *Dead-band learning, with a dead zone in the adaptation.* Over a window of ``N =
   learn_window`` samples the measured delivered volume is ``Q = dV + C_t int p_L dt`` with
   ``V = A_c x + p_L/k_p`` at the two ends (exact whatever the mechanics); its noise is that of
   two samples only, ``sqrt(2) (sigma_p/k_p)/(N dt D_p K_m)`` in volts of ``u``: 0.84 V/N for
   40 kPa (0.017 V at N = 50). If every applied command of the window was on one branch of the
   estimated dead zone, ``Q/(N dt D_p K_m)`` is compared with ``theta1 v_mean - theta2`` (or
   ``theta3, theta4``); the normalised-gradient step of the full-state path moves the branch
   (fraction ``1 - exp(-Gamma_u N dt)``) only when the error exceeds ``learn_dead_zone``
   (0.05 V, three noise sigmas at N = 50). The dead zone is what keeps the estimates from
   drifting on noise (Peterson & Narendra, IEEE TAC 1982): an update needs an error that noise
   alone gives with probability 0.3 %, and each update moves towards the measured branch, so
   over 60 s of noise at rest (no window qualifies: the command is inside the band) and in
   motion the estimates stay where the data put them (``tests/test_control_targets.py``,
   ``test_estimates_do_not_drift_over_a_minute_of_noise``: within 15 % of the truth over 60 s
   of steps every 1.5 s with realistic sensors); projection (``proj_ratio``) bounds them in any
   case. The applied command of the window is ``(1 - d) v_k-1 + d v_k-2`` (``d =
   sample_delay``). ``N dt`` is the window's span summed over its steps and ``v_mean`` the
   time-weighted mean, so a host whose steps vary gets the same balance.
6. *Load estimate (reported, not fed back).* ``F_load_hat`` follows ``A_c p_L - F_f,d - m_c
   x_d''`` through a first-order filter of ``omega_L`` (20 rad/s: pressure noise 40 kPa becomes
   0.4 kN). Fed back, any bandwidth the noise allows (< 300 rad/s) slows the load recovery that
   the integral achieves (CONTROL-NOTES: 112-167 ms against 68 ms).
7. *A known load: the roll gap.* In a stand the piston works against the roll force ``F``
   (the stand's load cell, input ``F_load``) and the gap's stiffness ``k = dF/dx`` (the mill
   and the strip in series, input ``k_load``, about 4e9 N/m on the graphite anode: from the
   pass set-up). Both are 0 when unwired: a free piston, the paper's case. Along the
   reference the load is ``F_L(t) = F_load + k (x_d(t) - x_d(t_k))``, and the pressure of
   step 1 is ``p_d = (m_c x_d'' + F_f,d + F_L)/A_c``. Two terms of the volume balance change:
   the compression of the oil by the load's pressure, ``V_t k dx_d / (4 beta_e A_c)`` (the oil
   column of 9.07e9 N/m in series with the gap: each micrometre of gap needs 1 + k/9.07e9 =
   1.44 times the free piston's flow), and the leakage at the load's pressure, ``C_t F_L/A_c``
   (2.5 V of drive at 300 kN). The second also puts the dead-zone inverse on the branch the
   load holds: under 300 kN the pump always delivers forward, whichever way the gap moves,
   and a branch that followed the reference's direction alone would step the command across
   the 0.55 V band at every reversal of the gauge loop. ``F_load`` passes the ``omega_L``
   filter first (a load cell's 1 kN of noise at 100 Hz becomes 0.2 kN; its leakage flow 1.5 mV of
   drive); ``k`` is a set-up value, not a measurement, so it carries no noise. Unwired, both
   are exactly 0 and the law is the free piston's, bit for bit.

The Lyapunov adaptation gains (``delta*``, ``gamma*``, ``Gamma``) act on ``z2``, ``z3``: the
default path has none, so they are 0 and ``sigma*_hat``, ``beta_hat``, ``alpha*_hat`` and
``D_hat`` stay at their nominal values (the full-state path says why its defaults keep them at
0 too: in SI the regressors are so small that useful rates need gains of 1e21).

``xdot`` is not used by the default path (it may be left unconnected or be an encoder
difference); ``p_L`` only by the learning and the load estimate, ``x`` by everything.
"""
from __future__ import annotations

from fmu_common.variables import Var, check_parameters
from fmu_controller import adaptive_full_state as full_state, common, prefilter, reference_model
from fmu_controller.adaptive_full_state import (  # noqa: F401 - the law's public helpers
    clip, dead_zone_inverse, friction_estimate, learn_dead_zone, stribeck_g)
from fmu_controller.common import coefficients
from fmu_controller.reference_model import (  # noqa: F401 - the default path's helpers
    Parameters, feedforward, friction_along_reference)

GAINS = (
    Var("state_feedback", "1", 0.0, "1: the paper's law on the measured full state (needs ideal "
        "x, xdot, p_L); 0: reference-model feedforward with position feedback (default)",
        "nonnegative"),
    Var("Kp", "V/m", 8.0e4, "Position feedback gain on x_d - x (state_feedback = 0)",
        "nonnegative"),
    Var("Ki", "V/(m.s)", 2.4e6, "Integral gain on x_d - x, conditional integration "
        "(state_feedback = 0)", "nonnegative"),
    Var("k1", "1/s", 120.0, "Backstepping gain of step 1 (position error z1)", "positive"),
    Var("k2", "1/s", 250.0, "Backstepping gain of step 2 (velocity error z2)", "positive"),
    Var("k3", "1/s", 410.0, "Backstepping gain of step 3 (error z3 of x3 = A_c p_L/m_c)",
        "positive"),
    Var("mu0", "m/s", 1e-5, "Switching gain of the sliding-mode bristle observer",
        "nonnegative"),
    Var("lambda1", "1/s", 13.0, "Sliding surface s_z = z1' + lambda1 z1 of the observer",
        "positive"),
    Var("delta0", "kg2/(m2.s2)", 0.0, "Adaptation gain of sigma0_hat", "nonnegative"),
    Var("delta1", "kg2/m2", 0.0, "Adaptation gain of sigma1_hat", "nonnegative"),
    Var("delta2", "kg2/m2", 0.0, "Adaptation gain of sigma2_hat", "nonnegative"),
    Var("gamma1", "V.s7/m3", 0.0, "Adaptation gain of beta_hat = 1/alpha1_hat",
        "nonnegative"),
    Var("gamma2", "1/m2", 0.0, "Adaptation gain of alpha2_hat", "nonnegative"),
    Var("gamma3", "s2/m2", 0.0, "Adaptation gain of alpha3_hat", "nonnegative"),
    Var("gamma4", "1/s2", 0.0, "Adaptation gain of the disturbance bound D_hat",
        "nonnegative"),
    Var("Gamma", "s.V/m", 0.0, "Lyapunov adaptation gain of theta_hat (on diag(1/V2,1,1/V2,1))",
        "nonnegative"),
    Var("e0", "V", 1e-3, "Smoothing width of the dead-zone inverse phi_r, phi_l", "positive"),
    Var("kappa", "1", 0.5, "Fraction of alpha2*z2 cancelled (1 = the paper; full state)",
        "nonnegative"),
    Var("omega_L", "rad/s", 20.0, "Bandwidth of the load-force estimate (0 = none, the paper)",
        "nonnegative"),
    Var("Gamma_u", "1/s", 10.0, "Rate of dead-band learning from the measured delivered flow "
                                "(0 = none, the paper)", "nonnegative"),
    Var("learn_window", "1", 50.0, "Samples per delivered-volume window of the dead-band "
        "learning (state_feedback = 0)", "positive"),
    Var("learn_dead_zone", "V", 0.05, "Dead zone of the dead-band learning: no update for a "
        "flow error below it (state_feedback = 0)", "nonnegative"),
    Var("proj_ratio", "1", 4.0, "Projection: estimates stay within this factor of nominal",
        "positive"),
    Var("D_max", "m/s3", 1e3, "Projection bound of D_hat", "nonnegative"),
)
#: A property of the master, not a gain: kept out of GAIN_SETS so a gain set never resets it.
SAMPLE_DELAY = Var("sample_delay", "1", 0.5, "Steps from a sample to the plant applying its "
                   "command: 0 Gauss-Seidel (controller first), 1 Jacobi or plant first; the "
                   "default 0.5 serves every master (full state: >= 1 turns on the predictor)",
                   "nonnegative")
PARAMETERS = (common.SHARED_PARAMETERS + common.NOMINAL_HYDRAULICS
              + common.NOMINAL_FRICTION_AND_DEAD_ZONE + GAINS + (SAMPLE_DELAY,))

STATES = common.PREFILTER_STATES + (
    Var("x_last", "m", 0.0, "Measured x at the previous sample"),
    Var("xdot_last", "m/s", 0.0, "Measured xdot at the previous sample"),
    Var("p_L_last", "Pa", 0.0, "Measured p_L at the previous sample"),
    Var("v_last", "V", 0.0, "Command the plant applies since the previous sample"),
    Var("dt_last", "s", 0.0, "Length of the previous step (0: no previous sample)"),
    Var("F_f_hat_last", "N", 0.0, "Friction estimate at the previous sample"),
    Var("v_i", "V", 0.0, "Integral action Ki int (x_d - x) dt (state_feedback = 0)"),
    Var("win_count", "1", 0.0, "Samples in the current learning window"),
    Var("win_volume", "m3", 0.0, "A_c x + p_L/k_p at the start of the learning window"),
    Var("win_leak", "m3", 0.0, "Leakage volume C_t int p_L dt over the learning window"),
    Var("win_v_sum", "V.s", 0.0, "Time integral of the applied command over the learning "
        "window"),
    Var("win_branch", "1", 0.0, "Branch of every command of the window: 1 right, -1 left, "
        "0 mixed"),
    Var("win_span", "s", 0.0, "Length of the learning window so far"),
    Var("F_load_f", "N", 0.0, "The measured load F_load through the omega_L filter (step 7)"),
)

#: Inputs beyond the contract's four (0 when unwired: a free piston, as in the paper).
EXTRA_INPUTS = (
    Var("F_load", "N", 0.0, "Measured load force on the piston, opposing extension (the roll-"
        "force load cell): its pressure and leakage enter the feedforward; 0: a free piston"),
    Var("k_load", "N/m", 0.0, "Stiffness dF/dx of the load the piston moves against (the mill "
        "and strip in series, from the pass set-up): its pressure along the reference enters "
        "the feedforward; 0: a free piston"),
)
EXTRA_INPUT_LIMITS = {"F_load": 1e9, "k_load": 1e12}

OUTPUTS = (
    Var("z_hat", "m", 0.0, "Estimate of the LuGre bristle deflection z (state_feedback = 0: "
        "along the reference)"),
    Var("sigma0_hat", "N/m", 0.0, "Estimate of sigma0"),
    Var("sigma1_hat", "N.s/m", 0.0, "Estimate of sigma1"),
    Var("sigma2_hat", "N.s/m", 0.0, "Estimate of sigma2"),
    Var("beta_hat", "V.s3/m", 0.0, "Estimate of beta = 1/alpha1"),
    Var("alpha2_hat", "1/s2", 0.0, "Estimate of alpha2 = 4 beta_e A_c^2/(m_c V_t)"),
    Var("alpha3_hat", "1/s", 0.0, "Estimate of alpha3 = 4 beta_e C_t/V_t"),
    Var("D_hat", "m/s3", 0.0, "Estimate of the bound of the lumped x3-channel disturbance"),
    Var("theta1_hat", "1", 0.0, "Estimate of m_r"),
    Var("theta2_hat", "V", 0.0, "Estimate of m_r*b_r"),
    Var("theta3_hat", "1", 0.0, "Estimate of m_l"),
    Var("theta4_hat", "V", 0.0, "Estimate of m_l*b_l"),
    Var("F_load_hat", "N", 0.0, "Estimate of the load (lumped force minus friction estimate)"),
    Var("u_delivered", "V", 0.0, "Dead-zone output from the measured flow (last window)"),
    Var("u_ff", "V", 0.0, "Feedforward dead-zone output along the reference"),
)

#: What each input must be (the modelDescription's descriptions).
INPUT_NOTES = {
    "x": "Measured piston displacement (encoder, e.g. plant.x_m): the feedback",
    "xdot": "Measured piston velocity: not used by the default (state_feedback = 0; may be "
            "unconnected or an encoder difference); the full-state law needs the true velocity",
    "p_L": "Measured load pressure (transducer, e.g. plant.p_L_m): dead-band learning and load "
           "estimate only (state_feedback = 0); the full-state law feeds it back",
}

_PAPER = dict(k1=12.0, k2=25.0, k3=41.0, mu0=0.01, lambda1=13.0, delta0=0.05, delta1=0.03,
              delta2=0.08, gamma1=0.02, gamma2=0.04, gamma3=0.02, gamma4=0.05, Gamma=0.0,
              e0=1e-3, kappa=1.0, omega_L=0.0, Gamma_u=0.0, state_feedback=1.0)
GAIN_SETS = {
    "default": {spec.name: spec.start for spec in GAINS},
    # The full-state law tuned on ideal sensors (the previous default; fmu_controller.
    # adaptive_full_state): 0.06 um with exact measurements, not in a real loop.
    "full_state": dict({spec.name: spec.start for spec in GAINS}, state_feedback=1.0,
                       omega_L=300.0, Gamma_u=1e3),
    # Section 4 read in SI; Gamma and e0 are not given: no theta adaptation, e0 = 1 mV.
    "paper": dict(_PAPER),
    # The paper's structure (kappa = 1, no load estimate, no dead-band learning) with gains
    # that work on the nominal plant: k x10, gamma1 = 0, mu0 = 1e-6 m/s (at 1e-5 the switching
    # drives the inverse across the dead band: v chatters by 0.6 V).
    "paper_structure": dict(_PAPER, k1=120.0, k2=250.0, k3=410.0, mu0=1e-6, gamma1=0.0),
}


def validate(p) -> list[str]:
    """Every impossible value in ``p``: each domain of :data:`PARAMETERS` (negative gains,
    ``e0 <= 0``, ``v_max <= 0``, ...), the coefficients it divides by, then ``F_s >= F_c``,
    ``proj_ratio >= 1``, ``kappa <= 1``, ``state_feedback`` 0 or 1, ``sample_delay`` in [0, 1],
    a whole ``learn_window``."""
    errors = check_parameters(PARAMETERS, p)
    if errors:
        return errors
    errors.extend(common.coefficient_errors(p))
    if p["F_s"] < p["F_c"]:
        errors.append(f"F_s = {p['F_s']!r} must be >= F_c = {p['F_c']!r}")
    if p["proj_ratio"] < 1.0:
        errors.append(f"proj_ratio = {p['proj_ratio']!r} must be >= 1")
    if p["kappa"] > 1.0:
        errors.append(f"kappa = {p['kappa']!r} must be <= 1 (more is positive feedback)")
    if p["state_feedback"] not in (0.0, 1.0):
        errors.append(f"state_feedback = {p['state_feedback']!r} must be 0 (reference model "
                      "and position feedback) or 1 (the paper's full-state law)")
    if not 0.0 <= p["sample_delay"] <= 1.0:
        errors.append(f"sample_delay = {p['sample_delay']!r} must be within [0, 1]: 0 "
                      "Gauss-Seidel master, 1 Jacobi master, 0.5 either")
    if p["learn_window"] != int(p["learn_window"]):
        errors.append(f"learn_window = {p['learn_window']!r} must be a whole number of samples")
    return errors


def reset(s, p, x_ref, x, xdot, p_L) -> None:
    """Estimates at their nominal values, command 0; the prefilter at rest on the *measured*
    ``x`` (bumpless start: a set-point ``x_ref`` given as a start value is approached along the
    prefilter from where the piston is, never stepped)."""
    prefilter.store(s, prefilter.at_rest(x))
    alpha1, alpha2, alpha3 = coefficients(p)
    s.z_hat, s.D_hat, s.F_load_hat, s.u_delivered, s.u_ff = 0.0, 0.0, 0.0, 0.0, 0.0
    s.sigma0_hat, s.sigma1_hat, s.sigma2_hat = p["sigma0"], p["sigma1"], p["sigma2"]
    s.beta_hat, s.alpha2_hat, s.alpha3_hat = 1.0 / alpha1, alpha2, alpha3
    s.theta1_hat, s.theta2_hat = p["m_r"], p["m_r"] * p["b_r"]
    s.theta3_hat, s.theta4_hat = p["m_l"], p["m_l"] * p["b_l"]
    s.x_last, s.xdot_last, s.p_L_last, s.v_last, s.dt_last = x, xdot, p_L, 0.0, 0.0
    s.F_f_hat_last = friction_estimate(s, xdot, p)[0]
    s.F_load_f = getattr(s, "F_load", 0.0)
    s.v_i = 0.0
    _restart_window(s, p, x, p_L)
    s.v = 0.0
    s.e = x - s.x_d


def update(s, p, x_ref, x, xdot, p_L, dt):
    """One sample at ``t``: command ``s.v`` from the inputs at ``t``, then every state to ``t+dt``.

    Parameters
    ----------
    s : attribute container
        Holds :data:`STATES`, :data:`OUTPUTS`, ``v``, ``x_d``, ``e`` (plain floats); on entry
        ``s.v`` is the previous output.
    p : mapping
        Values of :data:`PARAMETERS` by name.
    x_ref, x, xdot, p_L : float
        Raw set-point [m] and measurements [m, m/s, Pa] sampled at ``t`` (``xdot`` unused by
        the default path).
    dt : float
        Step length [s].

    Returns
    -------
    str or None
        The default path's refusal of a sample with a result that is not finite (nothing of it
        written: :func:`checks_own_results`), else None.
    """
    if p["state_feedback"]:
        full_state.update(s, p, x_ref, x, xdot, p_L, dt)
        return None
    return reference_model.sample_update(s, p, x_ref, x, xdot, p_L, dt)  # steps 1-7, numbers


def update_for(p):
    """The function :func:`update` comes to with the parameters ``p``, for a caller that
    samples many times with them (the FMU's step: ``ControllerSlave.after_restore``): the
    default path's sample (:func:`fmu_controller.reference_model.sample_update`), or
    :func:`update` itself for the full-state path."""
    return update if p["state_feedback"] else reference_model.sample_update


#: The class a container of the law's variables may derive from: the default path's variables
#: are then its C fields (compiled), which a sample copies in and out in C
#: (:class:`fmu_controller.reference_model.LawVariables`); the FMU's slave is one.
RECORD = reference_model.LawVariables


def checks_own_results(p) -> bool:
    """Whether :func:`update` is all or nothing with the parameters ``p`` (``SlaveCore.step``):
    the default path is (it writes nothing of a sample with a result that is not finite and
    returns which one was not); the full-state path writes as it goes, and the FMU's core
    checks and rolls back after it."""
    return not p["state_feedback"]


def _restart_window(s, p, x, p_L):
    s.win_count, s.win_leak, s.win_v_sum, s.win_branch = 0.0, 0.0, 0.0, 0.0
    s.win_span = 0.0
    s.win_volume = p["A_c"] * x + p_L * p["V_t"] / (4.0 * p["beta_e"])
