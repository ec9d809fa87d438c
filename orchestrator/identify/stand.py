"""The roll stand's calibration: the mill modulus from a kiss test, the compaction law from
measured points (Meyer et al. 2017), with the stand's own functions as the model.

**Mill modulus** (a kiss test or a force ramp without strip: the rolls pressed together while
the piston extends; the gaugemeter relation of :mod:`fmu_plant.stand` with a closed gap,
``h = S + F / M = 0``, ``S = gap_offset - x``)::

    F(x) = M max(0, x - gap_offset)

fitted to ``(x, F)`` points: ``M`` [N/m] and ``gap_offset`` [m], the zero point of the gap
calibration. Real kiss curves bend at low force (bearing clearance, roll flattening); points
below ``min_force`` are left out.

**Compaction** from ``(line load q [N/m], exit porosity eps)`` points and, if measured, the exit
thickness ``h`` and the thickness in the gap ``h_gap`` (the gaugemeter's): each point is the
stand's :func:`fmu_plant.stand.porosity` and :func:`fmu_plant.stand.exit_state` at the force
``q width`` on the nominal coating, so the unknowns are the stand's parameters ``eps_min``,
``gamma_c`` and, when asked, ``eps_0`` and ``springback``. Springback and ``eps_min`` both lift
the porosity after the gap: only thickness in the gap beside the exit's separates them (the fit
says so when it cannot).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from orchestrator.identify.fit import Z95, correlation, covariance, verdicts, FitResult
from orchestrator.master.fmi import CosimError

COMPACTION = ("eps_0", "eps_min", "gamma_c", "springback")


@dataclass
class StandFit:
    """A calibration fit: the :class:`~.fit.FitResult` and the points it was fitted to."""

    result: FitResult
    points: dict            # {column: array}
    model: dict             # {column: array} at the solution
    params: dict            # every stand parameter: fitted where identified
    what: str               # "kiss" or "compaction"


def _result(names, start, theta, r, J, scale, message, iterations) -> FitResult:
    n, m = len(r), len(theta)
    chi2 = float(r @ r)
    scale2 = max(1.0, chi2 / max(n - m, 1))
    cov, singular = covariance(J, scale2)
    cov = cov * np.outer(scale, scale)
    result = FitResult(names=list(names), kinds=["plant"] * m, start=np.asarray(start),
                       value=theta * scale, std=np.sqrt(np.diag(cov)),
                       correlation=correlation(cov), chi2=chi2, n_residuals=n, scale2=scale2,
                       evaluations=iterations, iterations=iterations, seconds=0.0,
                       message=message, at_bound=[], singular=[names[j] for j in singular])
    result.verdict, result.warnings = verdicts(result)
    return result


def _solve(residual, start, lower, upper, names):
    from scipy.optimize import least_squares

    scale = np.array([abs(s) or 1.0 for s in start])
    solution = least_squares(lambda th: residual(th * scale), np.asarray(start) / scale,
                             bounds=(np.asarray(lower) / scale, np.asarray(upper) / scale),
                             method="trf", x_scale="jac", xtol=1e-12, ftol=1e-12, gtol=1e-12)
    result = _result(names, start, solution.x, solution.fun, solution.jac, scale,
                     solution.message, solution.nfev)
    result.at_bound = [names[j] for j in np.flatnonzero(solution.active_mask)]
    if result.at_bound:
        result.verdict, result.warnings = verdicts(result)
    return result


def kiss(x, F, sigma_F: float, start: dict, min_force: float = 0.0) -> StandFit:
    """``M`` and ``gap_offset`` from a kiss test's positions ``x`` [m] and forces ``F`` [N]
    (each force with the noise ``sigma_F``); points below ``min_force`` left out."""
    x, F = np.asarray(x, dtype=float), np.asarray(F, dtype=float)
    use = F >= min_force if min_force > 0 else np.ones(len(F), dtype=bool)
    if use.sum() < 3 or np.ptp(F[use]) <= 0:
        raise CosimError(f"a kiss test needs at least 3 points with different forces above "
                         f"{min_force:g} N; these have {int(use.sum())}")
    if not np.corrcoef(x[use], F[use])[0, 1] > 0.5:
        raise CosimError("the force does not rise with the piston position: not a kiss test "
                         "(or the position's sign is reversed)")
    loaded = use & (F > 0.05 * F.max())
    slope, intercept = np.polyfit(x[loaded], F[loaded], 1) if loaded.sum() >= 2 else \
        (start["M"], -start["M"] * start["gap_offset"])
    guess = [max(slope, 1.0), -intercept / slope if slope > 0 else start["gap_offset"]]

    def residual(theta):
        M, offset = theta
        return (M * np.maximum(0.0, x[use] - offset) - F[use]) / sigma_F

    span = max(float(np.ptp(x)), 1e-6)
    result = _solve(residual, guess, [guess[0] / 10, guess[1] - 10 * span],
                    [guess[0] * 10, guess[1] + 10 * span], ["M", "gap_offset"])
    M, offset = result.value
    params = {**start, **result.identified()}
    return StandFit(result, {"x": x, "F": F, "used": use},
                    {"F": M * np.maximum(0.0, x - offset)}, params, "kiss")


def compaction_model(q, p: dict) -> dict:
    """``{"eps", "h", "h_gap"}`` of the stand with parameters ``p`` at the line loads ``q``, on
    its nominal coating (:mod:`fmu_plant.stand`'s functions, point by point)."""
    from fmu_plant import stand

    s_c = stand.solid_thickness(p)
    eps, h, h_gap = [], [], []
    for load in np.asarray(q, dtype=float):
        e_gap = stand.porosity(load, p["eps_0"], p["eps_min"], p["gamma_c"])
        gap = p["t_foil"] + p["sides"] * s_c / (1.0 - e_gap)
        h_exit, e_exit, _ = stand.exit_state(load * p["width"], gap, s_c, p)
        eps.append(e_exit)
        h.append(h_exit)
        h_gap.append(gap)
    return {"eps": np.array(eps), "h": np.array(h), "h_gap": np.array(h_gap)}


def compaction(q, measured: dict, noise: dict, start: dict, fit=("eps_min", "gamma_c")) \
        -> StandFit:
    """The compaction parameters ``fit`` (of :data:`COMPACTION`) from line loads ``q`` [N/m]
    and ``measured`` ({"eps": ..., "h": ..., "h_gap": ...}, any of them) with their ``noise``
    (one standard deviation each, same keys)."""
    from fmu_plant import stand

    q = np.asarray(q, dtype=float)
    unknown = [n for n in fit if n not in COMPACTION]
    if unknown:
        raise CosimError(f"--fit {', '.join(unknown)}: the compaction fit determines "
                         f"{', '.join(COMPACTION)}")
    if not measured:
        raise CosimError("the compaction fit needs porosity or thickness points")
    if len(q) < len(fit) + 2:
        raise CosimError(f"{len(q)} points for {len(fit)} parameters: too few")
    if (q < 0).any():
        raise CosimError("a line load is negative")
    fit = list(fit)
    bounds = {"eps_0": (0.05, 0.95), "eps_min": (0.0, 0.9), "gamma_c": (1e3, 1e9),
              "springback": (0.0, 0.9)}

    def params(theta):
        p = {**start, **dict(zip(fit, theta))}
        return p

    def residual(theta):
        p = params(theta)
        if not 0.0 <= p["eps_min"] < p["eps_0"] < 1.0:
            return np.full(sum(len(v) for v in measured.values()), 1e3)
        model = compaction_model(q, p)
        return np.concatenate([(np.asarray(measured[k]) - model[k]) / noise[k]
                               for k in measured])

    guess = [start[n] for n in fit]
    result = _solve(residual, guess, [bounds[n][0] for n in fit], [bounds[n][1] for n in fit],
                    fit)
    p = {**start, **result.identified()}
    problems = stand.validate_parameters({**stand.DEFAULTS, **p})
    if problems:
        result.warnings.append("the fitted values are not a valid stand: " + "; ".join(problems))
    return StandFit(result, {"q": q, **{k: np.asarray(v) for k, v in measured.items()}},
                    compaction_model(q, params(result.value)), p, "compaction")


def cramer_rao(fitted: StandFit) -> dict:
    """``{name: 95 % half-width / value}`` of the fit (the Cramer-Rao bound of these points)."""
    r = fitted.result
    return {n: float(Z95 * r.std[i] / abs(r.value[i])) if r.value[i] else math.inf
            for i, n in enumerate(r.names)}


def positions_for(forces, p: dict) -> np.ndarray:
    """The piston positions at which the stand ``p`` rolls its nominal strip with the roll
    forces ``forces`` [N] (the gaugemeter relation solved for the gap, the stand's functions)."""
    from fmu_plant import stand

    s_c = stand.solid_thickness(p)
    out = []
    for F in forces:
        h_mat, _ = stand.material_thickness(float(F), s_c, p)
        out.append(p["gap_offset"] - (h_mat - float(F) / p["M"]))
    return np.array(out)


def points_from_fmu(stand_fmu, positions, start_values: dict | None = None) -> dict:
    """``{"x", "F", "q", "eps", "h", "h_gap"}`` of the RollStand FMU at each piston position
    (one communication step at each, through the project's master): what a calibration on
    the co-simulated mill measures, before any noise."""
    from orchestrator.master.system import System

    system = System()
    system.add_component("stand", stand_fmu, start_values)
    positions = [float(x) for x in positions]
    step = 1e-3
    result = system.run(len(positions) * step, step, inputs={"stand.x": positions[0]},
                        events=[(k * step, "stand.x", x) for k, x in enumerate(positions)],
                        progress=False)
    rows = np.arange(1, len(positions) + 1)
    out = {key: np.asarray(result[f"stand.{key}"])[rows] for key in
           ("F", "q", "eps", "h", "h_gap")}
    out["x"] = np.array(positions)
    return out
