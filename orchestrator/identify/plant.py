"""The plant fit of ``agc-cosim identify plant``: logs and names in, a checked fit out.

:func:`identify` puts the pieces together: the unknowns (:func:`unknowns`: the plant
parameters asked for with their bounds, each log's nuisances), an excitation check at the start
(:func:`excitation`: a parameter the logs do not excite is said and left out of the fit, with
the experiment that would excite it), the fit (:mod:`.fit`) and the prediction of held-out logs
(:func:`predict`).

The excitation check is the Fisher information of the logs at the start values: a parameter
whose Cramer-Rao bound alone (every other unknown known) is wider than ``excite_limit`` of its
value is not excited by these logs; one whose bound is narrow alone but wide jointly is
excited but entangled with others, which the fit's verdicts then name.
"""
from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

import numpy as np

from orchestrator.identify import fit as fitting
from orchestrator.identify.model import Runner
from orchestrator.identify.problem import NUISANCE_SCALE, Problem, Unknown
from orchestrator.master.fmi import CosimError, close_matches

logger = logging.getLogger(__name__)
#: a parameter whose bound alone is wider than this (either side, 95 %) is not excited
EXCITE_LIMIT = 0.10
#: default bounds: this factor either side of the start (sign and domain kept)
BOUND_FACTOR = 4.0
#: the geometry and presliding values are known or fixed by default; these may be fitted
FITTABLE = ("V_t", "A_c", "m_c", "C_t", "beta_e", "K_m", "D_p", "sigma0", "sigma1", "sigma2",
            "F_c", "F_s", "v_s", "stribeck_exponent", "m_r", "m_l", "b_r", "b_l")
NUISANCES = ("x0", "f0", "F0")


@dataclass
class PlantFit:
    """The outcome of :func:`identify`."""

    result: fitting.FitResult
    params: dict                       # every plant parameter: fitted where identified
    start: dict                        # every plant parameter at the start
    logs: list
    simulations: list                  # [(x, p)] per log at the solution
    dropped: dict = field(default_factory=dict)    # {name: why} left out before the fit
    warnings: list = field(default_factory=list)
    physics_origin: str = ""
    sigma_x: float = math.nan
    sigma_p: float = math.nan


def parse_fit(items, start: dict) -> dict[str, tuple[float, float]]:
    """``["F_c", "b_l=-1:0", "m_c=x0.5:x2"]`` -> ``{name: (lower, upper)}``; bounds absolute
    or as factors of the start (``x``); default :func:`default_bounds`."""
    out = {}
    for item in items:
        for part in filter(None, (p.strip() for p in str(item).split(","))):
            name, eq, text = part.partition("=")
            name = name.strip()
            if name not in FITTABLE:
                raise CosimError(f"--fit {part!r}: {name!r} is not a plant parameter a fit can "
                                 f"determine{close_matches(name, FITTABLE)}; known: "
                                 f"{', '.join(FITTABLE)}")
            if not eq:
                out[name] = default_bounds(name, start[name])
                continue
            low, colon, high = text.partition(":")
            try:
                bounds = [start[name] * float(b[1:]) if b.strip().startswith("x") else float(b)
                          for b in (low.strip(), high.strip())]
            except ValueError:
                raise CosimError(f"--fit {part!r}: expected NAME=LOW:HIGH (numbers, or xF for "
                                 "a factor F of the start)") from None
            if not colon or not bounds[0] < bounds[1]:
                raise CosimError(f"--fit {part!r}: LOW must be below HIGH")
            if not bounds[0] <= start[name] <= bounds[1]:
                raise CosimError(f"--fit {part!r}: the start value {start[name]:g} lies outside "
                                 "the bounds")
            out[name] = (bounds[0], bounds[1])
    return out


def default_bounds(name: str, start: float) -> tuple[float, float]:
    """``BOUND_FACTOR`` either side of ``start``, within the parameter's domain."""
    from fmu_plant import physics

    domain = {s.name: s.domain for s in physics.PARAMETERS}[name]
    magnitude = abs(start) or 1.0
    if domain == "nonpositive":
        return (-BOUND_FACTOR * magnitude, 0.0)
    if domain == "nonnegative" and start >= 0:
        return (0.0, BOUND_FACTOR * magnitude)
    if start > 0:
        return (start / BOUND_FACTOR, start * BOUND_FACTOR)
    return (start - BOUND_FACTOR * magnitude, start + BOUND_FACTOR * magnitude)


def unknowns(fitted: dict, start: dict, logs, nuisances=NUISANCES) -> list[Unknown]:
    """The plant parameters ``fitted`` ({name: bounds}) and each log's ``nuisances``."""
    out = [Unknown(n, start[n], lo, hi, abs(start[n]) or max(abs(lo), abs(hi)) / BOUND_FACTOR)
           for n, (lo, hi) in fitted.items()]
    for i, log in enumerate(logs):
        head = slice(0, min(len(log), 20))
        guesses = {"x0": float(np.mean(log.x[head])), "F0": 0.0,
                   "f0": start["A_c"] * float(np.mean(log.p[head])) - float(log.load[0])}
        f_max = 2.0 * start["F_s"]
        guesses["f0"] = min(max(guesses["f0"], -start["F_s"]), start["F_s"])
        span = {"x0": 1e-3, "f0": f_max, "F0": 1e5 + float(np.max(np.abs(log.load)))}
        for kind in nuisances:
            g = guesses[kind]
            low, high = (-span[kind], span[kind]) if kind == "f0" else \
                (g - span[kind], g + span[kind])
            out.append(Unknown(f"{log.name}.{kind}", g, low, high, NUISANCE_SCALE[kind], kind, i))
    return out


def excitation(problem: Problem, limit: float = EXCITE_LIMIT) -> dict[str, str]:
    """``{plant parameter: why it is not excited}`` from the Fisher information at the start
    (module docstring)."""
    J = problem.jacobian(problem.theta0())
    out = {}
    for j, u in enumerate(problem.unknowns):
        if u.log is not None:
            continue
        info = float(J[:, j] @ J[:, j])
        bound = fitting.Z95 * u.scale / math.sqrt(info) if info > 0 else math.inf
        if not bound <= limit * max(abs(u.start), 1e-300):
            alone = "no information" if not math.isfinite(bound) else \
                f"alone it would be known to +-{100 * bound / abs(u.start):.3g} % (95 %)"
            out[u.name] = f"these logs do not excite it ({alone})"
    return out


def staged_start(physics, logs, fit_names: dict, start: dict, sigma_x: float, sigma_p: float,
                 jobs: int = 1, nuisances=NUISANCES) -> dict:
    """Better start values: each designed experiment's parameters fitted to its own logs
    alone, one experiment after the other (in :data:`.experiments.DESIGNED`'s order: dead
    zone, leakage, friction, oil column), each with the values found before it.

    From +-30 % off, the joint fit of every parameter to every log can end in a local minimum
    where the errors of one experiment's parameters are compensated by another's (the plant of
    ``tests/test_identify_plant.py`` without the stages: residuals far above the noise). The
    stages' values are biased (each stage holds the others at their start, and the position,
    0.06 um of noise, turns any held error into a pull on the fitted ones), but close enough
    for the joint fit that follows. Logs of no designed experiment take no part."""
    from orchestrator.identify.experiments import DESIGNED, preset

    params = dict(start)
    for experiment in DESIGNED:
        group = [log for log in logs if log.experiment == experiment]
        names = [n for n in preset([experiment]) if n in fit_names]
        if not group or not names:
            continue
        stage = identify(physics, group, {n: fit_names[n] for n in names}, params, sigma_x,
                         sigma_p, jobs=jobs, max_evaluations=15, nuisances=nuisances,
                         check_excitation=False, stages=False)
        r = stage.result
        params.update({n: float(r.value[r.index(n)]) for n in names})
    return params


def identify(physics, logs, fit_names: dict, start: dict, sigma_x: float, sigma_p: float,
             load_prior: float | None = None, jobs: int = 1, max_evaluations: int = 60,
             nuisances=NUISANCES, check_excitation: bool = True,
             stages: bool = True) -> PlantFit:
    """Fit the plant parameters ``fit_names`` ({name: (lower, upper)}) to ``logs``.

    ``physics`` is a :class:`.model.Physics`; ``start`` every plant parameter's value (the
    fitted ones' start); with ``stages``, the joint fit starts from :func:`staged_start`.
    """
    import time

    from orchestrator.identify.experiments import excited_by

    if not logs:
        raise CosimError("identify needs at least one log (--data)")
    names = [log.name for log in logs]
    if len(set(names)) != len(names):
        raise CosimError(f"two logs are called the same: {', '.join(names)} (rename a file)")
    begin = time.perf_counter()
    initial = start
    if stages and len(logs) > 1:
        initial = staged_start(physics, logs, fit_names, start, sigma_x, sigma_p, jobs,
                               nuisances)
        logger.info("staged start: %s", {n: initial[n] for n in fit_names})
    with Runner(physics.module, logs, jobs) as runner:
        problem = Problem(runner, logs, initial, unknowns(fit_names, initial, logs, nuisances),
                          sigma_x, sigma_p, load_prior)
        dropped = {}
        if check_excitation:
            dropped = excitation(problem)
            hints = excited_by()
            for name in dropped:
                if hints.get(name):
                    dropped[name] += f"; the experiment {' or '.join(hints[name])} excites it"
            keep = [j for j, u in enumerate(problem.unknowns) if u.name not in dropped]
            if len(keep) < len(problem.unknowns):
                problem = problem.subset(keep)
        if not any(u.log is None for u in problem.unknowns) and fit_names:
            raise CosimError("none of the parameters asked for is excited by these logs: "
                             + "; ".join(f"{n}: {w}" for n, w in dropped.items()))
        result = fitting.run(problem, max_evaluations)
        result.start = np.array([start.get(n, u.start) if u.log is None else u.start
                                 for n, u in zip(problem.names, problem.unknowns)])
        result.seconds = time.perf_counter() - begin
        theta = result.value / problem.scale
        refused = problem.refused(theta)
        sims = problem.simulations(theta)
    if refused:
        raise CosimError(f"the plant refuses to simulate {', '.join(refused)} with the fitted "
                         "values: check the logs' columns and units")
    params = dict(start)
    params.update(result.identified())
    warnings = [f"{n} is not fitted: {why}; it keeps its start value" for n, why in
                dropped.items()] + result.warnings
    return PlantFit(result, params, dict(start), list(logs), sims, dropped, warnings,
                    physics.origin, sigma_x, sigma_p)


def predict(physics, fitted: PlantFit, logs, jobs: int = 1) -> list[dict]:
    """Each held-out log simulated with the fitted plant, its initial position and friction
    fitted (nothing else): ``[{"log", "x_rms", "p_rms", "x", "p"}]``."""
    out = []
    with Runner(physics.module, logs, jobs) as runner:
        problem = Problem(runner, logs, fitted.params, unknowns({}, fitted.params, logs,
                                                                ("x0", "f0")),
                          fitted.sigma_x, fitted.sigma_p)
        result = fitting.run(problem, 20)
        sims = problem.simulations(result.value / problem.scale)
    for log, sim in zip(logs, sims):
        if sim is None:
            raise CosimError(f"the fitted plant refuses to simulate the held-out log {log.name}")
        out.append({"log": log, "x_rms": float(np.sqrt(np.mean((log.x - sim[0]) ** 2))),
                    "p_rms": float(np.sqrt(np.mean((log.p - sim[1]) ** 2))), "x": sim[0],
                    "p": sim[1]})
    return out
