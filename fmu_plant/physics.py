r"""Physics of the pump-controlled AGC cylinder (Qiu et al., Actuators 2025, 14, 618, Section 2).

Plain functions of floats, free of FMI, in the ``f(t, x, u, params)`` style of python-control.
State ``x = (x_c, xdot, p_L, z)``: piston displacement, velocity, load pressure and LuGre mean
bristle deflection. Inputs ``u = (v, F_load[, k_load, x_load])``: drive command voltage, external load force and,
optionally, the load's stiffness about the position it was evaluated at (see below).

Equations as implemented (signs re-derived from the physics; the PDF text lost them):

Asymmetric dead zone (servo drive), with slopes ``m_r, m_l > 0`` and break points
``b_l <= 0 <= b_r``::

    u = m_r (v - b_r)   for v >= b_r
    u = 0               for b_l < v < b_r
    u = m_l (v - b_l)   for v <= b_l

Servo pump flow: ``q_L = D_p K_m u`` (``K_m`` in rev/(s.V), ``D_p`` in m3/rev).

Flow continuity of the two chambers (paper eq. 4, ``C_t`` the total leakage)::

    q_L = A_c xdot + C_t p_L + V_t/(4 beta_e) dp_L/dt
    =>  dp_L/dt = 4 beta_e / V_t (q_L - A_c xdot - C_t p_L)

Force balance (paper eq. 5 with the rolling load added; ``F_load > 0`` opposes extension)::

    m_c d(xdot)/dt = A_c p_L - F_f - F_L,    F_L = F_load + k_load (x_c - x_load)

``k_load`` [N/m] and ``x_load`` [m] (both 0 by default: ``F_L = F_load``) let a load that depends
on the position, such as the roll stand with the strip in the gap, be coupled without lagging it
a communication step: the stand sends the force ``F_load`` it computed at the position
``x_load`` and its slope ``k_load = dF/dx`` there, and the plant follows the linearised load
inside its step. A lagged stiff spring (several 1e9 N/m on 2000 kg, ``omega dt`` > 1 at 1 ms) is
unstable in a co-simulation; the linearised one is exact at ``x_load`` and second order away.

LuGre friction with a Stribeck curve (paper eq. 6)::

    g(w)  = (F_c + (F_s - F_c) exp(-|w/v_s|^n)) / sigma0        [m]
    dz/dt = xdot - |xdot| / g(xdot) * z
    F_f   = sigma0 z + sigma1 dz/dt + sigma2 xdot

so that at constant velocity ``z -> g(xdot) sign(xdot)`` and
``F_f -> (F_c + (F_s - F_c) exp(-|xdot/v_s|^n)) sign(xdot) + sigma2 xdot``.

In the paper's state-space form (eq. 7), with ``x3 = A_c p_L / m_c``::

    x3' = alpha1 u - alpha2 x2 - alpha3 x3,
    alpha1 = 4 beta_e A_c D_p K_m / (m_c V_t),  alpha2 = 4 beta_e A_c^2 / (m_c V_t),
    alpha3 = 4 beta_e C_t / V_t.

The oil column is a spring of stiffness ``4 beta_e A_c^2 / V_t`` (9.07e9 N/m) on the mass
``m_c``: a lightly damped mode at ``sqrt(alpha2)`` = 2129 rad/s (339 Hz). Integration is
therefore RK4 on plain floats with substeps no larger than ``max_substep``, shortened inside
the step where the bristles or a stiff load need it (:func:`advance`, derived there), the
right-hand side written inline: 5-20x faster per step than numpy or ``solve_ivp`` would be
inside a 1 ms communication step.
"""
from __future__ import annotations

import math

from fmu_common.floats import EXP_ZERO_ABOVE, bind_c_math, exp_neg_power
from fmu_common.variables import Var, check_parameters, defaults

# c_exp, c_sqrt, c_isfinite, c_ceil: C's in the compiled core (physics.pxd), math's here
# (the same bits; C's ceil returns a double where math's returns the same integer)
bind_c_math(globals())

#: Plant parameters: name, unit, default, description, physical domain (INTERFACE.md).
PARAMETERS = (
    Var("V_t", "m3", 3.96739e-3, "Total compressed oil volume (paper Table 1)", "positive"),
    Var("A_c", "m2", 0.113354, "Effective piston area, 380 mm bore (paper Table 1)", "positive"),
    Var("m_c", "kg", 2000.0, "Mass referred to the piston (paper Table 1)", "positive"),
    Var("C_t", "m3/(s.Pa)", 9e-11, "Total leakage coefficient (paper Table 1)", "nonnegative"),
    Var("beta_e", "Pa", 7e8, "Effective bulk modulus of the oil (paper Table 1)", "positive"),
    Var("K_m", "1/(s.V)", 5.0, "Servo motor gain, 300 rpm/V as rev/(s.V) (paper Table 1)",
        "positive"),
    Var("D_p", "m3", 1.9e-5, "Pump displacement per revolution, 19 ml (paper Table 1)",
        "positive"),
    Var("sigma0", "N/m", 5.0e8, "LuGre bristle stiffness (assumed: F_c/sigma0 = 5 um)",
        "positive"),
    Var("sigma1", "N.s/m", 3.0e5, "LuGre bristle damping (assumed, below the passivity bound)",
        "nonnegative"),
    Var("sigma2", "N.s/m", 3.45e4, "Viscous friction; Table 1 B_c read as kN.s/mm",
        "nonnegative"),
    Var("F_c", "N", 2500.0, "Coulomb friction force (assumed)", "positive"),
    Var("F_s", "N", 3500.0, "Static (break-away) friction force (assumed, 1.4 F_c)", "positive"),
    Var("v_s", "m/s", 2.0e-3, "Stribeck velocity (assumed)", "positive"),
    Var("stribeck_exponent", "1", 2.0, "Stribeck shape exponent (assumed: Gaussian)", "positive"),
    Var("m_r", "1", 1.00, "Dead-zone slope for v >= b_r (assumed)", "positive"),
    Var("m_l", "1", 0.95, "Dead-zone slope for v <= b_l (assumed)", "positive"),
    Var("b_r", "V", 0.25, "Dead-zone right break point, >= 0 (assumed)", "nonnegative"),
    Var("b_l", "V", -0.30, "Dead-zone left break point, <= 0 (assumed)", "nonpositive"),
    Var("x_start", "m", 0.0, "Initial piston displacement"),
    Var("xdot_start", "m/s", 0.0, "Initial piston velocity"),
    Var("p_L_start", "Pa", 0.0, "Initial load pressure"),
    Var("z_start", "m", 0.0, "Initial LuGre bristle deflection"),
    Var("max_substep", "s", 2e-4, "Largest internal RK4 step inside one communication step",
        "positive"),
)

DEFAULTS = defaults(PARAMETERS)

#: Order of the state vector used by :func:`derivatives` and :func:`advance`.
STATE_NAMES = ("x", "xdot", "p_L", "z")
INPUT_NAMES = ("v", "F_load", "k_load", "x_load")


def load_inputs(u):
    """``(v, F_load, k_load, x_load)`` from ``u``; a 2-tuple ``(v, F_load)`` means no stiffness."""
    if len(u) > 2:
        return u[0], u[1], u[2], u[3]
    return u[0], u[1], 0.0, 0.0


class PlantVariables:
    """The plant's variables a step reads and writes (its inputs :data:`INPUT_NAMES`, its state
    and outputs :data:`OUTPUT_NAMES`) as fields: C doubles of one record when compiled
    (``physics.pxd``).

    The plant FMU's slave is one (its class derives from
    :class:`fmu_plant.sensors.MeasuredPlant`, which derives from this one), so that
    :func:`integrate` and :func:`commit` read and write them as C doubles, where
    attributes in the instance dictionary are a lookup and a boxed float each; the FMI calls,
    the FMU state and every other reader see them as attributes, as before. Any other
    container (a ``SimpleNamespace``) works too, through its attributes.

    No ``__init__``: a slave's constructor passes its arguments along its classes (FMI 3's
    adapter comes after this one), the core sets every variable, and compiled fields start at
    0.0; a container sets the fields it uses."""


#: the parameters :func:`advance` and :func:`step` read, held by :class:`Plant` as attributes
STEP_PARAMETERS = ("V_t", "A_c", "m_c", "C_t", "beta_e", "K_m", "D_p", "sigma0", "sigma1",
                   "sigma2", "F_c", "F_s", "v_s", "stribeck_exponent", "m_r", "m_l", "b_r",
                   "b_l", "max_substep")


class Plant(dict):
    """The plant's parameters as a read-only mapping, which every function here takes, with the
    values a step reads also held as attributes: C doubles in the compiled core
    (``physics.pxd``), so that :func:`advance` and :func:`step` read no dict and box no float.

    Build one per parameter set, ``Plant(params)`` from any mapping with the names of
    :data:`PARAMETERS` (more names are kept too: a slave's sensor parameters); :func:`advance`
    builds one itself from a plain mapping. ``end_x``, ``end_xdot``, ``end_p_L``, ``end_z``
    hold the state at the end of the last step integrated with it (:func:`_integrate`).
    """

    def __init__(self, params):
        dict.__init__(self, params)
        self.V_t, self.A_c, self.m_c = params["V_t"], params["A_c"], params["m_c"]
        self.C_t, self.beta_e = params["C_t"], params["beta_e"]
        self.K_m, self.D_p = params["K_m"], params["D_p"]
        self.sigma0, self.sigma1 = params["sigma0"], params["sigma1"]
        self.sigma2, self.F_c, self.F_s = params["sigma2"], params["F_c"], params["F_s"]
        self.v_s, self.stribeck_exponent = params["v_s"], params["stribeck_exponent"]
        self.m_r, self.m_l, self.b_r, self.b_l = (params["m_r"], params["m_l"], params["b_r"],
                                                  params["b_l"])
        self.max_substep = params["max_substep"]
        # |w / v_s| is capped where exp(-|w/v_s|^n) is already 0: the power can then not
        # overflow (_integrate; once per parameter set, not per step)
        self.r_cap = (EXP_ZERO_ABOVE ** (1.0 / self.stribeck_exponent)
                      if self.stribeck_exponent > 1.0 else math.inf)
        self.end_x = self.end_xdot = self.end_p_L = self.end_z = 0.0
        self.end_F_f = self.end_u = self.end_q_L = 0.0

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
    return TypeError("Plant parameters are read-only: build a new Plant from a changed mapping")


def plant(params) -> Plant:
    """``params`` as a :class:`Plant` (itself when it is one)."""
    return params if type(params) is Plant else Plant(params)


def validate_parameters(params) -> list[str]:
    """Every physically impossible value in ``params``, as messages naming the variable.

    Checks each domain of :data:`PARAMETERS`, then ``F_s >= F_c`` (the Stribeck curve falls
    from static to Coulomb friction).
    """
    errors = check_parameters(PARAMETERS, params)
    if not errors and params["F_s"] < params["F_c"]:
        errors.append(f"F_s = {params['F_s']!r} must be >= F_c = {params['F_c']!r}")
    return errors


def dead_zone(v, m_r, m_l, b_r, b_l):
    """Asymmetric dead zone ``u = DZ(v)`` of the servo drive (see module docstring)."""
    if v >= b_r:
        return m_r * (v - b_r)
    if v <= b_l:
        return m_l * (v - b_l)
    return 0.0


def stribeck_force(w, F_c, F_s, v_s, exponent):
    """Steady sliding friction magnitude ``F_c + (F_s - F_c) exp(-|w/v_s|^n)`` [N]."""
    return F_c + (F_s - F_c) * exp_neg_power(abs(w / v_s), exponent)


def bristle_rate(xdot, z, params):
    """LuGre ``dz/dt = xdot - |xdot| sigma0 z / stribeck_force(xdot)``."""
    g_sigma0 = stribeck_force(xdot, params["F_c"], params["F_s"], params["v_s"],
                              params["stribeck_exponent"])
    return xdot - abs(xdot) * params["sigma0"] * z / g_sigma0


def friction_force(xdot, z, params):
    """LuGre friction ``F_f = sigma0 z + sigma1 dz/dt + sigma2 xdot`` [N]."""
    zdot = bristle_rate(xdot, z, params)
    return params["sigma0"] * z + params["sigma1"] * zdot + params["sigma2"] * xdot


def _friction(P, xdot, z):
    """:func:`friction_force` on a :class:`Plant` (its attributes: C doubles compiled)."""
    g_sigma0 = stribeck_force(xdot, P.F_c, P.F_s, P.v_s, P.stribeck_exponent)
    zdot = xdot - abs(xdot) * P.sigma0 * z / g_sigma0
    return P.sigma0 * z + P.sigma1 * zdot + P.sigma2 * xdot


def steady_friction(xdot, params):
    """Friction at constant velocity ``xdot`` (bristles settled): the Stribeck curve."""
    magnitude = stribeck_force(xdot, params["F_c"], params["F_s"], params["v_s"],
                               params["stribeck_exponent"])
    return math.copysign(magnitude, xdot) + params["sigma2"] * xdot if xdot else 0.0


def load_flow(v, params):
    """Pump load flow ``q_L = D_p K_m DZ(v)`` [m3/s]."""
    u = dead_zone(v, params["m_r"], params["m_l"], params["b_r"], params["b_l"])
    return params["D_p"] * params["K_m"] * u


def derivatives(t, x, u, params):
    """Right-hand side ``dx/dt = f(t, x, u, params)`` of the plant.

    Parameters
    ----------
    t : float
        Time [s] (the plant is time-invariant; kept for the python-control signature).
    x : sequence of 4 floats
        State ``(x_c [m], xdot [m/s], p_L [Pa], z [m])``.
    u : sequence of 2 or 4 floats
        Inputs ``(v [V], F_load [N])`` or ``(v, F_load, k_load [N/m], x_load [m])``.
    params : mapping
        Parameter values by the names of :data:`PARAMETERS`.

    Returns
    -------
    tuple of 4 floats
        ``(dx_c/dt, dxdot/dt, dp_L/dt, dz/dt)``.
    """
    x_c, xdot, p_L, z = x
    v, F_load, k_load, x_load = load_inputs(u)
    F_load = F_load + k_load * (x_c - x_load)
    q_L = load_flow(v, params)
    zdot = bristle_rate(xdot, z, params)
    F_f = params["sigma0"] * z + params["sigma1"] * zdot + params["sigma2"] * xdot
    xddot = (params["A_c"] * p_L - F_f - F_load) / params["m_c"]
    p_dot = 4.0 * params["beta_e"] / params["V_t"] * (
        q_L - params["A_c"] * xdot - params["C_t"] * p_L)
    return xdot, xddot, p_dot, zdot


#: the names of :func:`output_values`, in its order
OUTPUT_NAMES = ("x", "xdot", "p_L", "z", "F_f", "u", "q_L")


def outputs(t, x, u, params):
    """Output map: ``dict`` of x, xdot, p_L, z, F_f, u (dead-zone output), q_L."""
    return dict(zip(OUTPUT_NAMES, output_values(x, u, params)))


def output_values(x, u, params):
    """The output map as a tuple in the order of :data:`OUTPUT_NAMES` (what the FMU publishes
    at every step, without building a dict)."""
    x_c, xdot, p_L, z = x
    v = u[0]
    dz_u = dead_zone(v, params["m_r"], params["m_l"], params["b_r"], params["b_l"])
    return (x_c, xdot, p_L, z, friction_force(xdot, z, params), dz_u,
            params["D_p"] * params["K_m"] * dz_u)


#: Work bound of one :func:`advance` call: RK4 substeps tried, rejected ones included. At about
#: 3 us a substep this bounds a call to a few tens of milliseconds (benchmarks/bench_plant_step.py).
MAX_SUBSTEPS = 20_000
#: ``omega h`` allowed on the stiffest oscillation: the default ``max_substep`` gives the oil
#: column (with the bristles at rest, 2187 rad/s) 0.44; a stiff load keeps that accuracy.
OMEGA_STEP = 0.45
#: ``a h`` aimed at on the bristle relaxation rate ``a = |xdot| sigma0 / g`` (RK4 damps by 0.375
#: where the exact factor is 0.368), and the most an accepted substep reaches at any stage.
BRISTLE_STEP = 1.0
BRISTLE_LIMIT = 2.0


class StepRefused(ArithmeticError):
    """:func:`advance` cannot integrate the step within :data:`MAX_SUBSTEPS`; the message says
    which rate made the substeps that short."""


def stiffness_bounds(u, params):
    """``(omega, damping)``: the largest oscillation frequency and damping rate [1/s] of the plant.

    Linearised at rest (``a = 0``) the mass sees three springs in parallel, the oil column
    ``4 beta_e A_c^2 / V_t``, the bristles ``sigma0`` (``z' = xdot`` like ``x'``) and the load
    ``k_load`` (its magnitude: a negative spring is a growth rate ``sqrt(|k_load|/m_c)``), and the
    dampers ``sigma1 + sigma2`` on the mass and leakage ``4 beta_e C_t / V_t`` on the pressure.
    Sliding, the bristles add the relaxation rate ``a``, bounded per substep in :func:`advance`.
    """
    P = plant(params)
    k_load = load_inputs(u)[2]
    return _omega(P, k_load), _damping(P)


def _omega(P, k_load):
    k_p = 4.0 * P.beta_e / P.V_t
    return c_sqrt((k_p * P.A_c ** 2 + P.sigma0 + abs(k_load)) / P.m_c)


def _damping(P):
    return (P.sigma1 + P.sigma2) / P.m_c + 4.0 * P.beta_e / P.V_t * P.C_t


def largest_substep(u, params):
    """The longest RK4 substep the stiffness allows before any motion: ``max_substep``, at most
    ``OMEGA_STEP / omega`` and ``1 / damping`` (:func:`stiffness_bounds`); 0 when a rate is not
    finite (parameters at the ends of their domains, such as ``V_t`` = 5e-324)."""
    return _largest_substep(plant(params), load_inputs(u)[2])


def _largest_substep(P, k_load):
    omega, damping = _omega(P, k_load), _damping(P)
    h = P.max_substep
    if not omega * h <= OMEGA_STEP:         # written so that a NaN or inf rate gives h = 0
        h = OMEGA_STEP / omega
    if not damping * h <= 1.0:
        h = 1.0 / damping
    return h if h > 0.0 else 0.0


def advance(x, u, dt, params):
    r"""Integrate the plant over ``dt`` with the inputs held, by RK4 with step control.

    Parameters
    ----------
    x : sequence of 4 floats
        State at the start of the step (see :func:`derivatives`).
    u : sequence of 2 or 4 floats
        ``(v, F_load[, k_load, x_load])``, held constant over the step (zero-order hold).
    dt : float
        Step length [s], > 0.
    params : mapping
        Parameter values.

    Returns
    -------
    tuple of 4 floats
        State at the end of the step.

    Raises
    ------
    StepRefused
        When the step would need more than :data:`MAX_SUBSTEPS` substeps; the message names the
        rate that made them short. Nothing else is raised for finite inputs and parameters
        within their domains (the Stribeck power cannot overflow).

    Notes
    -----
    Classical RK4 is kept (4th order, 4 evaluations, the nominal 339 Hz mode at ``omega h`` =
    0.44), but the substep ``h`` is chosen *inside* the step, before every substep, from three
    rates:

    * oscillation and damping (:func:`largest_substep`, fixed over the step since the inputs are
      held): ``h <= max_substep``, ``omega h <= OMEGA_STEP``, ``damping h <= 1``;
    * the bristles. Sliding at ``xdot``, ``dz/dt = xdot - a z`` with ``a = |xdot| sigma0 / g``
      and ``g >= F_c / sigma0``, a real eigenvalue ``-a`` with ``a <= s |xdot|``, ``s = sigma0 /
      F_c`` (2e5 s/m: 1 m/s is 2e5 1/s). RK4 is stable for ``a h <= 2.78``. The velocity grows
      inside the substep: a rolling force of 1 MN on the piston at rest accelerates it at
      500 m/s^2, so a substep chosen from ``xdot`` at its start (what this function did before,
      once per communication step) runs through ``a h`` of several hundred and explodes. So
      ``|xdot(t)| <= |xdot_0| + |xddot_0| h`` is used a priori: with ``w = s |xdot_0|`` and ``c =
      s |xddot_0|`` (``xddot_0`` is the first stage, computed anyway) the condition
      ``h (w + c h) <= BRISTLE_STEP`` gives ``h = 2 B / (w + sqrt(w^2 + 4 c B))``, and a
      posteriori every stage velocity must satisfy ``s |xdot_stage| h <= BRISTLE_LIMIT``, else the
      substep is halved and redone (first stage kept). A rejected substep leaves no trace.

    The remaining interval is cut into equal substeps of at most the allowed length, re-planned
    before every substep, so that the substeps shrink in a stiff transient and grow back after
    it; at the defaults none of the bounds is active and the step is ``ceil(dt / max_substep)``
    equal substeps, as before. The work is bounded by :data:`MAX_SUBSTEPS` (a step of more
    would take longer than a host can wait for one call): beyond it, or when ``dt`` alone needs
    more, :class:`StepRefused` is raised before any result is returned.

    The right-hand side is :func:`derivatives` written inline on local floats (in
    :func:`_integrate`, on a :class:`Plant`): this function is the hot path of every simulation.
    """
    P = plant(params)
    x_c, xdot, p_L, z = x
    v, F_load, k_load, x_load = load_inputs(u)
    _integrate(P, x_c, xdot, p_L, z, v, F_load, k_load, x_load, dt)
    return P.end_x, P.end_xdot, P.end_p_L, P.end_z


def step(s, dt, params):
    """One communication step of the plant held on the attribute container ``s``: its state
    ``x``, ``xdot``, ``p_L``, ``z`` advanced over ``dt`` with its inputs ``v``, ``F_load``,
    ``k_load``, ``x_load`` held (:func:`advance`), then the output map ``F_f``, ``u``, ``q_L``
    (:func:`output_values`): :func:`integrate`, then :func:`commit`. On a :class:`Plant` (built
    once) nothing but the container's attributes is a Python object. All or nothing; the plant
    FMU's step, with its sensors' sample between the two, is
    :func:`fmu_plant.sensors.measured_step`.

    Returns
    -------
    str or None
        Why the step was refused (:class:`StepRefused`, or a result that is not finite; ``s``
        is then unchanged), or None.
    """
    P = plant(params)
    refusal = integrate(s, dt, P)
    if refusal is None:
        commit(s, P)
    return refusal


#: the plant's results in the order of the FMU's outputs (the first non-finite one is named)
RESULT_NAMES = ("x", "xdot", "p_L", "F_f", "z", "u", "q_L")


def integrate(s, dt, params):
    """The step of :func:`step` without writing ``s``: the results go to the :class:`Plant`'s
    ``end_*`` fields (``end_x``, ``end_xdot``, ``end_p_L``, ``end_z``, ``end_F_f``, ``end_u``,
    ``end_q_L``), and :func:`commit` writes them. What lets the plant FMU compute its sensors
    on the new state before it writes anything (all or nothing: ``SlaveCore.step``).

    Returns why the step is refused (:class:`StepRefused`, or the first result in the order of
    :data:`RESULT_NAMES` that is not finite: ``"produced p_L = inf"``), or None."""
    P = plant(params)
    if isinstance(s, PlantVariables):  # the FMU's slave: its state and inputs in C
        R = s
        x, xdot, p_L, z = R.x, R.xdot, R.p_L, R.z
        v, F_load, k_load, x_load = R.v, R.F_load, R.k_load, R.x_load
    else:
        x, xdot, p_L, z = s.x, s.xdot, s.p_L, s.z
        v, F_load, k_load, x_load = s.v, s.F_load, s.k_load, s.x_load
    try:
        _integrate(P, x, xdot, p_L, z, v, F_load, k_load, x_load, dt)
    except StepRefused as refusal:
        return str(refusal)
    dz_u = dead_zone(v, P.m_r, P.m_l, P.b_r, P.b_l)
    P.end_F_f, P.end_u, P.end_q_L = _friction(P, P.end_xdot, P.end_z), dz_u, P.D_p * P.K_m * dz_u
    total = P.end_x + P.end_xdot + P.end_p_L + P.end_F_f + P.end_z + P.end_u + P.end_q_L
    if c_isfinite(total):  # else a NaN or inf somewhere, or finite values whose sum overflows
        return None
    for name, value in zip(RESULT_NAMES, (P.end_x, P.end_xdot, P.end_p_L, P.end_F_f, P.end_z,
                                          P.end_u, P.end_q_L)):
        if not c_isfinite(value):
            return f"produced {name} = {value!r}"
    return None  # finite values whose sum overflows


def commit(s, params):
    """Write the results of the last :func:`integrate` with the :class:`Plant` ``params`` to
    the container ``s``."""
    P = plant(params)
    if isinstance(s, PlantVariables):  # the FMU's slave: its state in C
        R = s
        R.x, R.xdot, R.p_L, R.z = P.end_x, P.end_xdot, P.end_p_L, P.end_z
        R.F_f, R.u, R.q_L = P.end_F_f, P.end_u, P.end_q_L
        return
    s.x, s.xdot, s.p_L, s.z = P.end_x, P.end_xdot, P.end_p_L, P.end_z
    s.F_f, s.u, s.q_L = P.end_F_f, P.end_u, P.end_q_L


def _ceil(q):
    """``ceil(q)``: C's for a finite ``q`` when compiled, else ``math.ceil``, which raises on
    inf and NaN as the pure core does (C's would return them)."""
    if c_isfinite(q):
        return c_ceil(q)
    return math.ceil(q)


def _integrate(P, x_c, xdot, p_L, z, v, F_load, k_load, x_load, dt):
    """The RK4 of :func:`advance` on plain numbers and a :class:`Plant` ``P``; the state at the
    end goes to ``P.end_x`` ... ``P.end_z`` (no tuple: C doubles throughout when compiled)."""
    F_load -= k_load * x_load       # F_L = F_load + k_load x_c, with x_c at each stage
    A_c, m_c, C_t = P.A_c, P.m_c, P.C_t
    sigma0, sigma1, sigma2 = P.sigma0, P.sigma1, P.sigma2
    F_c, dF = P.F_c, P.F_s - P.F_c
    inv_vs, expo = 1.0 / P.v_s, P.stribeck_exponent
    # locals: C types when compiled
    max_substeps, bristle_limit, r_cap = MAX_SUBSTEPS, BRISTLE_LIMIT, P.r_cap
    k_p = 4.0 * P.beta_e / P.V_t
    q_L = P.D_p * P.K_m * dead_zone(v, P.m_r, P.m_l, P.b_r, P.b_l)
    h_cap = _largest_substep(P, k_load)
    if not dt <= max_substeps * h_cap:
        omega, damping = _omega(P, k_load), _damping(P)
        raise StepRefused(
            f"a step of {dt:g} s needs {dt / h_cap if h_cap else math.inf:.3g} substeps of at most {h_cap:.3g} s "
            f"(oscillation {omega:.4g} rad/s with k_load = {k_load:g} N/m, damping "
            f"{damping:.3g} 1/s, max_substep = {P.max_substep:g} s), more than the "
            f"{MAX_SUBSTEPS} one step may take: shorten the communication step, or check the "
            "parameters behind these rates")
    s_b = sigma0 / F_c              # a <= s_b |xdot|: g never falls below F_c / sigma0
    bristle_step = BRISTLE_STEP
    b_step = bristle_step / s_b     # a h <= BRISTLE_STEP  <=>  h (|xdot| + |xddot| h) <= b_step
    n_left = _ceil(dt / h_cap * (1.0 - 1e-12))
    h_plan, t_left, tries, replan = dt / n_left, dt, 0, False

    while t_left > 0.0:
        # k1 (independent of h)
        w = xdot
        a = abs(w)
        r = a * inv_vs
        zd1 = w - a * sigma0 * z / (F_c + dF * c_exp(-(r if r < r_cap else r_cap) ** expo))
        vd1 = (A_c * p_L - sigma0 * z - sigma1 * zd1 - sigma2 * w - F_load - k_load * x_c) / m_c
        pd1 = k_p * (q_L - A_c * w - C_t * p_L)
        # the substep: equal pieces of the rest of the step, none longer than the rates allow;
        # re-planned when the bristles need shorter ones, and after that until back at h_cap
        acc, h = abs(vd1), h_plan
        if replan or h * (a + acc * h) > b_step:
            h = h_cap
            if h * (a + acc * h) > b_step:
                h = 2.0 * b_step / (a + c_sqrt(a * a + 4.0 * acc * b_step))
            n_left = _ceil(t_left / h * (1.0 - 1e-12))
            h = h_plan = t_left / n_left
            replan = h_plan < h_cap * (1.0 - 1e-9)
        elif n_left == 1:
            h = t_left              # land on dt exactly
        a_limit = bristle_limit / (s_b * h)     # largest stage |xdot| an accepted substep may have
        while True:
            tries += 1
            if tries > max_substeps:
                raise StepRefused(
                    f"the step needs more than {MAX_SUBSTEPS} substeps: {dt - t_left:.3g} s into "
                    f"it the piston moves at {xdot:.4g} m/s, where the bristle relaxation rate "
                    f"|xdot| sigma0 / F_c = {s_b * abs(xdot):.3g} 1/s limits a substep to "
                    f"{h:.3g} s (load F_load + k_load (x - x_load) = "
                    f"{F_load + k_load * x_c:.4g} N); a shorter communication step or a "
                    "smaller load")
            h2, h6 = 0.5 * h, h / 6.0
            # k2
            w = xdot + h2 * vd1
            zz = z + h2 * zd1
            pp = p_L + h2 * pd1
            a2 = abs(w)
            r = a2 * inv_vs
            zd2 = w - a2 * sigma0 * zz / (F_c + dF * c_exp(-(r if r < r_cap else r_cap) ** expo))
            vd2 = (A_c * pp - sigma0 * zz - sigma1 * zd2 - sigma2 * w - F_load
                   - k_load * (x_c + h2 * xdot)) / m_c
            pd2 = k_p * (q_L - A_c * w - C_t * pp)
            x2 = w
            # k3
            w = xdot + h2 * vd2
            zz = z + h2 * zd2
            pp = p_L + h2 * pd2
            a3 = abs(w)
            r = a3 * inv_vs
            zd3 = w - a3 * sigma0 * zz / (F_c + dF * c_exp(-(r if r < r_cap else r_cap) ** expo))
            vd3 = (A_c * pp - sigma0 * zz - sigma1 * zd3 - sigma2 * w - F_load
                   - k_load * (x_c + h2 * x2)) / m_c
            pd3 = k_p * (q_L - A_c * w - C_t * pp)
            x3 = w
            # k4
            w = xdot + h * vd3
            zz = z + h * zd3
            pp = p_L + h * pd3
            a4 = abs(w)
            r = a4 * inv_vs
            zd4 = w - a4 * sigma0 * zz / (F_c + dF * c_exp(-(r if r < r_cap else r_cap) ** expo))
            vd4 = (A_c * pp - sigma0 * zz - sigma1 * zd4 - sigma2 * w - F_load
                   - k_load * (x_c + h * x3)) / m_c
            pd4 = k_p * (q_L - A_c * w - C_t * pp)
            # a posteriori: the bristle rate at every stage (a NaN fails the test as well)
            if a2 <= a_limit and a3 <= a_limit and a4 <= a_limit:
                break
            h *= 0.5
            a_limit *= 2.0
            replan = True

        x_c += h6 * (xdot + 2.0 * x2 + 2.0 * x3 + w)
        xdot += h6 * (vd1 + 2.0 * vd2 + 2.0 * vd3 + vd4)
        p_L += h6 * (pd1 + 2.0 * pd2 + 2.0 * pd3 + pd4)
        z += h6 * (zd1 + 2.0 * zd2 + 2.0 * zd3 + zd4)
        t_left -= h
        n_left -= 1
    P.end_x, P.end_xdot, P.end_p_L, P.end_z = x_c, xdot, p_L, z
    return 0


def hydraulic_natural_frequency(params):
    """Oil-column natural frequency ``sqrt(4 beta_e A_c^2 / (V_t m_c))`` [rad/s]."""
    return math.sqrt(4.0 * params["beta_e"] * params["A_c"] ** 2
                     / (params["V_t"] * params["m_c"]))


def steady_velocity(v, F_load, params):
    """Steady sliding velocity for a held ``v`` (fixed point of the flow balance).

    Solves ``A_c xdot = q_L - C_t p_L`` with ``A_c p_L = F_f(xdot) + F_load`` and the steady
    Stribeck friction, by fixed-point iteration (the leakage correction is small).
    """
    q_L = load_flow(v, params)
    xdot = q_L / params["A_c"]
    for _ in range(100):
        p_L = (steady_friction(xdot, params) + F_load) / params["A_c"]
        xdot = (q_L - params["C_t"] * p_L) / params["A_c"]
    return xdot
