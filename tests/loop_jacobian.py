"""The sampled closed loop of a controller law on the plant as a one-step map, and the largest
|eigenvalue| of its Jacobian at a point (central differences): shared by the law tests."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from fmu_plant import physics


def one_step_map(law, pc, pp, dt, delay):
    """``(step, names, vec)``: ``step(vec)`` advances ``vec = plant state (4) + the law's
    states, outputs, v, x_d, e`` by one sample; ``delay=1``: the plant applies the previous
    command (a Jacobi master); ``vec`` is the state after ``law.reset`` at rest at 0."""
    names = [v.name for v in law.STATES + law.OUTPUTS] + ["v", "x_d", "e"]

    def step(vec):
        s = SimpleNamespace(**dict(zip(names, vec[4:])))
        previous = s.v
        law.update(s, pc, 0.0, vec[0], vec[1], vec[2], dt)
        plant = physics.advance(tuple(vec[:4]), (previous if delay else s.v, 0.0), dt, pp)
        return np.array(list(plant) + [getattr(s, n) for n in names])

    s = SimpleNamespace()
    law.reset(s, pc, 0.0, 0.0, 0.0, 0.0)
    return step, names, np.array([0.0] * 4 + [getattr(s, n) for n in names])


def spectral_radius_at(step, vec, keep, plant_steps, conserved=False):
    """Largest |eigenvalue| of ``step``'s Jacobian at ``vec`` over the entries ``keep``;
    ``plant_steps``: the difference steps of the plant's entries kept; ``conserved``: drop the
    eigenvalue 1 of a conserved combination (presliding: z - x)."""
    h = np.maximum(np.abs(vec), 1.0) * 1e-7
    h[:len(plant_steps)] = plant_steps
    jac = np.empty((len(keep), len(keep)))
    for j, i in enumerate(keep):
        d = np.zeros_like(vec)
        d[i] = h[i]
        jac[:, j] = ((step(vec + d) - step(vec - d)) / (2 * h[i]))[keep]
    eigenvalues = np.linalg.eigvals(jac)
    if conserved:
        eigenvalues = np.array([e for e in eigenvalues if abs(e - 1.0) > 1e-7])
    return float(max(abs(eigenvalues)))
