"""The closed loop without FMI: the plant physics and a controller law module, in one loop.

This is the same loop a co-simulation master runs over the FMUs (plant continuous by RK4, the
controller sampled every ``dt`` with its command held), without the FMI layer: the reference
for FMU results, and the cost of the model itself in the benchmark. Plain floats inside the
loop, results written into preallocated numpy arrays.

Row convention: row ``k`` is time ``t_k = k*dt``; it holds the plant state at ``t_k``, the
shaped reference ``x_d(t_k)``, the error ``e_k = x(t_k) - x_d(t_k)``, and the command ``v_k``
computed from the measurements at ``t_k``; ``F_f`` is the plant's friction at ``t_k`` and ``u``
its dead-zone output for the command it applies over ``[t_k, t_k + dt]``. The law's OUTPUTS
(estimates) are recorded right after its sample at ``t_k``.

Coupling: ``"gauss-seidel"`` (``delay=0``, the project's master: controller, then plant):
``v_k`` is applied over ``[t_k, t_k + dt]``. ``"jacobi"`` (``delay=1``; libcosim's and ecos'
fixed-step algorithm, ``orchestrator.master.system`` with ``coupling="jacobi"``): every component steps
from the outputs at ``t_k``, so the plant applies ``v_{k-1}`` over ``[t_k, t_k + dt]`` (over the
first step the law's output after ``reset``) and ``v_k`` one step later. ``"plant-first"``
(Gauss-Seidel with ``order=["plant", "controller"]``): the plant steps first with the command
held since the last exchange, then the controller takes its sample ``k`` (clock ``t_k``) from the
plant's outputs at ``t_{k+1}``; its ``v_k`` is applied over ``[t_{k+1}, t_{k+2}]``. Seen by the
controller, the loop has no delay, but its clock is one sample behind the plant's.

Sensors (``sensors``, values of :data:`fmu_plant.sensors.PARAMETERS`): the controller's inputs
are :func:`fmu_plant.sensors.measure` of the plant state, as the plant FMU's ``x_m``,
``xdot_m``, ``p_L_m``; the recorded ``x``, ``xdot``, ``p_L`` (and ``e``) are the true ones, the
measurements are recorded as ``x_m``, ``xdot_m``, ``p_L_m``. Default: ideal sensors.
"""
from __future__ import annotations

import operator
from types import SimpleNamespace

import numpy as np

from fmu_common.variables import defaults
from fmu_plant import physics, sensors as sensor_model

COLUMNS = ("time", "x", "xdot", "p_L", "z", "F_f", "u", "v", "x_d", "e", "x_m", "xdot_m",
           "p_L_m")
COUPLINGS = ("gauss-seidel", "plant-first", "jacobi")


_CONTAINERS: dict = {}


def container(model, values):
    """A container of the variables of ``model`` (a law, or the sensor model) holding ``values``
    ({name: value}): an instance of a class derived from the model's record (``model.RECORD``,
    its variables as C fields when compiled) where it has one, as the FMUs' slaves are, else a
    ``SimpleNamespace``."""
    record = getattr(model, "RECORD", None)
    if record is None:
        return SimpleNamespace(**values)
    kind = _CONTAINERS.get(record)
    if kind is None:  # a class of its own: a record has no instance dict for the other names
        kind = _CONTAINERS[record] = type(f"{record.__name__}Container", (record,), {})
    s = kind()
    for name, value in values.items():
        setattr(s, name, value)
    return s


def simulate(law, ctrl_params, plant_params, x_ref_fn, F_load_fn, dt=1e-3, t_end=3.0,
             plant_start=None, x_ref0=None, delay=0, coupling=None, sensors=None):
    """Simulate the sampled closed loop of ``law`` on the plant.

    Parameters
    ----------
    law : module
        A controller law with ``PARAMETERS``, ``STATES``, ``OUTPUTS``, ``reset`` and ``update``
        (e.g. :mod:`fmu_controller.adaptive`).
    ctrl_params, plant_params : mapping or None
        Overrides of the law's and the plant's parameter defaults.
    x_ref_fn, F_load_fn : callable
        Raw set-point [m] and load force [N] as functions of time, sampled at each ``t_k``.
    dt : float
        Controller sample and communication step [s].
    t_end : float
        End time [s]; rows ``k = 0 .. round(t_end/dt)``.
    plant_start : sequence of 4 floats, optional
        Plant state ``(x, xdot, p_L, z)`` at t = 0; default the plant's ``*_start`` parameters.
    x_ref0 : float, optional
        Set-point the controller initialises on (its input at initialisation); default the
        initial ``x``.
    delay : {0, 1}
        Shorthand for ``coupling``: 0 Gauss-Seidel, 1 Jacobi.
    coupling : {"gauss-seidel", "plant-first", "jacobi"}, optional
        The master's coupling (module docstring); overrides ``delay``.
    sensors : mapping, optional
        Overrides of :data:`fmu_plant.sensors.PARAMETERS` (default: ideal sensors), e.g.
        ``fmu_plant.sensors.SENSOR_SETS["realistic"]`` with a ``sensor_seed``.

    Returns
    -------
    dict of numpy arrays
        :data:`COLUMNS` and the law's OUTPUTS, one row per sample.
    """
    if coupling is None:
        if delay not in (0, 1):
            raise ValueError(f"delay = {delay!r} must be 0 (Gauss-Seidel) or 1 (Jacobi)")
        coupling = COUPLINGS[2 * delay]
    if coupling not in COUPLINGS:
        raise ValueError(f"coupling = {coupling!r} is not one of {', '.join(COUPLINGS)}")
    p = defaults(law.PARAMETERS)
    p.update(ctrl_params or {})
    errors = law.validate(p)
    if errors:
        raise ValueError("; ".join(errors))
    p = getattr(law, "Parameters", dict)(p)  # a law's own form, where it has one: read no dict
    pp = dict(physics.DEFAULTS)
    pp.update(plant_params or {})
    ps = defaults(sensor_model.PARAMETERS)
    ps.update(sensors or {})
    errors = sensor_model.validate(ps)
    if errors:
        raise ValueError("; ".join(errors))
    pp = physics.Plant(pp)
    if plant_start is None:
        plant_start = (pp["x_start"], pp["xdot_start"], pp["p_L_start"], pp["z_start"])
    state = tuple(float(v) for v in plant_start)
    n = int(round(t_end / dt)) + 1
    names = tuple(spec.name for spec in law.OUTPUTS)
    # a row a sample as one tuple in a list, the columns made at the end: one list append a
    # sample instead of a numpy item assignment a value (the values are the same floats)
    rows = []
    record = rows.append
    estimates = operator.attrgetter(*names) if len(names) > 1 else \
        (lambda s: tuple(getattr(s, name) for name in names))

    m = container(sensor_model, {spec.name: spec.start for spec in sensor_model.STATES
                                 + sensor_model.OUTPUTS})
    sensor_model.reset(m, ps, state[0], state[1], state[2])
    s = container(law, {spec.name: spec.start for spec in law.STATES + law.OUTPUTS
                        + tuple(getattr(law, "EXTRA_INPUTS", ()))})
    law.reset(s, p, state[0] if x_ref0 is None else x_ref0, m.x_m, m.xdot_m, m.p_L_m)
    # the sensors' sample with their parameters typed once, as the plant FMU does
    advance, update, measure = physics.advance, law.update, sensor_model.Sensors(ps).measure
    m_r, m_l, b_r, b_l = pp["m_r"], pp["m_l"], pp["b_r"], pp["b_l"]
    friction = physics.friction_force
    jacobi, plant_first = coupling == "jacobi", coupling == "plant-first"
    v_held = s.v                         # the law's output before its first sample
    for k in range(n):
        t = k * dt
        x, xdot, p_L, z = state
        x_d = s.x_d
        sample = (m.x_m, m.xdot_m, m.p_L_m)
        if plant_first:                  # the plant steps first; the law sees t_k+1
            v = v_held
            if k < n - 1:
                state = advance(state, (v, F_load_fn(t)), dt, pp)
                measure(m, state[0], state[1], state[2], dt)
            update(s, p, x_ref_fn(t), m.x_m, m.xdot_m, m.p_L_m, dt)
            v_held = s.v
        else:
            update(s, p, x_ref_fn(t), m.x_m, m.xdot_m, m.p_L_m, dt)
            if jacobi:
                v, v_held = v_held, s.v  # apply the previous output, hold this one
            else:
                v = s.v
        u = m_r * (v - b_r) if v >= b_r else m_l * (v - b_l) if v <= b_l else 0.0
        record((t, x, xdot, p_L, z, friction(xdot, z, pp), u, s.v, x_d, x - x_d) + sample
               + estimates(s))
        if k < n - 1 and not plant_first:
            state = advance(state, (v, F_load_fn(t)), dt, pp)
            measure(m, state[0], state[1], state[2], dt)
    table = np.array(rows, dtype=float).reshape(n, len(COLUMNS) + len(names)).T.copy()
    return dict(zip(COLUMNS + names, table))
