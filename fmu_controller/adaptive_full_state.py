r"""The paper's full-state law (Section 3): adaptive backstepping, LuGre observer, DZ inverse.

The path of :mod:`fmu_controller.adaptive` with ``state_feedback = 1`` (``GAIN_SETS["paper"]``,
``["paper_structure"]`` and ``["full_state"]``): :func:`update` is called by
:func:`fmu_controller.adaptive.update`, on the rows of :mod:`fmu_controller.adaptive`. With exact
measurements it tracks to 0.06 um; with an encoder and a pressure transducer its z2-z3 pair
(near 1500 rad/s) turns their noise into 0.1-0.2 V of drive noise (the default path of
:mod:`fmu_controller.adaptive` says why and what replaces it). Model (INTERFACE.md, signs from the
physics; ``x1 = x``, ``x2 = xdot``, ``x3 = A_c p_L / m_c``, ``F = F_f + F_load``)::

    x2' = x3 - F/m_c,   F_f = sigma0 z + sigma1 zeta + sigma2 x2,  zeta = z' = x2 - |x2|/g z
    x3' = alpha1 u - alpha2 x2 - alpha3 x3,   u = DZ(v) = theta^T omega(v)
    alpha1 = 4 beta_e A_c D_p K_m/(m_c V_t), alpha2 = 4 beta_e A_c^2/(m_c V_t), alpha3 = 4 beta_e C_t/V_t
    theta = (m_r, m_r b_r, m_l, m_l b_l),  omega = (s_r v, -s_r, s_l v, -s_l)

Observer (sliding mode, paper eqs. 12-17). ``s_z = z1' + lambda1 z1``;
``z_hat' = x2 - |x2|/g(x2) z_hat - mu0 sgn(s_z)``. Sign: an under-estimated bristle state
(``z~ = z - z_hat > 0``) under-compensates friction, the piston lags, ``s_z < 0``; so ``-mu0
sgn(s_z)`` raises ``z_hat`` and ``z~ z~' = -|x2|/g z~^2 + mu0 sgn(s_z) z~ <= 0`` while
``sgn(s_z) = -sgn(z~)``. Stepped exactly over the sample (``a = |x2|/g`` held):
``z_hat+ = z_hat e^{-a dt} + (x2 - mu0 sgn s_z)(1 - e^{-a dt})/a``; Euler is unstable for
``a dt > 2``, i.e. above ~10 mm/s, which the load step produces.

Step 1: ``z1 = x1 - x_d``, ``x2d = x_d' - k1 z1``: ``V1 = z1^2/2``, ``V1' = -k1 z1^2 + z1 z2``.

Step 2: ``z2 = x2 - x2d``, ``x3d = x2d' - z1 - k2 z2 + (F_f_hat + F_load_hat)/m_c`` with
``F_f_hat = sigma0_hat z_hat + sigma1_hat zeta_hat + sigma2_hat x2``. Then
``z2' = z3 - z1 - k2 z2 - (s~0 z_hat + s~1 zeta_hat + s~2 x2)/m_c + (observer, load errors)``
and ``V2 = V1 + z2^2/2 + sum s~i^2/(2 delta_i) + z~^2/2`` is made ``-k1 z1^2 - k2 z2^2 + z2 z3
+ z~ z~'`` by ``sigma0_hat' = -delta0 z2 z_hat/m_c``, ``sigma1_hat' = -delta1 z2 zeta_hat/m_c``,
``sigma2_hat' = -delta2 z2 x2/m_c`` (z2 > 0: moving too fast, friction over-compensated, lower it).

Step 3: ``z3 = x3 - x3d``. Desired rate and desired dead-zone output (beta = 1/alpha1)::

    nu  = alpha2_hat x2 - (1 - kappa) alpha2 z2 + alpha3_hat x3 + x3d' - k3 z3 - z2 - D_hat sgn z3
    u_d = beta_hat nu,     v = DI(u_d) = phi_r (u_d + theta2_hat)/theta1_hat
                                        + phi_l (u_d + theta4_hat)/theta3_hat,
    phi_r = (1 + tanh(u_d/e0))/2 = e^{u/e0}/(e^{u/e0} + e^{-u/e0}),  phi_l = 1 - phi_r

(``alpha2`` in the kappa term is the nominal value, a constant). ``DZ(DI(u_d)) = u_d`` outside
``|u_d| ~ e0``: ``u = theta_hat^T omega_hat + theta~^T omega_hat + d_N`` with ``omega_hat =
(phi_r v, -phi_r, phi_l v, -phi_l)`` and ``|d_N|`` bounded (paper eq. 39). With ``alpha1
beta_hat = 1 - alpha1 beta~``::

    z3' = -(1 + (1-kappa) alpha2) z2 - k3 z3 - a~2 x2 - a~3 x3 - alpha1 beta~ nu
          + alpha1 theta~^T omega_hat + alpha1 d_N - D_hat sgn z3

Take ``V3 = V2 + c [z3^2 + alpha1 beta~^2/gamma1 + a~2^2/gamma2 + a~3^2/gamma3 + D~^2/gamma4
+ alpha1 theta~^T Gamma^-1 theta~]/2`` with ``c = 1/(1 + (1-kappa) alpha2)``: the oil column's
own coupling ``-(1-kappa) alpha2 z2`` cancels ``z2 z3`` of step 2 (kappa = 1, c = 1: the paper).
Every ``~`` term of ``V3'`` vanishes (c cancels) with::

    beta_hat'   = -gamma1 nu z3        (z3 > 0: delivered too much, beta too large)
    alpha2_hat' = -gamma2 x2 z3,   alpha3_hat' = -gamma3 x3 z3
    D_hat'      =  gamma4 |z3|   (D >= |alpha1 d_N|),   theta_hat' = Gamma omega_hat z3

so ``V3' <= -k1 z1^2 - k2 z2^2 - c k3 z3^2 + z~ z~'``. ``Gamma`` is a scalar on
``diag(1/V^2, 1, 1/V^2, 1)`` (theta1,3 are slopes, theta2,4 volts).

x3d' is computed analytically, as the chain rule of ``x3d`` with the certainty-equivalence
acceleration ``a2 = x3 - (F_f_hat + F_load_hat)/m_c`` and ``z_hat'`` without its switching part:
``x3d' = x_d''' - (k1+k2)(a2 - x_d'') - (1 + k1 k2)(x2 - x_d') + F_f_hat'/m_c``. A command
filter would add a lag and a state inside the fastest loop, next to a 339 Hz mode sampled at
1 kHz; the model gives the derivative without delay (the switching term is left out: its
derivative is impulsive). ``F_f_hat' = sigma0_hat z_hat' + sigma1_hat zeta_hat' + sigma2_hat
a2`` with ``zeta_hat' = a2 (1 - sgn(x2) z_hat/g) - |x2|/g z_hat'``; the Stribeck slope ``g'``,
the adaptation rates and ``F_load_hat'`` are left out (slow, or a step held for a sample).

Extensions (CONTROL-NOTES; each off in ``GAIN_SETS["paper"]``):

* ``kappa`` < 1: partial cancellation of the oil-column term (above; Lyapunov-exact).
* Load / lumped-force estimate (``omega_L`` > 0): from ``x, xdot, p_L`` at two samples and the
  exact ZOH model of ``(x, xdot, p_L)`` with ``(q, F)`` held (:mod:`.oil_column`; the volume
  ``A_c x + p_L V_t/(4 beta_e)`` row gives ``q``, the ``xdot`` row ``F``; the leakage integral
  is exact, a trapezoid is not: ``C_t p_L`` at 1.8 MPa is 1.7 V of flow). ``F_load_hat``
  follows ``F - F_f_hat`` through a first-order filter of bandwidth ``omega_L`` (above 1e4
  rad/s: the one-step value, unrealistic with sensor noise; the default 300 rad/s costs the
  load step 38.5 instead of 35.8 um peak, 44.6 instead of 34.1 um with ``sample_delay`` = 1).
  It enters ``x3d`` and ``a2``: ``z2' = ... - (F_load - F_load_hat)/m_c``, a disturbance that
  decays as ``exp(-omega_L t)`` after a load step (zero one sample after it with the one-step
  value) and absorbs friction-model errors; V2' gains ``-z2 (F_load - F_load_hat)/m_c``,
  bounded and decaying.
* Dead-band learning (``Gamma_u`` > 0): ``u_delivered = q/(D_p K_m)`` for the held ``v``
  drives a normalised-gradient fit of ``theta`` on the estimated branch; the inverse then
  never over-compensates the dead band (the relay that limit-cycles at x0.7 break points).
* Projection: every estimate kept within a factor ``proj_ratio`` of its nominal value,
  ``|z_hat| <= proj_ratio F_s/sigma0``, ``0 <= D_hat <= D_max``, break points keep their sign.

Any step size. What comes from two samples is solved over the interval ``h`` between them
(``dt_last``), exactly for any ``h`` (the oil column's map, :mod:`.oil_column`): ``q`` and
``F`` are measured changes divided by ``h``, so their noise grows as ``1/h``, but every estimate
they drive moves by a gain ``1 - exp(-rate h)``, which shrinks as ``h``: the product stays
bounded (``Gamma_u`` times the noise in volume over the step, not over the sample). The
observer and the adaptation laws are stepped with ``dt``. A host's sample interval is at least
1e-9 s (``fmu_common.core.MIN_STEP``) and, with an encoder, 10 us (``fmu_plant.sensors``).

Computation delay (``sample_delay`` = 1, Jacobi masters: libcosim, ``coupling="jacobi"``).
Every slave steps from the outputs at ``t_k``, so over ``[t_k, t_k+1]`` the plant applies the
previous output ``v_k-1`` (``s.v`` on entry to :func:`update`), and ``v_k`` only from
``t_k+1``. The law is therefore evaluated one sample ahead: on the predicted state ``X^_k+1 =
Phi X_k + G_q q^ + G_F F^`` (:func:`.oil_column.predict`, the same exact ZOH model as the load
estimate, ``X = (x, xdot, p_L)`` measured at ``t_k``), with ``q^ = D_p K_m DZ_theta^(v_k-1)``
(the sharp dead zone with the estimates, just refitted to the measured flow), ``F^ = F_f_hat +
F_load_hat`` (the lumped force the load estimate recovered over the last step), the observer
stepped to ``t_k+1`` first and the reference ``x_d(t_k+1)`` (the prefilter advanced first,
``x_ref`` held, which is what it holds at ``t_k+1``). The flow measured over ``[t_k-1, t_k]``
belongs to ``v_k-2``: ``v_last`` is the command applied, not the one computed. With the model
exact the loop is the Gauss-Seidel loop one sample later: its eigenvalues are the Gauss-Seidel
ones plus 0 (linear core: 0.873 both). The prediction error is small because it is one step,
restarted from the measurement at every sample (not an open-loop model run): first order in the
model error over one 1 ms step of the 339 Hz mode, e.g. with beta_e +20 % the mode is 9.5 %
faster, 0.2 rad of phase over the step. Measured on the linear core (friction and dead band
removed, no dead-band learning): stable over +-20 % beta_e with the slope known (radius <=
0.98), but +20 % slope with +20 % beta_e reaches 1.11 (0.97 in Gauss-Seidel); in the full loop
the dead-band learning refits the dead zone to the measured flow every sample (63 % of the
error), which cancels most of the flow error of the prediction: all model-error targets hold
(tests/test_control_targets.py). Without the predictor a Jacobi master gives 1.23 nominally (v
saturates, ~1 mm off); the predictor in a Gauss-Seidel master (a sample too early) 1.17: the
setting must match the master. Cost: one 3-row map and a second friction estimate, about 1.7 of
12 us per sample.

Gains (``GAIN_SETS["full_state"]``, the default before the reference-model law, measured on the closed loop of
``orchestrator.experiment.direct`` with ideal sensors; radii and the
kappa comparison with the one-step load estimate, omega_L = 1e9 rad/s):
k1, k2, k3 = 120, 250, 410 1/s (the paper's ratios x10): on the loop's linear core
(friction and dead band removed) sampled at 1 ms the spectral radius is 0.87 nominal and 0.98
worst over +-20 % slope and beta_e; x1.25 already reaches 1.12, x2 is unstable nominally
(1.17): the z2-z3 pair sits at ``sqrt((1-kappa) alpha2)`` ~ 1500 rad/s, near the 339 Hz mode
and half the 3142 rad/s Nyquist rate. kappa = 0.5: 0.25-0.75 keeps the radius below 0.985,
kappa = 1 gives 1.22 (unstable with +20 % slope and beta_e), kappa = 0 costs the load step
(54 instead of 36 um; 54 instead of 38.5 at omega_L = 300). mu0 = 1e-5 m/s (the paper's 0.01
read as mm/s), lambda1 = 13.
The Lyapunov adaptation gains are 0 (each law is implemented and its sign checked in the
tests): in SI the friction regressors are tiny (z2 ~ 10 um/s, z_hat ~ 5 um), so moving
sigma0_hat by 10 %/s needs delta0 ~ 1e21; gamma1 = 1e-9, gamma2 = 1e8, Gamma = 1e-2 still meet
every target but drift under the load step (alpha2_hat 3 % away from the truth on the
nominal plant, b_l_hat to its bound), while the load and flow estimates already cancel
those errors each sample. Gamma_u = 1e3 1/s (63 % of the flow error per sample) learns the
dead band in a few samples; e0 = 1 mV (0.4 % of the dead band). With a 0.25 V dead band the
static command per metre of error would be 3.2 kV/m, so without the inverse the band would
cost 80 um.
``GAIN_SETS["paper"]`` (Section 4 in SI; Gamma = 0 and e0 = 1 mV chosen, not given) fails:
gamma1 = 0.02 drives beta_hat to its bound in 10 ms, mu0 = 0.01 m/s drives z_hat to its bound,
and 3 V/m of position gain cannot hold the piston (tests/test_adaptive.py).
"""
from __future__ import annotations

import math

from fmu_common.floats import exp_neg_power
from fmu_controller.common import coefficients
from fmu_controller import oil_column, prefilter


def dead_zone_inverse(u_d, theta1, theta2, theta3, theta4, e0):
    """Smooth inverse ``(v, phi_r)`` of the dead zone for the desired output ``u_d`` [V]."""
    phi_r = 0.5 * (1.0 + math.tanh(u_d / e0))
    return (phi_r * (u_d + theta2) / theta1 + (1.0 - phi_r) * (u_d + theta4) / theta3), phi_r


def stribeck_g(w, p):
    """``g(w) = (F_c + (F_s - F_c) exp(-|w/v_s|^n))/sigma0`` [m] with nominal values."""
    return (p["F_c"] + (p["F_s"] - p["F_c"]) * exp_neg_power(abs(w / p["v_s"]),
                                                             p["stribeck_exponent"])) / p["sigma0"]


def friction_estimate(s, x2, p):
    """``(F_f_hat, zeta_hat, |x2|/g, g)``: LuGre with the observer's ``z_hat`` and ``sigma_hat``."""
    g = stribeck_g(x2, p)
    a_z = abs(x2) / g
    zeta = x2 - a_z * s.z_hat
    return s.sigma0_hat * s.z_hat + s.sigma1_hat * zeta + s.sigma2_hat * x2, zeta, a_z, g


def clip(value, low, high):
    return low if value < low else high if value > high else value


def learn_dead_zone(s, p, v, u_meas, gain):
    """Normalised-gradient fit of theta to ``u_meas = DZ(v)`` on the branch ``v`` is on."""
    r = p["proj_ratio"]
    if v >= s.theta2_hat / s.theta1_hat:
        err = u_meas - (s.theta1_hat * v - s.theta2_hat)
        g = gain * err / (1.0 + v * v)
        m = clip(s.theta1_hat + g * v, p["m_r"] / r, p["m_r"] * r)
        b = clip((s.theta2_hat - g) / m, 0.0, p["b_r"] * r)
        s.theta1_hat, s.theta2_hat = m, m * b
    elif v <= s.theta4_hat / s.theta3_hat:
        err = u_meas - (s.theta3_hat * v - s.theta4_hat)
        g = gain * err / (1.0 + v * v)
        m = clip(s.theta3_hat + g * v, p["m_l"] / r, p["m_l"] * r)
        b = clip((s.theta4_hat - g) / m, p["b_l"] * r, 0.0)
        s.theta3_hat, s.theta4_hat = m, m * b


def update(s, p, x_ref, x, xdot, p_L, dt) -> None:
    """One sample at ``t``: command ``s.v`` from the inputs at ``t``, then every state to ``t+dt``.

    Parameters
    ----------
    s : attribute container
        Holds :data:`STATES`, :data:`OUTPUTS`, ``v``, ``x_d``, ``e`` (plain floats); on entry
        ``s.v`` is the previous output (with ``sample_delay = 1`` the command now applied).
    p : mapping
        Values of :data:`PARAMETERS` by name.
    x_ref, x, xdot, p_L : float
        Raw set-point [m] and measurements [m, m/s, Pa] sampled at ``t``.
    dt : float
        Step length [s]; ``s.v`` is applied over ``[t, t+dt]`` (``sample_delay = 0``) or over
        the next step (``sample_delay = 1``).
    """
    A_c, m_c, r = p["A_c"], p["m_c"], p["proj_ratio"]
    alpha1, alpha2, alpha3 = coefficients(p)
    k1, k2, k3 = p["k1"], p["k2"], p["k3"]
    xd0, xd1, xd2, xd3 = prefilter.load(s)

    F_f, zeta, a_z, g = friction_estimate(s, xdot, p)

    # Delivered flow and lumped force over the last step, from the measurements.
    h = s.dt_last
    if h > 0.0:
        q, F = oil_column.flow_and_force(p, s.x_last, s.xdot_last, s.p_L_last, x, xdot, p_L, h)
        s.u_delivered = q / (p["D_p"] * p["K_m"])
        if p["Gamma_u"] > 0.0:
            learn_dead_zone(s, p, s.v_last, s.u_delivered, 1.0 - math.exp(-p["Gamma_u"] * h))
        if p["omega_L"] > 0.0:
            F_load_meas = F - 0.5 * (F_f + s.F_f_hat_last)
            s.F_load_hat += (1.0 - math.exp(-p["omega_L"] * h)) * (F_load_meas - s.F_load_hat)
    F_hat = F_f + s.F_load_hat

    # Observer to t+dt, stepped exactly with |x2|/g held, on the measured surface; stored
    # before the law when the law runs on t+dt, after the adaptive laws (old z_hat) otherwise.
    z1 = x - xd0
    e1 = xdot - xd1
    s.e = z1
    s_z = e1 + p["lambda1"] * z1
    drive = xdot - p["mu0"] * (1.0 if s_z > 0.0 else -1.0 if s_z < 0.0 else 0.0)
    decay = a_z * dt
    gain = dt if decay < 1e-9 else -math.expm1(-decay) / a_z
    z_max = r * p["F_s"] / p["sigma0"]
    z_next = clip(s.z_hat * math.exp(-decay) + drive * gain, -z_max, z_max)

    x1, x2, pL = x, xdot, p_L
    delayed = p["sample_delay"] >= 1.0
    if delayed:
        # Predictor: the plant applies the previous output v_held over [t, t+dt]; the law
        # runs on the state and reference predicted for t+dt, when its command takes over.
        v_held = s.v
        if v_held >= s.theta2_hat / s.theta1_hat:
            u_held = s.theta1_hat * v_held - s.theta2_hat
        elif v_held <= s.theta4_hat / s.theta3_hat:
            u_held = s.theta3_hat * v_held - s.theta4_hat
        else:
            u_held = 0.0
        x1, x2, pL = oil_column.predict(p, x, xdot, p_L, p["D_p"] * p["K_m"] * u_held, F_hat,
                                        dt)
        s.z_hat = z_next
        prefilter.advance(s, x_ref, p["ref_omega"], dt)
        xd0, xd1, xd2, xd3 = prefilter.load(s)
        F_f_law, zeta, a_z, g = friction_estimate(s, x2, p)
        F_hat = F_f_law + s.F_load_hat
        z1 = x1 - xd0
        e1 = x2 - xd1
    x3 = A_c * pL / m_c

    # Backstepping steps 1-3.
    z2 = e1 + k1 * z1
    x3d = xd2 - k1 * e1 - z1 - k2 * z2 + F_hat / m_c
    z3 = x3 - x3d
    a2 = x3 - F_hat / m_c                    # certainty-equivalence acceleration
    zdot_c = x2 - a_z * s.z_hat              # observer rate without the switching part
    sgn2 = 1.0 if x2 > 0.0 else -1.0 if x2 < 0.0 else 0.0
    zeta_dot = a2 - sgn2 * a2 / g * s.z_hat - a_z * zdot_c
    F_f_dot = s.sigma0_hat * zdot_c + s.sigma1_hat * zeta_dot + s.sigma2_hat * a2
    x3d_dot = xd3 - (k1 + k2) * (a2 - xd2) - (1.0 + k1 * k2) * e1 + F_f_dot / m_c
    sgn3 = 1.0 if z3 > 0.0 else -1.0 if z3 < 0.0 else 0.0
    nu = (s.alpha2_hat * x2 - (1.0 - p["kappa"]) * alpha2 * z2 + s.alpha3_hat * x3
          + x3d_dot - k3 * z3 - z2 - s.D_hat * sgn3)
    u_d = s.beta_hat * nu
    v, phi_r = dead_zone_inverse(u_d, s.theta1_hat, s.theta2_hat, s.theta3_hat, s.theta4_hat,
                                 p["e0"])
    v_max = p["v_max"]
    s.v = clip(v, -v_max, v_max)

    # Adaptive laws (Euler over dt) with projection.
    dm = dt / m_c
    s.sigma0_hat = clip(s.sigma0_hat - p["delta0"] * z2 * s.z_hat * dm,
                         p["sigma0"] / r, p["sigma0"] * r)
    s.sigma1_hat = clip(s.sigma1_hat - p["delta1"] * z2 * zeta * dm,
                         p["sigma1"] / r, p["sigma1"] * r)
    s.sigma2_hat = clip(s.sigma2_hat - p["delta2"] * z2 * x2 * dm,
                         p["sigma2"] / r, p["sigma2"] * r)
    s.beta_hat = clip(s.beta_hat - p["gamma1"] * nu * z3 * dt, 1.0 / (alpha1 * r), r / alpha1)
    s.alpha2_hat = clip(s.alpha2_hat - p["gamma2"] * x2 * z3 * dt, alpha2 / r, alpha2 * r)
    s.alpha3_hat = clip(s.alpha3_hat - p["gamma3"] * x3 * z3 * dt, 0.0, alpha3 * r)
    s.D_hat = clip(s.D_hat + p["gamma4"] * abs(z3) * dt, 0.0, p["D_max"])
    if p["Gamma"] > 0.0:
        gz = p["Gamma"] * z3 * dt
        m_r = clip(s.theta1_hat + gz * phi_r * v, p["m_r"] / r, p["m_r"] * r)
        b_r = clip((s.theta2_hat - gz * phi_r) / m_r, 0.0, p["b_r"] * r)
        m_l = clip(s.theta3_hat + gz * (1.0 - phi_r) * v, p["m_l"] / r, p["m_l"] * r)
        b_l = clip((s.theta4_hat - gz * (1.0 - phi_r)) / m_l, p["b_l"] * r, 0.0)
        s.theta1_hat, s.theta2_hat, s.theta3_hat, s.theta4_hat = m_r, m_r * b_r, m_l, m_l * b_l

    # Memory of the measured sample; v_last: the command the plant applies until t+dt.
    s.x_last, s.xdot_last, s.p_L_last, s.dt_last = x, xdot, p_L, dt
    s.F_f_hat_last = F_f
    if delayed:
        s.v_last = v_held
    else:
        s.z_hat = z_next
        s.v_last = s.v
        prefilter.advance(s, x_ref, p["ref_omega"], dt)
