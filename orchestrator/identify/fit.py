"""Fit a :class:`~.problem.Problem`: bounded least squares, intervals, correlations, verdicts.

The minimiser is SciPy's ``least_squares`` (trust-region reflective, bounds, ``x_scale="jac"``)
with the problem's own structured Jacobian. The statistics come from that Jacobian at the
solution: the covariance ``s^2 (J^T J)^-1`` of the unknowns (the inverse Fisher information, the
Cramer-Rao bound of the experiment), with ``s^2 = max(1, chi^2 / (N - n))`` so that a model
that does not fit the data to its noise widens the intervals instead of hiding behind them; 95 %
intervals ``value +- 1.96 std``; the correlation matrix.

Each plant parameter gets a verdict (:func:`verdicts`), never a silent number:

* ``identified``: its 95 % interval is narrower than ``width_limit`` of its value (default
  +-30 %, the spread a commissioning engineer starts from);
* ``not identified``: the interval is wider, or the estimate sits on a bound, or the data
  leave a direction of the unknowns undetermined (a singular Fisher matrix); the reason names
  the parameters it cannot be separated from (``|rho| > 0.95``);
* a warning beside an identified one that is strongly correlated with another (``|rho| >
  0.95``): the data determine mainly their combination; its interval includes that.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

#: a 95 % interval is value +- Z95 std
Z95 = 1.959963984540054
#: |correlation| above which two unknowns are said not to be separated by the data
CORRELATED = 0.95
#: an interval wider than this fraction of its value (either side) is not an identification
WIDTH_LIMIT = 0.30


@dataclass
class FitResult:
    """What a fit found: values, standard deviations, correlations and verdicts by name."""

    names: list
    kinds: list
    start: np.ndarray
    value: np.ndarray
    std: np.ndarray
    correlation: np.ndarray
    chi2: float
    n_residuals: int
    scale2: float
    evaluations: int
    iterations: int
    seconds: float
    message: str
    at_bound: list
    singular: list
    residual_rms: dict = field(default_factory=dict)   # {log: (x rms [m], p rms [Pa])}
    verdict: dict = field(default_factory=dict)        # {name: (verdict, why)}
    warnings: list = field(default_factory=list)

    def index(self, name: str) -> int:
        return self.names.index(name)

    def interval(self, name: str) -> tuple[float, float]:
        i = self.index(name)
        return self.value[i] - Z95 * self.std[i], self.value[i] + Z95 * self.std[i]

    @property
    def plant(self) -> list[str]:
        return [n for n, k in zip(self.names, self.kinds) if k == "plant"]

    def identified(self) -> dict:
        """``{name: value}`` of the plant parameters the data determine."""
        return {n: float(self.value[self.index(n)]) for n in self.plant
                if self.verdict.get(n, ("",))[0] == "identified"}


def covariance(J: np.ndarray, scale2: float = 1.0) -> tuple[np.ndarray, list[int]]:
    """``(scale2 (J^T J)^-1, [columns in an undetermined direction])``, by the SVD of the
    column-normalised ``J`` (a direction with a singular value below 1e-10 of the largest is
    undetermined: its columns get an infinite variance)."""
    norms = np.linalg.norm(J, axis=0)
    norms[norms == 0] = 1.0
    U, s, Vt = np.linalg.svd(J / norms, full_matrices=False)
    small = s < 1e-10 * s.max() if s.size and s.max() > 0 else np.ones(len(s), dtype=bool)
    inv = np.where(small, 0.0, 1.0 / np.where(small, 1.0, s) ** 2)
    cov = (Vt.T * inv) @ Vt / np.outer(norms, norms) * scale2
    singular = sorted({int(j) for k in np.flatnonzero(small)
                       for j in np.flatnonzero(np.abs(Vt[k]) > 0.1)})
    for j in singular:
        cov[j, :] = cov[:, j] = 0.0
        cov[j, j] = np.inf
    return cov, singular


def correlation(cov: np.ndarray) -> np.ndarray:
    std = np.sqrt(np.diag(cov))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(std, std)
    corr[~np.isfinite(corr)] = np.nan
    np.fill_diagonal(corr, 1.0)
    return corr


def run(problem, max_evaluations: int = 60, tolerance: float = 1e-7) -> FitResult:
    """Minimise the problem's sum of squares from its start; the :class:`FitResult`.

    ``tolerance`` is ``least_squares``' ``ftol``: a relative change of the cost of 1e-7 is a
    change of chi^2 of about 0.01 on 1e5 residuals, a tenth of a standard deviation of the
    unknowns; stopping there saves the iterations that only polish the last digits. ``xtol``
    and ``gtol`` are far below it: a step small against the unknowns can still be large
    against the intervals of the best-determined ones (the slopes of the dead zone to 1e-6).
    The Jacobian's blocks that carry no information at the start are left out
    of the iterations (:meth:`.problem.Problem.sparsify`), not of the statistics."""
    from scipy.optimize import least_squares

    start = time.perf_counter()
    lower, upper = problem.bounds()
    theta0 = np.clip(problem.theta0(), lower, upper)
    problem.sparsify(problem.jacobian(theta0, full=True))
    solution = least_squares(problem.residuals, theta0, jac=problem.jacobian,
                             bounds=(lower, upper), method="trf", x_scale="jac",
                             ftol=tolerance, xtol=1e-14, gtol=1e-14,
                             max_nfev=max_evaluations)
    theta = solution.x
    r = problem.residuals(theta)
    J = problem.jacobian(theta, full=True)
    return summarise(problem, theta, r, J, time.perf_counter() - start, solution.nfev,
                     solution.message, solution.active_mask)


def summarise(problem, theta, r, J, seconds=0.0, iterations=0, message="",
              active=None) -> FitResult:
    """The statistics of ``problem`` at ``theta`` (residuals ``r``, Jacobian ``J``)."""
    n, m = len(r), len(theta)
    chi2 = float(r @ r)
    scale2 = max(1.0, chi2 / max(n - m, 1))
    cov, singular = covariance(J, scale2)
    value = problem.values(theta)
    cov = cov * np.outer(problem.scale, problem.scale)
    std = np.sqrt(np.diag(cov))
    rms = {}
    for i, (log, sim) in enumerate(zip(problem.logs, problem.simulations(theta))):
        if sim is not None:
            rms[log.name] = (float(np.sqrt(np.mean((log.x - sim[0]) ** 2))),
                             float(np.sqrt(np.mean((log.p - sim[1]) ** 2))))
    active = np.zeros(m, dtype=int) if active is None else np.asarray(active)
    result = FitResult(
        names=problem.names, kinds=[u.kind for u in problem.unknowns],
        start=np.array([u.start for u in problem.unknowns]), value=value, std=std,
        correlation=correlation(cov), chi2=chi2, n_residuals=n, scale2=scale2,
        evaluations=problem.evaluations, iterations=int(iterations), seconds=seconds,
        message=str(message), at_bound=[problem.names[j] for j in np.flatnonzero(active)],
        singular=[problem.names[j] for j in singular], residual_rms=rms)
    result.verdict, result.warnings = verdicts(result)
    result.warnings += noise_warnings(result, problem)
    return result


def partners(result: FitResult, name: str, limit: float = CORRELATED) -> list[tuple[str, float]]:
    """The unknowns whose correlation with ``name`` exceeds ``limit``, strongest first."""
    i = result.index(name)
    row = result.correlation[i]
    out = [(result.names[j], float(row[j])) for j in range(len(row))
           if j != i and np.isfinite(row[j]) and abs(row[j]) > limit]
    return sorted(out, key=lambda item: -abs(item[1]))


def verdicts(result: FitResult, width_limit: float = WIDTH_LIMIT) -> tuple[dict, list]:
    """``({plant parameter: (verdict, reason)}, [warning lines])`` (module docstring)."""
    out, warnings = {}, []
    for name in result.plant:
        i = result.index(name)
        value, std = result.value[i], result.std[i]
        half = Z95 * std
        close = partners(result, name)
        pair = ", ".join(f"{n} (rho = {rho:+.3f})" for n, rho in close[:3])
        if name in result.singular or not np.isfinite(std):
            why = "the data leave it undetermined" + (f": it cannot be separated from {pair}"
                                                      if close else "")
            if not close:
                others = [n for n in result.singular if n != name]
                if others:
                    why += f" (together with {', '.join(others)})"
            out[name] = ("not identified", why)
        elif name in result.at_bound:
            out[name] = ("not identified", f"the estimate {value:.6g} sits on its bound: the "
                                           "data push it out of the range allowed")
        elif half > width_limit * max(abs(value), 1e-300):
            why = (f"its 95 % interval is +-{100 * half / abs(value):.3g} % of the value, "
                   f"wider than +-{100 * width_limit:.0f} %") if value else \
                f"its 95 % interval is +-{half:.3g} about 0"
            if close:
                why += f"; it cannot be separated from {pair}"
            out[name] = ("not identified", why)
        else:
            out[name] = ("identified", "")
            if close:
                warnings.append(f"{name} is strongly correlated with {pair}: the data "
                                "determine mainly their combination (the interval includes "
                                "this)")
    for name, (verdict, why) in out.items():
        if verdict != "identified":
            warnings.insert(0, f"{name} is not identified by these logs: {why}; it keeps its "
                               "start value in the parameter file")
    return out, warnings


def noise_warnings(result: FitResult, problem) -> list[str]:
    """A line for each log whose residuals are far from the declared noise (a model that does
    not describe that log, or a wrong noise figure)."""
    out = []
    for name, (x_rms, p_rms) in result.residual_rms.items():
        for what, rms, sigma, unit, factor in (("position", x_rms, problem.sigma_x, "um", 1e6),
                                               ("pressure", p_rms, problem.sigma_p, "kPa", 1e-3)):
            if not 0.67 <= rms / sigma <= 1.5:
                out.append(f"log {name}: the {what} residual is {rms * factor:.3g} {unit} RMS "
                           f"against a noise of {sigma * factor:.3g} {unit}: "
                           + ("the model does not follow this log (model error, a wrong "
                              "input column or lag) or the noise is larger than declared"
                              if rms > sigma else "the noise declared is larger than the "
                              "log's"))
    if result.scale2 > 1.5:
        out.append(f"chi^2 per residual is {result.scale2:.3g}: the intervals are widened by "
                   f"sqrt({result.scale2:.3g})")
    return out
