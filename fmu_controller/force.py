r"""Fixed roll-force rolling: a PI force controller driving the pump (same output ``v``).

The mill holds the roll force, and with it the line load and the porosity of the electrode
(``eps(q)`` of Meyer et al. depends on the line load alone), at a set-point ``F_ref``.

Derivation (nominal plant of :mod:`fmu_plant.physics`, the stand of :mod:`fmu_plant.stand`).
Below the oil-column mode the piston moves with the pump flow less leakage and compressibility,
``A_c xdot = q_L - C_t p_L - V_t/(4 beta_e) dp_L/dt``, and the roll force follows the piston
through the stand's stiffness ``k_F`` (mill and strip in series), ``dF/dt = k_F xdot``. With
``A_c p_L ~ F`` (friction and inertia small against a 300 kN load)::

    dF/dt = k_eff (q_L / A_c - C_t F / A_c^2),   k_eff = 1 / (1/k_F + V_t / (4 beta_e A_c^2))

the strip and the oil column as springs in series. The force is an integrator of the drive,
gain ``G = k_eff D_p K_m / A_c`` [N/(V.s)], with a slow leakage pole at ``k_eff C_t / A_c^2``:
``G`` = 2.2e6 N/(V.s) and the pole at 19 rad/s on the graphite anode at 300 kN (``k_F`` =
3.8e9 N/m, oil column 9.1e9 N/m).

Law, sampled every ``dt`` with the command held (zero-order hold)::

    eps_F = F_d - F_meas                          F_meas: the load cell (force_source = 0)
                                                  or A_c p_L (force_source = 1)
    v_ff  = DZ^-1( C_t F_d / (A_c D_p K_m) )      flow that holds the pressure against leakage,
                                                  through the nominal dead-zone inverse
    v     = clip(v_ff + Kp_F eps_F + v_i, +-v_max)
    v_i  <- v_i + Ki_F eps_F dt   (conditional integration, as the position PID)

``F_d`` is ``F_ref`` through the critically damped prefilter ``omega^2/(s + omega)^2``
(``ref_omega_F``), stepped exactly. Gains: the PI zero ``Ki_F/Kp_F`` = 20 rad/s sits on the
leakage pole it replaces, so the loop is an integrator ``Kp_F G / s`` with its crossover at
``Kp_F G``. What sets that crossover is the load cell, not the hydraulics (the sampled loop
would take up to about 50 1/s below the 2.5 krad/s mode of piston, oil column and strip, as
:mod:`fmu_controller.pid` derives): the loop passes the cell's noise below its crossover, so
the true force follows the part of it below the crossover, while the disturbance it rejects, the coating weight through the line load, lies below 3 rad/s (a wavelength of 1 m
at 30 m/min). ``Kp_F = 5e-6 V/N`` puts the crossover at 11 1/s: against a realistic load cell
(1 kN of noise, 0.1 % of a 1 MN range, at 100 Hz: 0.7 % of the 150 kN of the NMC cathode) the
true force stays within 0.31 % on coil-nmc (at 45 1/s: 0.57 %), and without noise within
0.12 % of the set-up force over the coating-weight variation; ``Ki_F = 1e-4 V/(N.s)``. The
integral takes up the rest of the leakage and dead band the feedforward misses. The set-point
prefilter ``ref_omega_F = 10 rad/s`` asks no more than that loop follows (at 20 rad/s a +5 %
step overshot by 5.6 % on the derivation's model, ``tests/test_force.py``). ``k_eff``
varies with the material (about 2-3e9 N/m over the two electrode sets): the loop keeps its
margins over that range.

Force from the pressure (``force_source = 1``) includes the seal friction (about 2.5 kN, 0.8 %
of 300 kN, and its sign flips with the motion); the load cell does not: the load cell is the
default.

Any step size: the set-point filter is stepped exactly for any ``dt`` (critically damped: no
overshoot of a held ``F_ref``), the integral grows by ``Ki_F eps_F dt``, and nothing is
differentiated; steps below 1e-9 s never reach the law (``fmu_common.core.MIN_STEP``).
"""
from __future__ import annotations

import math

from fmu_common.variables import Var

GAINS = (
    Var("Kp_F", "V/N", 5.0e-6, "Proportional gain on F_d - F", "positive"),
    Var("Ki_F", "V/(N.s)", 1.0e-4, "Integral gain on F_d - F (conditional integration)",
        "nonnegative"),
    Var("ref_omega_F", "rad/s", 10.0, "Bandwidth of the critically damped set-point prefilter",
        "positive"),
)
PARAMETERS = GAINS + (
    Var("v_max", "V", 10.0, "Drive command limit", "positive"),
    Var("force_source", "1", 0.0, "0: load cell input F_m; 1: A_c*p_L from the pressure",
        "nonnegative"),
    Var("feedforward", "1", 1.0, "1: leakage feedforward through the dead-zone inverse; 0: off",
        "nonnegative"),
    Var("A_c", "m2", 0.113354, "Nominal piston area", "positive"),
    Var("C_t", "m3/(s.Pa)", 9e-11, "Nominal leakage coefficient", "nonnegative"),
    Var("D_p", "m3", 1.9e-5, "Nominal pump displacement", "positive"),
    Var("K_m", "1/(s.V)", 5.0, "Nominal servo motor gain", "positive"),
    Var("m_r", "1", 1.0, "Nominal dead-zone slope, v >= b_r", "positive"),
    Var("m_l", "1", 0.95, "Nominal dead-zone slope, v <= b_l", "positive"),
    Var("b_r", "V", 0.25, "Nominal dead-zone right break point", "nonnegative"),
    Var("b_l", "V", -0.30, "Nominal dead-zone left break point", "nonpositive"),
)
INPUTS = (
    Var("F_ref", "N", 0.0, "Roll-force set-point (a step is fine: it is shaped)"),
    Var("F_m", "N", 0.0, "Measured roll force (the stand's load cell)"),
    Var("p_L", "Pa", 0.0, "Measured load pressure (force_source = 1)"),
)
INPUT_LIMITS = {"F_ref": 1e9, "F_m": 1e9, "p_L": 1e9}
OUTPUTS = (
    Var("v", "V", 0.0, "Drive command voltage, saturated to +-v_max"),
    Var("F_d", "N", 0.0, "Shaped force set-point the loop tracks"),
    Var("e_F", "N", 0.0, "Force error F_meas - F_d of the sample the command came from"),
)
STATES = (
    Var("F_d_dot", "N/s", 0.0, "Rate of the shaped set-point (prefilter state)"),
    Var("v_i", "V", 0.0, "Integral action: Ki_F times the integral of F_d - F"),
)


def validate(p) -> list[str]:
    """``force_source`` and ``feedforward`` are switches: 0 or 1."""
    return [f"{name} = {p[name]!r} must be 0 or 1" for name in ("force_source", "feedforward")
            if p[name] not in (0.0, 1.0)]


def measured_force(p, F_m, p_L) -> float:
    """The force the loop holds: the load cell, or ``A_c p_L`` (includes friction)."""
    return p["A_c"] * p_L if p["force_source"] == 1.0 else F_m


def holding_command(F, p) -> float:
    """The drive voltage whose pump flow equals the leakage at force ``F`` (dead-zone inverse)."""
    u = p["C_t"] * F / (p["A_c"] * p["D_p"] * p["K_m"])
    if u > 0.0:
        return u / p["m_r"] + p["b_r"]
    if u < 0.0:
        return u / p["m_l"] + p["b_l"]
    return 0.0


def prefilter_step(y, y_dot, target, omega, dt):
    """Exact step of ``y'' = omega^2 (target - y) - 2 omega y'`` over ``dt``, target held.

    With ``e = y - target``: ``e(t) = (e0 + (omega e0 + y0') t) exp(-omega t)`` and
    ``y'(t) = (y0' - omega (omega e0 + y0') t) exp(-omega t)``.
    """
    e0 = y - target
    b = omega * e0 + y_dot
    decay = math.exp(-omega * dt)
    return target + (e0 + b * dt) * decay, (y_dot - omega * b * dt) * decay


def reset(s, p) -> None:
    """Set-point filter at rest on ``F_ref``; the integral holds what the feedforward misses."""
    s.F_d, s.F_d_dot = s.F_ref, 0.0
    s.v_i = 0.0
    s.e_F = measured_force(p, s.F_m, s.p_L) - s.F_d
    s.v = holding_command(s.F_d, p) if p["feedforward"] == 1.0 else 0.0


def update(s, p, dt) -> None:
    """One sample: the command from the inputs now, then the integral and the prefilter."""
    eps = s.F_d - measured_force(p, s.F_m, s.p_L)
    v_ff = holding_command(s.F_d, p) if p["feedforward"] == 1.0 else 0.0
    v_raw = v_ff + p["Kp_F"] * eps + s.v_i
    v_max = p["v_max"]
    s.v = min(max(v_raw, -v_max), v_max)
    s.e_F = -eps
    if abs(v_raw) <= v_max or (eps > 0.0) != (v_raw > 0.0):
        s.v_i += p["Ki_F"] * eps * dt
    s.F_d, s.F_d_dot = prefilter_step(s.F_d, s.F_d_dot, s.F_ref, p["ref_omega_F"], dt)
