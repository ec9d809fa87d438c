r"""Traditional backstepping (paper Section 3.2, steps 1-3) with FIXED nominal parameters.

The paper's second baseline: the same three-step design as the adaptive controller, but with no
friction observer, no friction compensation, no dead-zone inverse and no adaptation.

Model used for the design (the plant of INTERFACE.md without friction and dead zone), states
``x1 = x``, ``x2 = xdot``, ``x3 = A_c p_L / m_c``::

    x1' = x2
    x2' = x3                      (- F_f / m_c: friction is left out, see below)
    x3' = alpha1 u - alpha2 x2 - alpha3 x3

The signs follow from the physics: ``dp_L/dt = 4 beta_e/V_t (D_p K_m u - A_c xdot - C_t p_L)``
times ``A_c/m_c`` gives::

    alpha1 = 4 beta_e A_c D_p K_m / (m_c V_t)   = 3.80e3  (m/s3)/V
    alpha2 = 4 beta_e A_c^2 / (m_c V_t)          = 4.53e6  1/s2   (2129 rad/s squared)
    alpha3 = 4 beta_e C_t / V_t                  = 63.5    1/s

Design, with the prefiltered reference ``x_d`` and its derivatives ``x_d', x_d'', x_d'''``::

    z1 = x1 - x_d                       x2d = -k1 z1 + x_d'
    z2 = x2 - x2d                       x3d = -k2 z2 - z1 + x2d'
    z3 = x3 - x3d                       u   = (x3d' - k3 z3 - z2 + alpha2 x2 + alpha3 x3) / alpha1

so that on the design model ``z1' = -k1 z1 + z2``, ``z2' = -z1 - k2 z2 + z3``,
``z3' = -z2 - k3 z3`` and ``V = (z1^2 + z2^2 + z3^2)/2`` has ``V' = -k1 z1^2 - k2 z2^2 - k3 z3^2``.

Derivatives of the virtual controls, analytically from the model with ``x2' = x3`` (the
certainty-equivalence acceleration; the model has no friction, so no nominal friction term
enters either)::

    x2d'  = -k1 (x2 - x_d') + x_d''
    x2d'' = -k1 (x3 - x_d'') + x_d'''
    x3d'  = -k2 (x3 - x2d') - (x2 - x_d') + x2d''

Friction: "no friction compensation" is taken literally: not even the nominal viscous term
``sigma2 x2 / m_c`` enters ``x3d`` (it is 17 1/s times the velocity, small beside ``k2``, and
including it would make this a partial friction compensator, which it is not meant to be). The
drive voltage is ``v = u`` saturated to ``+-v_max``: no dead-zone inverse.

Any step size: the law is memoryless apart from the prefilter (exact for any ``dt``); it
differentiates nothing itself, and the measured velocity it feeds back is bounded at any step
(``fmu_plant.sensors``: no sample closer than ``MIN_INTERVAL``, 10 us, to the last).

Gains
-----
``GAIN_SETS["paper"]``: k1, k2, k3 = 12, 25, 41 (paper Section 4), read in SI. The static
command per metre of position error is ``(k3 (k1 k2 + 1) + k1) / alpha1 = 3.25 V/m``, so a
0.5 mm step asks for 1.6 mV, far inside the 0.25 V dead band: the piston never moves.

``GAIN_SETS["default"]``: k1 = k2 = k3 = 300 1/s. On the design model the three error poles
are then all near -300 rad/s: 7 times below the oil-column mode this controller replaces
(2129 rad/s, cancelled through ``alpha2 x2``) and 10 times below the Nyquist rate of the 1 ms
sample (3142 rad/s), ``k dt = 0.3``. They were chosen on the discretised linear loop (zero-order
hold, 1 ms, plant sliding with viscous friction or presliding on the LuGre bristles, and the
plant's ``beta_e`` at 0.8, 1 and 1.2 times the nominal value the controller assumes): every
case keeps a spectral radius of at most 0.97. Within that robust set, what limits this
controller is its steady error: it has no integral action, so the piston stops where the command
falls into the dead band while the pressure holds against static friction, at an error of about
``(0.25 V alpha1 + (k1 + k2 + k3) F_s / m_c) / (k3 (k1 k2 + 1) + k1)``; equal gains of 300 come
close to the smallest such error in the robust set (about 80 um by that estimate). The paper's
ratios times 10 (120, 250, 410) are as robust but stop twice as far away (about 190 um); times 15
(180, 375, 615) is unstable with a 20 % stiffer oil column.
"""
from __future__ import annotations

from fmu_common.variables import Var
from fmu_controller.common import coefficients
from fmu_controller import common, prefilter

GAINS = (
    Var("k1", "1/s", 300.0, "Backstepping gain of step 1 (position error z1)", "positive"),
    Var("k2", "1/s", 300.0, "Backstepping gain of step 2 (velocity error z2)", "positive"),
    Var("k3", "1/s", 300.0, "Backstepping gain of step 3 (pressure-state error z3)", "positive"),
)
PARAMETERS = common.SHARED_PARAMETERS + common.NOMINAL_HYDRAULICS + GAINS
STATES = common.PREFILTER_STATES
OUTPUTS = ()

#: What each input must be (the modelDescription's descriptions).
INPUT_NOTES = {
    "x": "Measured piston displacement (e.g. plant.x_m)",
    "xdot": "Measured piston velocity (full-state feedback: noise enters the command directly)",
    "p_L": "Measured load pressure (full-state feedback: noise enters the command directly)",
}

GAIN_SETS = {
    "default": {spec.name: spec.start for spec in GAINS},
    "paper": {"k1": 12.0, "k2": 25.0, "k3": 41.0},
}


def validate(p) -> list[str]:
    """Beyond the domains of :data:`PARAMETERS` (every gain and nominal value > 0): the
    coefficients the law divides by (:func:`.common.coefficient_errors`)."""
    return common.coefficient_errors(p)


def reset(s, p, x_ref, x, xdot, p_L) -> None:
    """Command 0, prefilter at rest on the measured ``x`` (bumpless start)."""
    prefilter.store(s, prefilter.at_rest(x))   # bumpless: from the measured position
    s.v = 0.0
    s.e = x - s.x_d


def command(p, x, xdot, p_L, r):
    """The unsaturated backstepping command ``u`` [V] for the measurements and reference ``r``.

    ``r = (x_d, x_d', x_d'', x_d''')`` at the sampling instant.
    """
    k1, k2, k3 = p["k1"], p["k2"], p["k3"]
    alpha1, alpha2, alpha3 = coefficients(p)
    xd0, xd1, xd2, xd3 = r
    x1, x2, x3 = x, xdot, p["A_c"] * p_L / p["m_c"]
    z1 = x1 - xd0
    x2d = -k1 * z1 + xd1
    z2 = x2 - x2d
    x2d_dot = -k1 * (x2 - xd1) + xd2
    x3d = -k2 * z2 - z1 + x2d_dot
    z3 = x3 - x3d
    x2d_ddot = -k1 * (x3 - xd2) + xd3
    x3d_dot = -k2 * (x3 - x2d_dot) - (x2 - xd1) + x2d_ddot
    return (x3d_dot - k3 * z3 - z2 + alpha2 * x2 + alpha3 * x3) / alpha1


def update(s, p, x_ref, x, xdot, p_L, dt) -> None:
    """One sample: the saturated command from the inputs at t, then the prefilter advanced."""
    u = command(p, x, xdot, p_L, prefilter.load(s))
    v_max = p["v_max"]
    s.v = min(max(u, -v_max), v_max)
    s.e = x - s.x_d
    prefilter.advance(s, x_ref, p["ref_omega"], dt)
