r"""The controller's model of the oil column: exact one-step maps with flow and force held.

State ``X = (x, xdot, p_L)`` of the piston on its oil column (``k_p = 4 beta_e/V_t``)::

    x' = xdot,   m_c xdot' = A_c p_L - F,   p_L' = k_p (q - A_c xdot - C_t p_L)

with the delivered flow ``q`` and the lumped force ``F = F_f + F_load`` held over the step
(zero-order hold, the exactness a 1 ms step of the 339 Hz mode needs: ``omega dt`` = 2.1 rad,
where any low-order quadrature is far off). ``X+ = Phi X + G_q q + G_F F`` is read from
``expm`` of the 5x5 matrix of ``(X, q, F)``. The adaptive controller uses it both ways: from
two measured samples it recovers ``(q, F)`` over the step (:func:`flow_and_force`), and from
one sample and the held ``(q, F)`` it predicts the next sample (:func:`predict`).
"""
from __future__ import annotations

import math
from functools import lru_cache


@lru_cache(maxsize=16)
def rows(A_c, m_c, k_p, C_t, dt):
    """``(x, xdot, p_L, volume)`` rows of the one-step map, each ``(Phi row, G_q, G_F)``.

    ``volume`` is the row of ``A_c x + p_L/k_p``, into which ``F`` enters only through the
    leakage integral.
    """
    import numpy as np
    from scipy.linalg import expm

    m = np.zeros((5, 5))
    m[0, 1] = 1.0
    m[1, 2], m[1, 4] = A_c / m_c, -1.0 / m_c
    m[2, 1], m[2, 2], m[2, 3] = -k_p * A_c, -k_p * C_t, k_p
    e = expm(m * dt)
    volume = A_c * e[0, :5] + e[2, :5] / k_p
    return tuple(tuple(float(v) for v in row) for row in (e[0, :5], e[1, :5], e[2, :5], volume))


def model_rows(p, dt):
    """:func:`rows` for the nominal parameters in ``p`` (``A_c, m_c, beta_e, V_t, C_t``)."""
    return rows(p["A_c"], p["m_c"], 4.0 * p["beta_e"] / p["V_t"], p["C_t"], dt)


def flow_and_force(p, x0, xdot0, p0, x1, xdot1, p1, dt):
    """Delivered flow ``q`` [m3/s] and lumped force ``F`` [N], each held over ``[t, t+dt]``,
    from the measurements at both ends (the volume and ``xdot`` rows solved for ``(q, F)``).

    ``(nan, nan)`` when the two rows are singular in floating point (absurd nominal values, such
    as ``A_c = C_t = 1e12``, found by the property tests): the law's command is then not finite,
    and the FMU layer refuses the step with the state kept instead of raising."""
    A_c = p["A_c"]
    k_p = 4.0 * p["beta_e"] / p["V_t"]
    _, b, _, a = rows(A_c, p["m_c"], k_p, p["C_t"], dt)
    ra = A_c * x1 + p1 / k_p - (a[0] * x0 + a[1] * xdot0 + a[2] * p0)
    rb = xdot1 - (b[0] * x0 + b[1] * xdot0 + b[2] * p0)
    det = a[3] * b[4] - a[4] * b[3]
    if det == 0.0 or det != det:
        return math.nan, math.nan
    return (ra * b[4] - a[4] * rb) / det, (a[3] * rb - ra * b[3]) / det


def predict(p, x, xdot, p_L, q, F, dt):
    """``(x, xdot, p_L)`` at ``t+dt`` from the state at ``t`` with ``q`` and ``F`` held."""
    rx, rv, rp, _ = model_rows(p, dt)
    return (rx[0] * x + rx[1] * xdot + rx[2] * p_L + rx[3] * q + rx[4] * F,
            rv[0] * x + rv[1] * xdot + rv[2] * p_L + rv[3] * q + rv[4] * F,
            rp[0] * x + rp[1] * xdot + rp[2] * p_L + rp[3] * q + rp[4] * F)
