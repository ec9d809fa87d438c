r"""One sample of the adaptive law's default path (:mod:`fmu_controller.adaptive`, ``state_feedback
= 0``) on plain numbers: what every sample of the controller FMU runs.

The derivation is in :mod:`fmu_controller.adaptive` (steps 1-7). This module holds it in the form
the compiled core types fully (``reference_model.pxd``): the parameters and the prefilter's
matrices as attributes of one :class:`Parameters` object (C doubles compiled), the law's
variables copied from the container ``s`` at the start of a sample into a :class:`Sample` and
back at its end when the sample is kept, and between the two no Python object at all. As
Python it computes the same numbers in the same order: the pure-Python core and the compiled
one agree to the last bit.

The container is the controller FMU's slave, whose class derives from :class:`LawVariables`:
the law's variables are then C fields of the slave itself, and the copies are C. Any other
container (a ``SimpleNamespace``) holds them as instance attributes (``vars(s)``), read and
written through its dictionary.
"""
from __future__ import annotations

import math

from fmu_common.floats import bind_c_math
from fmu_controller import prefilter
from fmu_controller.adaptive_full_state import learn_dead_zone

# c_exp, c_expm1, c_log, c_tanh: C's in the compiled core (reference_model.pxd), math's here
bind_c_math(globals())

#: the law's variables a sample of the default path reads and writes: the fields of
#: :class:`LawVariables`, by their FMU names
VARIABLES = ("x_d", "x_d_dot", "x_d_ddot", "x_d_dddot", "v", "v_last", "x_last", "p_L_last",
             "dt_last", "v_i", "z_hat", "u_ff", "e", "F_load_f", "F_load_hat", "theta1_hat",
             "theta2_hat", "theta3_hat", "theta4_hat", "u_delivered", "win_count", "win_volume",
             "win_leak", "win_v_sum", "win_branch", "win_span")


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


class LawVariables:
    """The law's variables of the default path (:data:`VARIABLES`) and its extra inputs
    (``F_load``, ``k_load``) as fields: C doubles of one record when compiled
    (``reference_model.pxd``).

    The controller FMU's slave is one (its class derives from this one:
    :class:`fmu_controller.controller_slave.AdaptiveSlave`), so that a sample reads and
    writes its variables as C doubles, where attributes in the instance dictionary are a lookup
    and a boxed float each; the FMI calls, the FMU state and every other reader see them as
    attributes, as before. Any other container (a ``SimpleNamespace``) works too, through its
    instance dictionary.

    No ``__init__``: a slave's constructor passes its arguments along its classes (FMI 3's
    adapter comes after this one), the core sets every variable, and compiled fields start at
    0.0; a container derived from it sets every field, the extra inputs included
    (:class:`Sample` sets those it uses)."""


class Sample(LawVariables):
    """The law's variables during one sample (a copy, stored when the sample is kept), and
    the feedforward's bristle state ``z_b`` at ``t_b`` and friction ``F_a`` at ``t_a``."""

    def __init__(self):
        self.x_d = self.x_d_dot = self.x_d_ddot = self.x_d_dddot = self.v = self.v_last = 0.0
        self.x_last = self.p_L_last = self.dt_last = self.v_i = self.z_hat = self.u_ff = 0.0
        self.e = self.F_load_f = self.F_load_hat = self.u_delivered = 0.0
        self.theta1_hat = self.theta2_hat = self.theta3_hat = self.theta4_hat = 0.0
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
    if v >= S.theta2_hat / S.theta1_hat:
        return 1.0
    return -1.0 if v <= S.theta4_hat / S.theta3_hat else 0.0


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
            error = S.u_delivered - (S.theta1_hat * v_mean - S.theta2_hat)
        else:
            error = S.u_delivered - (S.theta3_hat * v_mean - S.theta4_hat)
        if abs(error) > P.learn_dead_zone:
            s.theta1_hat, s.theta2_hat = S.theta1_hat, S.theta2_hat
            s.theta3_hat, s.theta4_hat = S.theta3_hat, S.theta4_hat
            learn_dead_zone(s, P, v_mean, S.u_delivered, -math.expm1(-P.Gamma_u * span))
            S.theta1_hat, S.theta2_hat = s.theta1_hat, s.theta2_hat
            S.theta3_hat, S.theta4_hat = s.theta3_hat, s.theta4_hat
    _restart_window(S, P, x, p_L)


def sample_update(s, p, x_ref, x, xdot, p_L, dt):
    """The default path's sample at ``t`` (:func:`fmu_controller.adaptive.update` with
    ``state_feedback = 0``; steps 1-7 of that module's docstring), with the laws' ``update``
    signature (``xdot`` unused): what the controller FMU's step calls on the default path
    (:func:`fmu_controller.adaptive.update_for`). ``s``: the controller's variables, as a
    :class:`LawVariables` (the FMU's slave: copied in C) or any container with instance
    attributes. All or nothing: returns the refusal of a sample whose result is not finite
    (nothing of it written), else None."""
    P = parameters(p)
    if dt != P.sample_dt:
        _discretise(P, dt)
    S = P.sample
    record = isinstance(s, LawVariables)
    if record:   # the FMU's slave: its variables and extra inputs are C fields
        R = s
        _copy(S, R)
        F_load, k_load = R.F_load, R.k_load
    else:
        st = vars(s)
        _load(S, st)
        # the extra inputs: absent in a bare container
        F_load, k_load = st.get("F_load", 0.0), st.get("k_load", 0.0)
    # the estimates as they were: _learn's update writes them to s (learn_dead_zone); they and
    # the other variables that change once a window or less are stored only when they change
    theta1, theta2, theta3, theta4 = S.theta1_hat, S.theta2_hat, S.theta3_hat, S.theta4_hat
    dt_last, F_load_f, u_delivered = S.dt_last, S.F_load_f, S.u_delivered
    win_volume, win_branch = S.win_volume, S.win_branch
    kept = False
    try:  # all or nothing (SlaveCore.step): a refusal or an exception keeps nothing of
        # this sample, and _learn's estimates, which it writes to s, are taken back
        if S.dt_last > 0.0:
            _learn(S, P, s, x, p_L, S.dt_last)
        if P.omega_L > 0.0:  # the load cell, smoothed (step 7)
            S.F_load_f += -c_expm1(-P.omega_L * dt) * (F_load - S.F_load_f)
        else:
            S.F_load_f = F_load
        r0, r1, r2, r3 = S.x_d, S.x_d_dot, S.x_d_ddot, S.x_d_dddot
        u_ff = _feedforward(P, S, r0, r1, r2, r3, x_ref, S.z_hat, dt, S.F_load_f, k_load)
        eps = r0 - x
        u_d = u_ff + P.Kp * eps + S.v_i
        phi_r = 0.5 * (1.0 + c_tanh(u_ff / P.e0))
        v = (phi_r * (u_d + S.theta2_hat) / S.theta1_hat
             + (1.0 - phi_r) * (u_d + S.theta4_hat) / S.theta3_hat)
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
        S.x_d = _row(P.a00, P.a01, P.a02, P.a03, P.b0, r0, r1, r2, r3, x_ref)
        S.x_d_dot = _row(P.a10, P.a11, P.a12, P.a13, P.b1, r0, r1, r2, r3, x_ref)
        S.x_d_ddot = _row(P.a20, P.a21, P.a22, P.a23, P.b2, r0, r1, r2, r3, x_ref)
        S.x_d_dddot = _row(P.a30, P.a31, P.a32, P.a33, P.b3, r0, r1, r2, r3, x_ref)
        if not _finite(S):
            return _not_finite(S)
        if record:
            _copy(s, S)   # 26 doubles, in C
            kept = True
            return None
        _store(S, st)
        kept = True
    finally:
        if not kept:
            s.theta1_hat, s.theta2_hat = theta1, theta2
            s.theta3_hat, s.theta4_hat = theta3, theta4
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
    """Whether every variable of the sample ``S`` (:data:`VARIABLES`) is finite: their sum,
    field by field in C when compiled; the names only when it is not finite."""
    total = (S.x_d + S.x_d_dot + S.x_d_ddot + S.x_d_dddot + S.v + S.v_last + S.x_last
             + S.p_L_last + S.dt_last + S.v_i + S.z_hat + S.u_ff + S.e + S.F_load_f
             + S.F_load_hat + S.theta1_hat + S.theta2_hat + S.theta3_hat + S.theta4_hat
             + S.u_delivered + S.win_count + S.win_volume + S.win_leak + S.win_v_sum
             + S.win_branch + S.win_span)
    if c_isfinite(total):
        return True
    return _not_finite(S) is None   # finite values whose sum overflows


def _not_finite(S):
    """``"produced v = nan"`` for the first variable of ``S`` that is not finite (the command
    first, then the order of :data:`VARIABLES`), or None."""
    for name in _CHECK_ORDER:
        value = getattr(S, name)
        if not math.isfinite(value):
            return f"produced {name} = {value!r}"
    return None


#: :data:`VARIABLES` in the order :func:`_not_finite` names them
_CHECK_ORDER = ("v",) + tuple(name for name in VARIABLES if name != "v")


def _copy(dst, src):
    """Every field of the :class:`LawVariables` ``src`` onto ``dst`` (C doubles compiled)."""
    dst.x_d, dst.x_d_dot, dst.x_d_ddot, dst.x_d_dddot = (src.x_d, src.x_d_dot, src.x_d_ddot,
                                                         src.x_d_dddot)
    dst.v, dst.v_last, dst.x_last, dst.p_L_last = src.v, src.v_last, src.x_last, src.p_L_last
    dst.dt_last, dst.v_i, dst.z_hat, dst.u_ff = src.dt_last, src.v_i, src.z_hat, src.u_ff
    dst.e, dst.F_load_f, dst.F_load_hat = src.e, src.F_load_f, src.F_load_hat
    dst.theta1_hat, dst.theta2_hat = src.theta1_hat, src.theta2_hat
    dst.theta3_hat, dst.theta4_hat = src.theta3_hat, src.theta4_hat
    dst.u_delivered, dst.win_count, dst.win_volume = (src.u_delivered, src.win_count,
                                                      src.win_volume)
    dst.win_leak, dst.win_v_sum = src.win_leak, src.win_v_sum
    dst.win_branch, dst.win_span = src.win_branch, src.win_span


def _load(S, st):
    """The law's variables from the container's ``vars`` ``st`` (:data:`VARIABLES`)."""
    S.x_d, S.x_d_dot, S.x_d_ddot, S.x_d_dddot = (st["x_d"], st["x_d_dot"], st["x_d_ddot"],
                                                 st["x_d_dddot"])
    S.v, S.v_last, S.x_last, S.p_L_last = st["v"], st["v_last"], st["x_last"], st["p_L_last"]
    S.dt_last, S.v_i, S.z_hat, S.u_ff = st["dt_last"], st["v_i"], st["z_hat"], st["u_ff"]
    S.e, S.F_load_f, S.F_load_hat = st["e"], st["F_load_f"], st["F_load_hat"]
    S.theta1_hat, S.theta2_hat = st["theta1_hat"], st["theta2_hat"]
    S.theta3_hat, S.theta4_hat = st["theta3_hat"], st["theta4_hat"]
    S.u_delivered, S.win_count, S.win_volume = st["u_delivered"], st["win_count"], st["win_volume"]
    S.win_leak, S.win_v_sum = st["win_leak"], st["win_v_sum"]
    S.win_branch, S.win_span = st["win_branch"], st["win_span"]


def _store(S, st):
    """The law's variables that change at (nearly) every sample back into ``st``; the others
    of :data:`VARIABLES` (the window's volume, branch and delivered command, ``dt_last``,
    ``F_load_f``; the estimates, which ``_learn`` writes itself) only when they changed
    (:func:`sample_update`)."""
    st["x_d"], st["x_d_dot"], st["x_d_ddot"], st["x_d_dddot"] = (S.x_d, S.x_d_dot, S.x_d_ddot,
                                                                 S.x_d_dddot)
    st["v"], st["v_last"], st["x_last"], st["p_L_last"] = S.v, S.v_last, S.x_last, S.p_L_last
    st["v_i"], st["z_hat"], st["u_ff"] = S.v_i, S.z_hat, S.u_ff
    st["e"], st["F_load_hat"] = S.e, S.F_load_hat
    st["win_count"], st["win_leak"], st["win_v_sum"] = S.win_count, S.win_leak, S.win_v_sum
    st["win_span"] = S.win_span
