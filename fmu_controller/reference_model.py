r"""One sample of the adaptive law's default path (:mod:`fmu_controller.adaptive`, ``state_feedback
= 0``) on plain numbers: what every sample of the controller FMU runs.

The derivation is in :mod:`fmu_controller.adaptive` (steps 1-7). This module holds it in the form
the compiled core types fully (``reference_model.pxd``): the parameters and the prefilter's
matrices as attributes of one :class:`Parameters` object (C doubles compiled), the law's
variables read from the container ``s`` once at the start of a sample and written back once at
its end (:class:`Sample`, the same), and between the two no Python object at all. As Python it
computes the same numbers in the same order: the pure-Python core and the compiled one agree to
the last bit.

The container's variables are its instance attributes (``vars(s)``): a ``SimpleNamespace``, or
the controller slave, whose variables are plain instance attributes (``fmu_common.core``).
"""
from __future__ import annotations

import math

from fmu_common.floats import bind_c_math
from fmu_controller import prefilter
from fmu_controller.adaptive_full_state import learn_dead_zone

# c_exp, c_expm1, c_log, c_tanh: C's in the compiled core (reference_model.pxd), math's here
bind_c_math(globals())

#: the law's variables a sample of the default path reads and writes, by :class:`Sample` field
VARIABLES = {"r0": "x_d", "r1": "x_d_dot", "r2": "x_d_ddot", "r3": "x_d_dddot", "v": "v",
             "v_last": "v_last", "x_last": "x_last", "p_L_last": "p_L_last",
             "dt_last": "dt_last", "v_i": "v_i", "z_hat": "z_hat", "u_ff": "u_ff", "e": "e",
             "F_load_f": "F_load_f", "F_load_hat": "F_load_hat", "theta1": "theta1_hat",
             "theta2": "theta2_hat", "theta3": "theta3_hat", "theta4": "theta4_hat",
             "u_delivered": "u_delivered", "win_count": "win_count",
             "win_volume": "win_volume", "win_leak": "win_leak", "win_v_sum": "win_v_sum",
             "win_branch": "win_branch", "win_span": "win_span"}


class Parameters(dict):
    """The law's parameters as a read-only mapping (what every law function takes), with the
    values a sample reads also held as attributes, and the prefilter's matrices for the last
    step length (``sample_dt``) and for its lead ``sample_delay * dt``. Build one per parameter
    set and law instance (its :class:`Sample` is the sample's working memory); :func:`update`
    builds one itself from a plain mapping."""

    def __init__(self, p):
        dict.__init__(self, p)
        self.ref_omega, self.v_max = p["ref_omega"], p["v_max"]
        self.A_c, self.m_c, self.V_t, self.beta_e = p["A_c"], p["m_c"], p["V_t"], p["beta_e"]
        self.C_t, self.K_m, self.D_p = p["C_t"], p["K_m"], p["D_p"]
        self.sigma0, self.sigma1, self.sigma2 = p["sigma0"], p["sigma1"], p["sigma2"]
        self.F_c, self.F_s, self.v_s = p["F_c"], p["F_s"], p["v_s"]
        self.stribeck_exponent = p["stribeck_exponent"]
        self.Kp, self.Ki, self.e0, self.omega_L = p["Kp"], p["Ki"], p["e0"], p["omega_L"]
        self.Gamma_u, self.learn_window = p["Gamma_u"], p["learn_window"]
        self.learn_dead_zone, self.sample_delay = p["learn_dead_zone"], p["sample_delay"]
        self.sample_dt = 0.0        # no matrices yet
        self.lead = 0.0
        self.sample = Sample()

    # read-only: the attributes are a copy, which a changed entry would leave behind
    def __setitem__(self, key, value):
        raise _read_only()

    def __delitem__(self, key):
        raise _read_only()

    def update(self, *args, **kwargs):
        raise _read_only()

    def setdefault(self, *args):
        raise _read_only()

    def pop(self, *args):
        raise _read_only()

    def popitem(self):
        raise _read_only()

    def clear(self):
        raise _read_only()


def _read_only():
    return TypeError("the law's Parameters are read-only: build new ones from a changed mapping")


class Sample:
    """The law's variables during one sample (:data:`VARIABLES`), and the feedforward's bristle
    state ``z_b`` at ``t_b`` and friction ``F_a`` at ``t_a``."""

    def __init__(self):
        self.r0 = self.r1 = self.r2 = self.r3 = self.v = self.v_last = 0.0
        self.x_last = self.p_L_last = self.dt_last = self.v_i = self.z_hat = self.u_ff = 0.0
        self.e = self.F_load_f = self.F_load_hat = self.u_delivered = 0.0
        self.theta1 = self.theta2 = self.theta3 = self.theta4 = 0.0
        self.win_count = self.win_volume = self.win_leak = self.win_v_sum = 0.0
        self.win_branch = self.win_span = self.z_b = self.F_a = 0.0


def parameters(p) -> Parameters:
    """``p`` as :class:`Parameters` (itself when it is one)."""
    return p if type(p) is Parameters else Parameters(p)


def _discretise(P, dt):
    """The prefilter's matrices for steps of ``dt`` and of the lead ``sample_delay dt`` onto
    ``P`` (``prefilter.discretize``, cached there), all computed before any is stored."""
    lead = P.sample_delay * dt
    ad, bd = prefilter.discretize(float(P.ref_omega), float(dt))
    la, lb = prefilter.discretize(float(P.ref_omega), float(lead)) if lead > 0.0 else (ad, bd)
    (P.a00, P.a01, P.a02, P.a03), (P.a10, P.a11, P.a12, P.a13) = ad[0], ad[1]
    (P.a20, P.a21, P.a22, P.a23), (P.a30, P.a31, P.a32, P.a33) = ad[2], ad[3]
    P.b0, P.b1, P.b2, P.b3 = bd
    (P.l00, P.l01, P.l02, P.l03), (P.l10, P.l11, P.l12, P.l13) = la[0], la[1]
    (P.l20, P.l21, P.l22, P.l23), (P.l30, P.l31, P.l32, P.l33) = la[2], la[3]
    P.lb0, P.lb1, P.lb2, P.lb3 = lb
    P.lead, P.sample_dt = lead, dt


def _row(a0, a1, a2, a3, b, r0, r1, r2, r3, x_ref):
    """One row of the prefilter's step ``Ad r + Bd x_ref``, summed as ``prefilter.step`` does."""
    return a0 * r0 + a1 * r1 + a2 * r2 + a3 * r3 + b * x_ref


def _stribeck_g(P, w):
    """``adaptive_full_state.stribeck_g`` on ``P``, with ``fmu_common.floats.exp_neg_power``
    written in (the same operations)."""
    r, n = abs(w / P.v_s), P.stribeck_exponent
    factor = 0.0 if r > 1.0 and n * c_log(r) > 709.0 else c_exp(-r ** n)
    return (P.F_c + (P.F_s - P.F_c) * factor) / P.sigma0


def _friction_along(P, z, w):
    """LuGre ``F_f`` [N] with bristle state ``z`` at velocity ``w`` (nominal sigmas)."""
    return P.sigma0 * z + P.sigma1 * (w - abs(w) / _stribeck_g(P, w) * z) + P.sigma2 * w


def friction_along_reference(z, w, p):
    """LuGre ``F_f`` [N] with bristle state ``z`` at velocity ``w`` (nominal, estimated sigmas)."""
    return _friction_along(parameters(p), z, w)


def feedforward(p, r, x_ref, z, dt, F_load=0.0, k_load=0.0):
    """``(u_ff [V], z at t_b, F_f,d at t_a [N])`` on ``[t_a, t_b]``, ``t_a = t + d dt``.

    ``r`` is the prefilter state at ``t`` (with ``x_ref`` held), ``z`` the reference bristle
    state at ``t_a``: the exact ZOH volume balance of step 1 of :mod:`fmu_controller.adaptive`,
    with the load along the reference ``F_load + k_load (x_d - x_d(t))`` in the pressure (step 7).
    """
    P = parameters(p)
    if dt != P.sample_dt:
        _discretise(P, dt)
    u_ff = _feedforward(P, P.sample, r[0], r[1], r[2], r[3], x_ref, z, dt, F_load, k_load)
    return u_ff, P.sample.z_b, P.sample.F_a


def _feedforward(P, S, r0, r1, r2, r3, x_ref, z, dt, F_load, k_load):
    """:func:`feedforward` on plain numbers: ``u_ff``; ``z_b`` and ``F_a`` onto ``S``."""
    A_c, m_c = P.A_c, P.m_c
    if P.lead > 0.0:
        a0 = _row(P.l00, P.l01, P.l02, P.l03, P.lb0, r0, r1, r2, r3, x_ref)
        a1 = _row(P.l10, P.l11, P.l12, P.l13, P.lb1, r0, r1, r2, r3, x_ref)
        a2 = _row(P.l20, P.l21, P.l22, P.l23, P.lb2, r0, r1, r2, r3, x_ref)
        a3 = _row(P.l30, P.l31, P.l32, P.l33, P.lb3, r0, r1, r2, r3, x_ref)
    else:
        a0, a1, a2, a3 = r0, r1, r2, r3
    b0 = _row(P.a00, P.a01, P.a02, P.a03, P.b0, a0, a1, a2, a3, x_ref)
    b1 = _row(P.a10, P.a11, P.a12, P.a13, P.b1, a0, a1, a2, a3, x_ref)
    b2 = _row(P.a20, P.a21, P.a22, P.a23, P.b2, a0, a1, a2, a3, x_ref)
    w = (b0 - a0) / dt                          # mean reference velocity over the interval
    decay = abs(w) / _stribeck_g(P, w) * dt
    z_b = z * c_exp(-decay) + (w * dt * -c_expm1(-decay) / decay if decay > 1e-12
                                  else w * dt)
    F_a = _friction_along(P, z, a1)
    p_a = (m_c * a2 + F_a + F_load + k_load * (a0 - r0)) / A_c
    p_b = (m_c * b2 + _friction_along(P, z_b, b1) + F_load + k_load * (b0 - r0)) / A_c
    k_p = 4.0 * P.beta_e / P.V_t
    q = (A_c * (b0 - a0) + (p_b - p_a) / k_p) / dt + P.C_t * 0.5 * (p_a + p_b)
    S.z_b, S.F_a = z_b, F_a
    return q / (P.D_p * P.K_m)


def _volume(P, x, p_L):
    return P.A_c * x + p_L * P.V_t / (4.0 * P.beta_e)


def _branch(S, v):
    """1 if ``v`` is on the estimated right branch of the dead zone, -1 left, 0 inside."""
    if v >= S.theta2 / S.theta1:
        return 1.0
    return -1.0 if v <= S.theta4 / S.theta3 else 0.0


def _restart_window(S, P, x, p_L):
    S.win_count, S.win_leak, S.win_v_sum, S.win_branch = 0.0, 0.0, 0.0, 0.0
    S.win_span = 0.0
    S.win_volume = _volume(P, x, p_L)


def _learn(S, P, s, x, p_L, dt):
    """Step 5: the window of delivered volume, and the dead-band update when it is full (the
    update itself, at most once a window, on the container ``s``: ``learn_dead_zone``)."""
    d = P.sample_delay
    applied = (1.0 - d) * S.v + d * S.v_last    # S.v: the output of the previous sample
    branch = _branch(S, applied)
    if S.win_count == 0.0:
        S.win_branch = branch
    elif branch != S.win_branch:
        S.win_branch = 0.0
    S.win_count += 1.0
    S.win_leak += P.C_t * 0.5 * (S.p_L_last + p_L) * dt
    # summed over the steps as they came (a host's steps may vary): time-weighted
    S.win_v_sum += applied * dt
    S.win_span += dt
    if S.win_count < P.learn_window:
        return
    span = S.win_span
    S.u_delivered = ((_volume(P, x, p_L) - S.win_volume + S.win_leak)
                     / (span * P.D_p * P.K_m))
    if S.win_branch and P.Gamma_u > 0.0:
        v_mean = S.win_v_sum / span
        if S.win_branch > 0.0:
            error = S.u_delivered - (S.theta1 * v_mean - S.theta2)
        else:
            error = S.u_delivered - (S.theta3 * v_mean - S.theta4)
        if abs(error) > P.learn_dead_zone:
            s.theta1_hat, s.theta2_hat, s.theta3_hat, s.theta4_hat = (S.theta1, S.theta2,
                                                                      S.theta3, S.theta4)
            learn_dead_zone(s, P, v_mean, S.u_delivered, -math.expm1(-P.Gamma_u * span))
            S.theta1, S.theta2, S.theta3, S.theta4 = (s.theta1_hat, s.theta2_hat,
                                                      s.theta3_hat, s.theta4_hat)
    _restart_window(S, P, x, p_L)


def sample_update(s, p, x_ref, x, p_L, dt):
    """The default path's sample at ``t`` (:func:`fmu_controller.adaptive.update` with
    ``state_feedback = 0``; steps 1-7 of that module's docstring)."""
    P = parameters(p)
    if dt != P.sample_dt:
        _discretise(P, dt)
    S = P.sample
    st = vars(s)
    _load(S, st)
    # the estimates as they were: _learn's update writes them to s (learn_dead_zone); they and
    # the other variables that change once a window or less are stored only when they change
    theta1, theta2, theta3, theta4 = S.theta1, S.theta2, S.theta3, S.theta4
    dt_last, F_load_f, u_delivered = S.dt_last, S.F_load_f, S.u_delivered
    win_volume, win_branch = S.win_volume, S.win_branch
    kept = False
    try:  # all or nothing (SlaveCore.step): a refusal or an exception keeps nothing of
        # this sample, and _learn's estimates, which it writes to s, are taken back
        if S.dt_last > 0.0:
            _learn(S, P, s, x, p_L, S.dt_last)
        F_load = st.get("F_load", 0.0)   # the extra inputs: absent in a bare container
        if P.omega_L > 0.0:  # the load cell, smoothed (step 7)
            S.F_load_f += -c_expm1(-P.omega_L * dt) * (F_load - S.F_load_f)
        else:
            S.F_load_f = F_load
        r0, r1, r2, r3 = S.r0, S.r1, S.r2, S.r3
        u_ff = _feedforward(P, S, r0, r1, r2, r3, x_ref, S.z_hat, dt, S.F_load_f,
                            st.get("k_load", 0.0))
        eps = r0 - x
        u_d = u_ff + P.Kp * eps + S.v_i
        phi_r = 0.5 * (1.0 + c_tanh(u_ff / P.e0))
        v = (phi_r * (u_d + S.theta2) / S.theta1
             + (1.0 - phi_r) * (u_d + S.theta4) / S.theta3)
        v_max = P.v_max
        S.v_last = S.v
        S.v = -v_max if v < -v_max else v_max if v > v_max else v  # clip(), inline: per sample
        if abs(v) <= v_max or (eps > 0.0) != (v > 0.0):   # conditional integration
            S.v_i += P.Ki * eps * dt
        if P.omega_L > 0.0:
            F_meas = P.A_c * p_L - S.F_a - P.m_c * r2  # the load estimate, for the record
            S.F_load_hat += -c_expm1(-P.omega_L * dt) * (F_meas - S.F_load_hat)
        S.u_ff, S.z_hat, S.e = u_ff, S.z_b, -eps
        S.x_last, S.p_L_last, S.dt_last = x, p_L, dt
        # the prefilter to t + dt, x_ref held (prefilter.advance)
        S.r0 = _row(P.a00, P.a01, P.a02, P.a03, P.b0, r0, r1, r2, r3, x_ref)
        S.r1 = _row(P.a10, P.a11, P.a12, P.a13, P.b1, r0, r1, r2, r3, x_ref)
        S.r2 = _row(P.a20, P.a21, P.a22, P.a23, P.b2, r0, r1, r2, r3, x_ref)
        S.r3 = _row(P.a30, P.a31, P.a32, P.a33, P.b3, r0, r1, r2, r3, x_ref)
        if not _finite(S):
            return _not_finite(S)
        _store(S, st)
        kept = True
    finally:
        if not kept:
            st["theta1_hat"], st["theta2_hat"] = theta1, theta2
            st["theta3_hat"], st["theta4_hat"] = theta3, theta4
    # (theta*_hat: _learn's update has already written any change to s)
    if not _same(S.dt_last, dt_last):
        st["dt_last"] = S.dt_last
    if not _same(S.F_load_f, F_load_f):
        st["F_load_f"] = S.F_load_f
    if not _same(S.u_delivered, u_delivered):
        st["u_delivered"] = S.u_delivered
    if not _same(S.win_volume, win_volume):
        st["win_volume"] = S.win_volume
    if not _same(S.win_branch, win_branch):
        st["win_branch"] = S.win_branch
    return None


def _same(a, b):
    """``a`` and ``b`` (finite) are the same double: equal, and zeros of the same sign."""
    return a == b and c_copysign(1.0, a) == c_copysign(1.0, b)


def _finite(S):
    """Whether every variable of the sample ``S`` (the fields of :data:`VARIABLES`) is finite:
    their sum, field by field in C when compiled; the names only when it is not finite."""
    total = (S.r0 + S.r1 + S.r2 + S.r3 + S.v + S.v_last + S.x_last + S.p_L_last + S.dt_last
             + S.v_i + S.z_hat + S.u_ff + S.e + S.F_load_f + S.F_load_hat + S.theta1 + S.theta2
             + S.theta3 + S.theta4 + S.u_delivered + S.win_count + S.win_volume + S.win_leak
             + S.win_v_sum + S.win_branch + S.win_span)
    if c_isfinite(total):
        return True
    return _not_finite(S) is None   # finite values whose sum overflows


def _not_finite(S):
    """``"produced v = nan"`` for the first variable of ``S`` that is not finite (the command
    first, then the order of :data:`VARIABLES`), or None."""
    for field in _CHECK_ORDER:
        value = getattr(S, field)
        if not math.isfinite(value):
            return f"produced {VARIABLES[field]} = {value!r}"
    return None


#: the fields of :data:`VARIABLES` in the order :func:`_not_finite` names them
_CHECK_ORDER = ("v",) + tuple(field for field in VARIABLES if field != "v")


def _load(S, st):
    """The law's variables from the container's ``vars`` ``st`` (:data:`VARIABLES`)."""
    S.r0, S.r1, S.r2, S.r3 = st["x_d"], st["x_d_dot"], st["x_d_ddot"], st["x_d_dddot"]
    S.v, S.v_last, S.x_last, S.p_L_last = st["v"], st["v_last"], st["x_last"], st["p_L_last"]
    S.dt_last, S.v_i, S.z_hat, S.u_ff = st["dt_last"], st["v_i"], st["z_hat"], st["u_ff"]
    S.e, S.F_load_f, S.F_load_hat = st["e"], st["F_load_f"], st["F_load_hat"]
    S.theta1, S.theta2 = st["theta1_hat"], st["theta2_hat"]
    S.theta3, S.theta4 = st["theta3_hat"], st["theta4_hat"]
    S.u_delivered, S.win_count, S.win_volume = st["u_delivered"], st["win_count"], st["win_volume"]
    S.win_leak, S.win_v_sum = st["win_leak"], st["win_v_sum"]
    S.win_branch, S.win_span = st["win_branch"], st["win_span"]


def _store(S, st):
    """The law's variables that change at (nearly) every sample back into ``st``; the others
    of :data:`VARIABLES` (the window's volume, branch and delivered command, ``dt_last``,
    ``F_load_f``; the estimates, which ``_learn`` writes itself) only when they changed
    (:func:`sample_update`)."""
    st["x_d"], st["x_d_dot"], st["x_d_ddot"], st["x_d_dddot"] = S.r0, S.r1, S.r2, S.r3
    st["v"], st["v_last"], st["x_last"], st["p_L_last"] = S.v, S.v_last, S.x_last, S.p_L_last
    st["v_i"], st["z_hat"], st["u_ff"] = S.v_i, S.z_hat, S.u_ff
    st["e"], st["F_load_hat"] = S.e, S.F_load_hat
    st["win_count"], st["win_leak"], st["win_v_sum"] = S.win_count, S.win_leak, S.win_v_sum
    st["win_span"] = S.win_span
