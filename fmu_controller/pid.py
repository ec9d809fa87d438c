r"""Position PID with conditional-integration anti-windup: the paper's first baseline.

Law, sampled every ``dt`` with the command held (zero-order hold) until the next sample::

    eps   = x_d - x                                   position error (e = -eps is the output)
    v_raw = Kp eps + v_i + Kd (x_d' - xdot)           derivative on the error *rate*, from the
                                                      measured velocity (no differentiation)
    v     = clip(v_raw, -v_max, v_max)
    v_i  <- v_i + Ki eps dt    unless |v_raw| > v_max and eps pushes v_raw further out

The integral is kept in volts (``v_i``, the integral action's share of the command), so a
restore or a change of ``Ki`` never rescales it.

Anti-windup: conditional integration (clamping), not back-calculation. The saturation is a
known hard limit inside the controller, so freezing the integrator while the command is
saturated *and* the error would drive it further into saturation is exact and needs no extra
gain; back-calculation needs a tracking time constant, one more number to tune and justify.
The integrator keeps integrating inside the dead band (|v| < 0.30 V): winding through the
dead band is exactly its job.

Any step size: the command is a function of the sample (no difference quotient), the integral
grows by ``Ki eps dt`` over the step the command is held for and the prefilter is exact for
any ``dt``, so steps that vary are integrated as they come and a short step moves the integral
by a short amount. Steps below 1e-9 s never reach the law (``fmu_common.core.MIN_STEP``).

Tuning for THIS plant (nominal values of INTERFACE.md)
------------------------------------------------------
* The flow gain is ``g = D_p K_m / A_c = 8.38e-4 (m/s)/V``: between the dead band and the
  oil-column mode the piston velocity follows the command, so the position loop is an
  integrator and ``Kv = Kp g`` [1/s] is its crossover.
* The oil column is a spring of ``4 beta_e A_c^2 / V_t = 9.07e9 N/m`` on 2000 kg: a mode at
  2129 rad/s (339 Hz) with damping ratio about 0.02 (leakage and viscous friction only). A
  position loop cannot add damping to it (only pressure feedback could), and the 1 ms sample
  with its zero-order hold puts about 60 degrees of lag on it, so the loop gain at the mode is
  the limit. The discretised linear loop (plant sliding or presliding on the LuGre bristles,
  zero-order hold, 1 ms, with the integrator below) becomes unstable at ``Kp = 2.2e5 V/m``
  (``Kv`` about 185 1/s), and at ``1.56e5 V/m`` with a 20 % softer oil column (``beta_e``).
* ``Kp = 8e4 V/m``: ``Kv = 67 1/s`` (10.7 Hz), a gain margin of 2.8 (8.9 dB) against the nominal
  limit and 1.95 (5.8 dB) against the softer one, 32 times below the hydraulic mode and 47 times
  below the sample rate; the mode keeps a decay rate of about 27 1/s. At this gain the 0.25 V
  dead band alone costs 3 um of error, which the integrator removes.
* ``Ki = 2.4e6 V/(m.s)``: PI zero at ``Ki/Kp = 30 rad/s``. With ``s^2 + Kv s + Kv Ki/Kp`` the
  position/integral pair is critically damped at ``Ki/Kp = Kv/4 = 17 rad/s``; 30 rad/s puts it at
  damping 0.74 and 46 rad/s (discrete loop poles -33.6 +- 30.8j, the same within 1 rad/s for a
  plant ``beta_e`` 20 % off and for presliding), the usual compromise: the integrator pushes
  through the dead band and the friction in tens of milliseconds, with about 24 degrees of phase
  taken at crossover (phase margin about 64 degrees).
* ``Kd = 0``: any derivative gain above 44 V.s/m destabilises the oil-column mode at
  1 ms (the command-to-velocity response has a resonant peak ``g / (2 zeta)`` of about
  0.02 (m/s)/V there, behind the sample delay), and below that it adds nothing: at crossover the
  plant is already an integrator with -90 degrees, so no lead is needed. ``Kd`` stays a
  parameter; with ``Kd > 0`` its ``x_d'`` part also acts as velocity feed-forward.

The paper (Section 4) compares with a PID but gives no PID gains, so ``GAIN_SETS["paper"]``
equals ``GAIN_SETS["default"]``.
"""
from __future__ import annotations

from fmu_common.variables import Var
from fmu_controller import common, prefilter

GAINS = (
    Var("Kp", "V/m", 8.0e4, "Proportional gain on x_d - x", "positive"),
    Var("Ki", "V/(m.s)", 2.4e6, "Integral gain on x_d - x (conditional integration)",
        "nonnegative"),
    Var("Kd", "V.s/m", 0.0, "Derivative gain on the error rate x_d' - xdot (measured velocity)",
        "nonnegative"),
)
PARAMETERS = common.SHARED_PARAMETERS + common.NOMINAL_HYDRAULICS + GAINS
STATES = common.PREFILTER_STATES + (
    Var("v_i", "V", 0.0, "Integral action: Ki times the integral of x_d - x"),
)
OUTPUTS = ()

#: What each input must be (the modelDescription's descriptions).
INPUT_NOTES = {
    "x": "Measured piston displacement (encoder, e.g. plant.x_m): the feedback",
    "xdot": "Measured piston velocity: used only with Kd > 0 (may be unconnected at Kd = 0)",
    "p_L": "Measured load pressure: not used (may be unconnected)",
}

_DEFAULT = {spec.name: spec.start for spec in GAINS}
#: The paper gives no PID gains: "paper" is the default tuning.
GAIN_SETS = {"default": dict(_DEFAULT), "paper": dict(_DEFAULT)}


def validate(p) -> list[str]:
    """Nothing beyond the domains of :data:`PARAMETERS` (all gains >= 0, Kp > 0)."""
    return []


def reset(s, p, x_ref, x, xdot, p_L) -> None:
    """Command 0, integral 0, prefilter at rest on the measured ``x`` (a set-point given as a
    start value is approached along the prefilter)."""
    prefilter.store(s, prefilter.at_rest(x))   # bumpless: from the measured position
    s.v_i = 0.0
    s.v = 0.0
    s.e = x - s.x_d


def update(s, p, x_ref, x, xdot, p_L, dt) -> None:
    """One sample: the command from the inputs at t, then integral and prefilter advanced."""
    eps = s.x_d - x
    v_raw = p["Kp"] * eps + s.v_i + p["Kd"] * (s.x_d_dot - xdot)
    v_max = p["v_max"]
    s.v = min(max(v_raw, -v_max), v_max)
    s.e = -eps
    if abs(v_raw) <= v_max or (eps > 0.0) != (v_raw > 0.0):
        s.v_i += p["Ki"] * eps * dt
    prefilter.advance(s, x_ref, p["ref_omega"], dt)
