"""The least-squares problem of a plant fit: unknowns, weighted residuals, their Jacobian.

Output error: each log is simulated from its own initial state with its logged command and
load (:mod:`.model`), and the residuals are the measured minus the simulated position and
pressure, each divided by its measurement's noise (``sigma_x``, ``sigma_p``: the standard
deviation of one sample, a quantiser's ``q / sqrt(12)`` included), so that the sum of squares is
``-2 log`` of the Gaussian likelihood and the Jacobian's ``J^T J`` is the Fisher information.

The unknowns (:class:`Unknown`) are the plant parameters asked for and, per log, its nuisance
parameters: the initial position ``x0`` and friction ``f0`` (the initial pressure follows from
the equilibrium at rest, :func:`.model.initial_state`) and a constant force ``F0`` beside the
logged load (a load cell's bias, the roll's weight). A nuisance held at a guess biases the
plant parameters far beyond their intervals, so they are fitted with them. With ``load_prior``
[N] a log that has a load column gets the prior ``F0 ~ N(0, load_prior^2)`` as one residual more.

Every unknown is fitted as ``theta = value / scale`` (scale: its start's magnitude, or its
kind's). The Jacobian is by forward differences of ``theta`` (step :data:`STEP`), structured:
a log's nuisance moves only that log's rows, so it costs one simulation of that log; ``x0``
shifts the position exactly (the plant does not depend on where the piston is when no stiffness
``k_load`` is coupled), so its column is known without a simulation. The simulations of one
Jacobian run in parallel (:class:`.model.Runner`).
"""
from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import numpy as np

from orchestrator.identify.model import initial_state

logger = logging.getLogger(__name__)
#: forward-difference step in the scaled unknowns
STEP = 1e-5
#: what a refused simulation's residuals are (in noise units): far worse than any real fit
REFUSED = 1e3
#: typical magnitudes of the nuisance kinds, their scales
NUISANCE_SCALE = {"x0": 1e-6, "f0": 1e3, "F0": 1e3}


@dataclass(frozen=True)
class Unknown:
    """One unknown: a plant parameter (``log`` None) or a log's nuisance (``kind`` x0, f0 or
    F0 of the log with that index)."""

    name: str
    start: float
    lower: float
    upper: float
    scale: float
    kind: str = "plant"
    log: int | None = None


class Problem:
    """Residuals and Jacobian of ``logs`` against the plant with ``params`` and ``unknowns``.

    Parameters
    ----------
    runner : :class:`.model.Runner`
        Runs the simulations (on the logs it was made with, in this order).
    logs : list of :class:`.logs.Log`
    params : dict
        Every plant parameter's value; the unknowns' are replaced by the fit's.
    unknowns : list of :class:`Unknown`
    sigma_x, sigma_p : float
        Noise of one position [m] and pressure [Pa] sample.
    load_prior : float, optional
        Standard deviation [N] of each loaded log's ``F0`` prior (module docstring).
    """

    def __init__(self, runner, logs, params, unknowns, sigma_x, sigma_p, load_prior=None):
        self.runner, self.logs, self.params = runner, list(logs), dict(params)
        self.unknowns = list(unknowns)
        self.sigma_x, self.sigma_p = float(sigma_x), float(sigma_p)
        self.load_prior = load_prior
        self.scale = np.array([u.scale for u in self.unknowns])
        sizes = [2 * len(log) for log in self.logs]
        self.offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(int)
        self.priors = [j for j, u in enumerate(self.unknowns) if u.kind == "F0"
                       and load_prior and self.logs[u.log].has_load]
        self.size = int(self.offsets[-1]) + len(self.priors)
        self.evaluations = 0                     # simulations of a whole log
        self._begin = time.perf_counter()
        self._sims = (None, None)
        self._jac = (None, None, False)
        self.skip: set = set()                   # (unknown, log) blocks left out (sparsity)

    # ---- the vector of unknowns --------------------------------------------------------------
    @property
    def names(self) -> list[str]:
        return [u.name for u in self.unknowns]

    def theta0(self) -> np.ndarray:
        return np.array([u.start for u in self.unknowns]) / self.scale

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return (np.array([u.lower for u in self.unknowns]) / self.scale,
                np.array([u.upper for u in self.unknowns]) / self.scale)

    def values(self, theta) -> np.ndarray:
        return np.asarray(theta, dtype=float) * self.scale

    def state(self, theta):
        """``(plant params, [(state0, F0) per log])`` at ``theta``."""
        params = dict(self.params)
        nuisance = [{"x0": float(log.x[0]), "f0": 0.0, "F0": 0.0} for log in self.logs]
        for u, value in zip(self.unknowns, self.values(theta)):
            if u.log is None:
                params[u.name] = float(value)
            else:
                nuisance[u.log][u.kind] = float(value)
        return params, [(initial_state(n["f0"], float(log.load[0]) + n["F0"], params, n["x0"]),
                         n["F0"]) for n, log in zip(nuisance, self.logs)]

    # ---- residuals ---------------------------------------------------------------------------
    def simulations(self, theta) -> list:
        """``[(x, p) or None per log]`` at ``theta`` (cached for the Jacobian at that point)."""
        theta = np.asarray(theta, dtype=float)
        if self._sims[0] is not None and np.array_equal(self._sims[0], theta):
            return self._sims[1]
        params, starts = self.state(theta)
        done = self.runner.map([(i, None, params, s0, f0) for i, (s0, f0) in enumerate(starts)])
        self.evaluations += len(done)
        sims = [(x, p) if x is not None else None for _, _, x, p in done]
        self._sims = (theta.copy(), sims)
        return sims

    def _log_residuals(self, i, sim) -> np.ndarray:
        log = self.logs[i]
        if sim is None:
            return np.full(2 * len(log), REFUSED)
        x, p = sim
        return np.concatenate([(log.x - x) / self.sigma_x, (log.p - p) / self.sigma_p])

    def residuals(self, theta) -> np.ndarray:
        sims = self.simulations(theta)
        parts = [self._log_residuals(i, s) for i, s in enumerate(sims)]
        values = self.values(theta)
        parts.append(np.array([values[j] / self.load_prior for j in self.priors]))
        r = np.concatenate(parts)
        logger.info("residuals: chi^2 per residual %.6g after %d simulations (%.1f s)",
                 float(r @ r) / len(r), self.evaluations, time.perf_counter() - self._begin)
        return r

    def refused(self, theta) -> list[str]:
        """The logs whose simulation the plant refused at ``theta``."""
        return [log.name for log, s in zip(self.logs, self.simulations(theta)) if s is None]

    # ---- Jacobian ----------------------------------------------------------------------------
    def jacobian(self, theta, full: bool = False) -> np.ndarray:
        """``d residuals / d theta`` by structured forward differences (module docstring);
        the blocks of :attr:`skip` left zero unless ``full``."""
        theta = np.asarray(theta, dtype=float)
        if self._jac[0] is not None and np.array_equal(self._jac[0], theta) and \
                (not full or self._jac[2]):
            return self._jac[1]
        base = self.simulations(theta)
        lower, upper = self.bounds()
        J = np.zeros((self.size, len(theta)))
        tasks, steps = [], {}
        for j, u in enumerate(self.unknowns):
            h = STEP * max(1.0, abs(theta[j]))
            if theta[j] + h > upper[j]:
                h = -h
            steps[j] = h
            if u.kind == "x0":
                rows = slice(self.offsets[u.log], self.offsets[u.log] + len(self.logs[u.log]))
                J[rows, j] = -u.scale / self.sigma_x
                continue
            moved = theta.copy()
            moved[j] += h
            params, starts = self.state(moved)
            for i in (range(len(self.logs)) if u.log is None else (u.log,)):
                if full or (j, i) not in self.skip:
                    tasks.append((i, j, params, *starts[i]))
        done = self.runner.map(tasks)
        self.evaluations += len(done)
        for i, j, x, p in done:
            rows = slice(self.offsets[i], self.offsets[i + 1])
            if x is None or base[i] is None:
                continue                      # a refused step: no slope from it
            J[rows, j] = (self._log_residuals(i, (x, p)) - self._log_residuals(i, base[i])) \
                / steps[j]
        for k, j in enumerate(self.priors):
            J[self.offsets[-1] + k, j] = self.scale[j] / self.load_prior
        self._jac = (theta.copy(), J, full or not self.skip)
        return J

    def sparsify(self, J: np.ndarray, fraction: float = 1e-6) -> None:
        """Leave out of later Jacobians each (plant parameter, log) block that holds less than
        ``fraction`` of that parameter's information in ``J`` (e.g. the left break point in a
        log that never drives left): the steps stay Gauss-Newton steps on nearly the same
        matrix, the residuals stay exact, and the final statistics use the full Jacobian."""
        self.skip = set()
        for j, u in enumerate(self.unknowns):
            if u.log is not None:
                continue
            total = float(J[:, j] @ J[:, j])
            for i in range(len(self.logs)):
                block = J[self.offsets[i]:self.offsets[i + 1], j]
                if total > 0 and float(block @ block) < fraction * total:
                    self.skip.add((j, i))

    def subset(self, keep: list[int]) -> "Problem":
        """The same problem with only the unknowns ``keep`` (the others held at their start);
        the simulations and the Jacobian at the start carry over."""
        held = {**self.params}
        for j, u in enumerate(self.unknowns):
            if j not in keep and u.log is None:
                held[u.name] = u.start
        out = Problem(self.runner, self.logs, held, [self.unknowns[j] for j in keep],
                      self.sigma_x, self.sigma_p, self.load_prior)
        theta0 = self.theta0()
        if self._sims[0] is not None and np.array_equal(self._sims[0], theta0):
            out._sims = (out.theta0(), self._sims[1])
        if self._jac[0] is not None and np.array_equal(self._jac[0], theta0):
            rows = list(range(self.offsets[-1])) + [self.offsets[-1] + self.priors.index(j)
                                                    for j in keep if j in self.priors]
            out._jac = (out.theta0(), self._jac[1][np.ix_(rows, keep)], self._jac[2])
        out.evaluations = self.evaluations
        return out

