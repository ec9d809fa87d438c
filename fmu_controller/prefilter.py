r"""The reference prefilter shared by all controllers: ``x_d = w^4 / (s + w)^4 x_ref``.

A critically damped 4th-order low-pass (``w = ref_omega``) turns a raw set-point (a step is
fine) into a reference ``x_d`` with three continuous derivatives, which backstepping needs
(``x_d'``, ``x_d''`` and ``x_d'''`` enter ``x2d``, ``x3d`` and the derivative of ``x3d``).

State ``r = (x_d, x_d', x_d'', x_d''')`` in controllable canonical form::

    x_d'''' = w^4 (x_ref - x_d) - 4 w^3 x_d' - 6 w^2 x_d'' - 4 w x_d'''

The controller holds ``x_ref`` over a communication step, so the filter is discretised exactly
for a zero-order-hold input: ``r[k+1] = Ad r[k] + Bd x_ref[k]`` with ``Ad = expm(A dt)``; one
step of any length is exact, whatever the step size. The closed-form step response from rest is
``x_d(t) = 1 - exp(-w t) (1 + w t + (w t)^2/2 + (w t)^3/6)``.

Steps that vary or shrink: the filter stays exact, and because its poles are real (critically
damped) ``x_d`` never overshoots a held set-point, at any sequence of steps. ``Ad`` and ``Bd``
are cached for the last 16 step lengths; a host whose steps all differ in their last bits
(``t + h`` sums) pays one ``expm`` per step, a few tens of microseconds.
"""
from __future__ import annotations

import math
from functools import lru_cache

STATE_NAMES = ("x_d", "x_d_dot", "x_d_ddot", "x_d_dddot")


@lru_cache(maxsize=16)
def discretize(omega: float, dt: float):
    """``(Ad, Bd)`` as tuples of floats for the filter with bandwidth ``omega`` and step ``dt``."""
    import numpy as np
    from scipy.linalg import expm

    w = omega
    a = np.array([[0.0, 1.0, 0.0, 0.0],
                  [0.0, 0.0, 1.0, 0.0],
                  [0.0, 0.0, 0.0, 1.0],
                  [-w**4, -4 * w**3, -6 * w**2, -4 * w]])
    b = np.array([0.0, 0.0, 0.0, w**4])
    # expm of the augmented matrix [[A, B], [0, 0]] gives Ad and Bd in one go.
    m = np.zeros((5, 5))
    m[:4, :4] = a * dt
    m[:4, 4] = b * dt
    e = expm(m)
    ad = tuple(tuple(float(v) for v in row) for row in e[:4, :4])
    bd = tuple(float(v) for v in e[:4, 4])
    return ad, bd


def at_rest(x_ref: float):
    """Filter state at rest on ``x_ref`` (no transient)."""
    return (float(x_ref), 0.0, 0.0, 0.0)


def step(r, x_ref: float, omega: float, dt: float):
    """Advance the filter state ``r`` by ``dt`` with ``x_ref`` held; the new state."""
    ad, bd = discretize(float(omega), float(dt))
    r0, r1, r2, r3 = r
    # unrolled (the compiled core keeps it on C doubles); each row sums left to right
    (a00, a01, a02, a03), (a10, a11, a12, a13), (a20, a21, a22, a23), (a30, a31, a32, a33) = ad
    b0, b1, b2, b3 = bd
    return (a00 * r0 + a01 * r1 + a02 * r2 + a03 * r3 + b0 * x_ref,
            a10 * r0 + a11 * r1 + a12 * r2 + a13 * r3 + b1 * x_ref,
            a20 * r0 + a21 * r1 + a22 * r2 + a23 * r3 + b2 * x_ref,
            a30 * r0 + a31 * r1 + a32 * r2 + a33 * r3 + b3 * x_ref)


def step_response(t: float, omega: float) -> float:
    """Closed-form unit-step response from rest, ``x_d(t)`` for ``x_ref = 1``."""
    wt = omega * t
    return 1.0 - math.exp(-wt) * (1.0 + wt + wt * wt / 2.0 + wt ** 3 / 6.0)


def load(s):
    """The filter state held on the attribute container ``s`` (:data:`STATE_NAMES`)."""
    return s.x_d, s.x_d_dot, s.x_d_ddot, s.x_d_dddot


def store(s, r) -> None:
    """Write the filter state ``r`` onto ``s`` under :data:`STATE_NAMES`."""
    s.x_d, s.x_d_dot, s.x_d_ddot, s.x_d_dddot = r


def advance(s, x_ref: float, omega: float, dt: float) -> None:
    """Advance the filter state held on ``s`` by ``dt`` with ``x_ref`` held."""
    store(s, step(load(s), x_ref, omega, dt))
