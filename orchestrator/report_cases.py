"""The cases of the control-performance report (``agc-cosim report``): what is run, how each
run is measured against issue 7's targets, and the runs themselves (in worker processes).

The measures are :mod:`orchestrator.metrics`' (one definition for ``run``, ``report`` and
``sweep``); the Markdown, the figures and the account are :mod:`orchestrator.report`'s.
"""
from __future__ import annotations

import math
import re
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from itertools import product
from multiprocessing import get_context
from pathlib import Path

import numpy as np

from orchestrator import build as builder, metrics
from orchestrator.cli import gain_set
from orchestrator.fmi import CosimError

TOL = metrics.TOLERANCE            # |e| < 1 um: settled
SETTLE_BY = {"step-up": 2.0, "step-down": 2.2}   # nominal targets (paper Section 4)
PEAK_MAX = 0.02e-3                 # nominal peak |e|, m
MODEL_SETTLE_BY = 2.5              # model-error target, s
LOAD_PEAK, LOAD_RECOVERY = 50e-6, 0.5
CHATTER_MAX = 5e-3                 # V RMS of v minus its 20 ms moving average
# the measures themselves are orchestrator.metrics': one definition for run, report and sweep
chatter_rms, limit_cycle = metrics.chatter_rms, metrics.limit_cycle
CHATTER_WINDOW, CHATTER_SPAN = metrics.CHATTER_WINDOW, metrics.CHATTER_SPAN
LC_WINDOW, LC_V_PP, LC_CHANGES = metrics.LC_WINDOW, metrics.LC_V_PP, metrics.LC_CHANGES
LC_MIN_SAMPLES, LC_PERIODIC = metrics.LC_MIN_SAMPLES, metrics.LC_PERIODIC
#: the paper's Section 4 (an experimental rig): peak |e| up/down [m]; settled (|e| < 1 um)
#: from [s] or the steady deviation (time [s], |e| [m])
PAPER = {"adaptive": dict(peak=(0.02e-3, 0.01e-3), settle=(2.0, 2.2)),
         "backstepping": dict(peak=(0.14e-3, 0.17e-3), steady=(2.5, 0.08e-3)),
         "pid": dict(peak=(0.18e-3, 0.27e-3), steady=(3.0, 0.1e-3))}
#: model-error groups: plant parameters scaled together, and their two extremes
GROUPS = {"friction": (("sigma0", "sigma1", "sigma2", "F_c", "F_s"), (1.3, 0.7)),
          "break points": (("b_r", "b_l"), (1.3, 0.7)),
          "slopes": (("m_r", "m_l"), (0.8, 1.2)),
          "beta_e": (("beta_e",), (1.2, 0.8))}
RECORD = ("plant.x", "controller.x_d", "controller.v")
EXTRA = {"adaptive": ("controller.beta_hat", "controller.z_hat")}


@dataclass(frozen=True)
class Config:
    controller: str
    gains: str
    coupling: str = "gauss-seidel"
    sample_delay: float | None = None   # adaptive only; None: 1 in Jacobi (as cli.loop_system)

    @property
    def delay(self) -> float | None:
        if self.controller != "adaptive" or self.coupling != "jacobi":
            return None
        return 1.0 if self.sample_delay is None else self.sample_delay

    @property
    def label(self) -> str:
        same = self.gains != "default" and gain_set(self.controller, self.gains) == gain_set(
            self.controller, "default")
        text = f"{self.controller} / {self.gains}" + (" (= default)" if same else "")
        if self.coupling == "jacobi":
            text += " / jacobi" + ("" if self.delay is None else f", sample_delay {self.delay:g}")
        return text


@dataclass(frozen=True)
class Case:
    scenario: str
    factors: tuple = ()            # ((group, factor), ...)

    @property
    def label(self) -> str:
        return ", ".join(f"{g} x{f:g}" for g, f in self.factors) or "nominal"

    def plant(self, nominal: dict) -> dict:
        return {name: nominal[f"plant.{name}"] * f for g, f in self.factors
                for name in GROUPS[g][0]}


def slug(*labels) -> str:
    """A file name from row labels (the CSV of a run is ``slug(config, case, scenario)``)."""
    return "--".join(re.sub(r"[^A-Za-z0-9.]+", "-", label).strip("-") for label in labels)


def model_errors(quick: bool) -> list[tuple]:
    """Each group alone at both extremes, then the 16 corners of the four groups."""
    single = [((g, f),) for g, (_, ext) in GROUPS.items() for f in ext]
    corners = [tuple(zip(GROUPS, fs)) for fs in product(*(ext for _, ext in GROUPS.values()))]
    return [single[1], corners[-1]] if quick else single + corners


def plan(quick: bool, has_delay: bool) -> list[tuple[Config, Case]]:
    nominal = [Case("step-up"), Case("step-down")]
    errors = [Case(s, f) for f in model_errors(quick) for s in ("step-up", "step-down")]
    if quick:
        return ([(Config(c, "default"), k) for c in builder.CONTROLLERS for k in nominal[:1]]
                + [(Config("adaptive", "default"), k) for k in nominal[1:] + errors[:1]
                   + [Case("load-step")]]
                + ([(Config("adaptive", "default", "jacobi"), nominal[0])] if has_delay else []))
    configs = [Config("adaptive", g) for g in ("default", "paper_structure", "paper")] + [
        Config("backstepping", g) for g in ("default", "paper")] + [
        Config("pid", g) for g in ("default", "paper")]
    runs = [(c, k) for c in configs for k in nominal + [Case("load-step")] + errors]
    jacobi = [Config(c, "default", "jacobi") for c in builder.CONTROLLERS]
    if has_delay:  # and the evidence that the delay must be compensated
        runs += [(c, k) for c in jacobi for k in nominal + [Case("load-step")]
                 + (errors if c.controller == "adaptive" else [])]
        runs.append((Config("adaptive", "default", "jacobi", 0.0), nominal[0]))
    return runs


# ---- measures -----------------------------------------------------------------------------
def run_metrics(t, x, x_d, v, t_load=None) -> dict:
    """:func:`metrics.closed_loop` plus |e| at 2.2 and 2.5 s and chattering after the load."""
    t, x, x_d, v = (np.asarray(a, float) for a in (t, x, x_d, v))
    m = metrics.closed_loop(t, x, x_d, v, t_load)
    e = x - x_d
    m["abs_e_at_2.2s_m"], m["abs_e_at_2.5s_m"] = metrics.abs_at(t, e, 2.2), metrics.abs_at(t, e, 2.5)
    if t_load is not None:
        m["load_chatter_rms_V"] = chatter_rms(t, v, t_load + LOAD_RECOVERY)
    return m


def passes(kind: str, scenario: str, m: dict) -> bool:
    """Issue 7's target for a run of ``kind`` (nominal, model error, load)."""
    if kind == "load":
        return (m["load_peak_abs_e_m"] < LOAD_PEAK and m["load_recovery_s"] <= LOAD_RECOVERY
                and not m["limit_cycle"])
    if kind == "model error":
        return m["settle_time_s"] <= MODEL_SETTLE_BY and not m["limit_cycle"]
    return (m["peak_abs_e_m"] <= PEAK_MAX and m["settle_time_s"] <= SETTLE_BY[scenario]
            and m["chatter_rms_V"] < CHATTER_MAX and not m["limit_cycle"])


# ---- running ------------------------------------------------------------------------------
def execute(config: Config, case: Case, fmu_dir: Path, nominal: dict, csv_dir=None) -> dict:
    """One run: ``{"metrics", "data", "names"}`` (recorded columns) or ``{"error"}``."""
    from orchestrator import cli, scenario as scenarios

    scenario = scenarios.load(case.scenario)
    sets = {"plant": case.plant(nominal),
            "controller": {} if config.delay is None else {"sample_delay": config.delay}}
    try:
        system = cli.loop_system(fmu_dir, config.controller, sets, config.gains, config.coupling)
        result = scenario.run(system, coupling=config.coupling, progress=False,
                              record=RECORD + EXTRA.get(config.controller, ()))
    except CosimError as error:
        return {"error": str(error).splitlines()[0]}
    except Exception as error:  # noqa: BLE001 - one broken run must not end the whole report
        return {"error": f"{type(error).__name__}: {error}".splitlines()[0]}
    if csv_dir is not None:
        result.write_csv(Path(csv_dir) / f"{slug(config.label, case.label, case.scenario)}.csv")
    loads = scenario.event_times("plant.F_load")
    m = run_metrics(result.time, result["plant.x"], result["controller.x_d"],
                    result["controller.v"], loads[0] if loads else None)
    return {"metrics": m, "names": result.names, "data": result.data}


def run_all(runs, fmu_dir: Path, csv_dir=None, jobs: int = 1) -> dict:
    """``{(config, case): outcome}``; runs with equal start values are run once."""
    from orchestrator.sampling import nominal_values

    nominal = nominal_values(fmu_dir / f"{builder.PLANT}.fmu",
                             fmu_dir / f"{builder.CONTROLLERS['adaptive']}.fmu")
    key = {(c, k): (c.controller, tuple(sorted(gain_set(c.controller, c.gains).items())),
                    c.coupling, c.delay, k) for c, k in runs}
    unique = list(dict.fromkeys(key[r] for r in runs))
    first = {u: next(r for r in runs if key[r] == u) for u in unique}
    work = [(*first[u], fmu_dir, nominal, csv_dir) for u in unique]
    done, start = {}, time.perf_counter()

    def note(i, u, out):
        c, k = first[u]
        m = out.get("metrics")
        what = (f"peak {fmt_um(m['peak_abs_e_m'])} um, settled {fmt_s(m['settle_time_s'])}"
                if m else f"failed: {out['error']}")
        print(f"[{i + 1}/{len(unique)} {time.perf_counter() - start:5.1f} s] {c.label}, "
              f"{k.scenario}, {k.label}: {what}", file=sys.stderr, flush=True)
        done[u] = out

    if jobs > 1:  # processes: every FMU in one process shares one interpreter lock
        with ProcessPoolExecutor(jobs, mp_context=get_context("fork")) as pool:
            for i, (u, out) in enumerate(zip(unique, pool.map(execute, *zip(*work)))):
                note(i, u, out)
    else:
        for i, (u, args) in enumerate(zip(unique, work)):
            note(i, u, execute(*args))
    return {r: done[key[r]] for r in runs}


# ---- formatting ---------------------------------------------------------------------------
def _three_digits(x: float) -> str:
    """3 significant digits; whole numbers from 1000 on (also what ``.3g`` rounds up to 1000)."""
    text = f"{x:.3g}"
    return f"{x:.0f}" if abs(x) >= 999.5 or ("e+" in text) else text


def fmt_um(value: float | None) -> str:
    """Metres as micrometres: 3 significant digits, whole numbers from 1000 um."""
    if value is None or math.isnan(value):
        return "n/a"
    if math.isinf(value):
        return "never"
    return _three_digits(value * 1e6)


def fmt_s(value: float | None) -> str:
    if value is None or math.isnan(value):
        return "n/a"
    return "never" if math.isinf(value) else f"{value:.3f}"


def fmt_mv(value: float | None) -> str:
    """Volts as millivolts, 3 significant digits, whole numbers from 1000 mV."""
    if value is None or math.isnan(value):
        return "n/a"
    if math.isinf(value):
        return "never"
    return _three_digits(value * 1e3)


def yes(flag: bool) -> str:
    return "yes" if flag else "no"
