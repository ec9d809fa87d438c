"""The cases of the control-performance report (``agc-cosim report``): what is run, how each
run is measured against the control targets (the paper's comparison's for its own), and the runs
themselves (in worker processes).

The measures are :mod:`orchestrator.experiment.metrics`' (one definition for ``run``, ``report`` and
``sweep``); the Markdown, the figures and the account are :mod:`orchestrator.studies.report`'s.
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

from orchestrator import build as builder
from orchestrator.experiment import metrics
from orchestrator.experiment.loop import gain_set
from orchestrator.master.fmi import CosimError

TOL = metrics.TOLERANCE            # |e| < 1 um: settled
SETTLE_BY = {"step-up": 2.0, "step-down": 2.2}   # the paper's settle times (Section 4)
#: the control targets (every master, ideal and realistic sensors, 1 ms)
PEAK_MAX = 2e-6                    # step peak |e|, m
SETTLED_FROM = 1.0                 # |e| < 1 um from, s
DRIVE_STD_MAX = 10e-3              # V, standard deviation of v at rest (last second)
MODEL_SETTLE_BY = 2.5              # model-error target, s
LOAD_PEAK, LOAD_RECOVERY = 36e-6, 0.1
LOAD_CHATTER_AFTER = 0.5           # s after the load: chattering measured from then on
SINE_RMS_MAX = 1e-6                # RMS |e| after the first second of the 2 Hz sine
CHATTER_MAX = 5e-3                 # V RMS of v minus its 20 ms moving average (reported)
# the measures themselves are orchestrator.experiment.metrics': one definition for run, report and sweep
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
ESTIMATES = ("theta1_hat", "theta2_hat", "theta3_hat", "theta4_hat", "F_load_hat", "z_hat",
             "beta_hat", "u_delivered")
EXTRA = {"adaptive": tuple(f"controller.{n}" for n in ESTIMATES)}
#: the report's masters: (the project master's coupling, order of the components)
MASTERS = {"gauss-seidel": ("gauss-seidel", None),
           "plant-first": ("gauss-seidel", ["plant", "controller"]),
           "jacobi": ("jacobi", None)}
MASTER_NAMES = {"gauss-seidel": "Gauss-Seidel, controller first",
                "plant-first": "Gauss-Seidel, plant first",
                "jacobi": "Jacobi (libcosim, ecos)"}


@dataclass(frozen=True)
class Config:
    controller: str
    gains: str
    coupling: str = "gauss-seidel"      # a key of MASTERS
    sensors: str = "ideal"              # a set of fmu_plant.sensors.SENSOR_SETS

    @property
    def label(self) -> str:
        same = self.gains != "default" and gain_set(self.controller, self.gains) == gain_set(
            self.controller, "default")
        text = f"{self.controller} / {self.gains}" + (" (= default)" if same else "")
        if self.coupling != "gauss-seidel":
            text += f" / {self.coupling}"
        return text + (" / realistic sensors" if self.sensors != "ideal" else "")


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


def plan(quick: bool, has_delay: bool = True) -> list[tuple[Config, Case]]:
    """The control cases in every master with realistic and ideal sensors, the model errors
    (adaptive in every master with realistic sensors, the PID beside it in one), the paper's
    gain sets (ideal sensors, Gauss-Seidel) and a minute of steps for the estimates' figure."""
    nominal = [Case("step-up"), Case("step-down")]
    control = nominal + [Case("load-step"), Case("sine")]
    errors = [Case(s, f) for f in model_errors(quick) for s in ("step-up", "step-down")]
    if quick:
        return ([(Config(c, "default", sensors="realistic"), k) for c in builder.CONTROLLERS
                 for k in nominal[:1]]
                + [(Config("adaptive", "default", sensors="realistic"), Case("load-step"))]
                + [(Config("adaptive", "default", "jacobi", "realistic"), k)
                   for k in control + errors[:1]]
                + [(Config("adaptive", "default"), k) for k in nominal[:1]])
    # the minute-long runs first: the pool's workers then finish together
    runs = [(Config("adaptive", "default", "jacobi", "realistic"), Case("steps-60s")),
            (Config("adaptive", "default", "jacobi", "realistic"),
             Case("steps-60s", (("break points", 0.7),)))]
    for coupling in MASTERS:
        runs += [(Config(c, "default", coupling, "realistic"), k) for c in builder.CONTROLLERS
                 for k in control]
        runs += [(Config("adaptive", "default", coupling, "realistic"), k) for k in errors]
        runs += [(Config(c, "default", coupling), k) for c in builder.CONTROLLERS
                 for k in control if c == "adaptive" or coupling == "gauss-seidel"]
    runs += [(Config("pid", "default", "gauss-seidel", "realistic"), k) for k in errors]
    configs = [Config("adaptive", g) for g in ("full_state", "paper_structure", "paper")] + [
        Config("backstepping", "paper"), Config("pid", "paper")]
    runs += [(c, k) for c in configs for k in nominal + [Case("load-step")]]
    runs += [(Config("adaptive", "full_state", "gauss-seidel", "realistic"), k)
             for k in nominal + [Case("load-step")]]
    runs += [(Config("adaptive", "full_state", "jacobi"), nominal[0])]
    return runs


# ---- measures -----------------------------------------------------------------------------
def run_metrics(t, x, x_d, v, t_load=None) -> dict:
    """:func:`metrics.closed_loop` plus |e| at 2.2 and 2.5 s, the drive's standard deviation
    over the last second at rest, the RMS of e after the first second, chattering after the
    load (the limit cycle is :func:`metrics.oscillates`, judged with the reference at rest)."""
    t, x, x_d, v = (np.asarray(a, float) for a in (t, x, x_d, v))
    m = metrics.closed_loop(t, x, x_d, v, t_load)
    e = x - x_d
    m["abs_e_at_2.2s_m"], m["abs_e_at_2.5s_m"] = metrics.abs_at(t, e, 2.2), metrics.abs_at(t, e, 2.5)
    t_rest = t_load if t_load is not None else t[-1] + 1e-9
    m["drive_std_V"] = float(np.std(v[(t >= t_rest - 1.0) & (t < t_rest)]))
    m["rms_e_after_1s_m"] = float(np.sqrt(np.mean(e[t >= 1.0] ** 2)))
    if t_load is not None:
        m["load_chatter_rms_V"] = chatter_rms(t, v, t_load + LOAD_CHATTER_AFTER)
    return m


def passes(kind: str, scenario: str, m: dict) -> bool:
    """The control target for a run of ``kind`` (nominal, model error, load, sine)."""
    if kind == "load":
        return (m["load_peak_abs_e_m"] <= LOAD_PEAK and m["load_recovery_s"] <= LOAD_RECOVERY
                and not m["limit_cycle"])
    if kind == "model error":
        return (m["settle_time_s"] <= MODEL_SETTLE_BY and not m["limit_cycle"]
                and m["drive_std_V"] <= DRIVE_STD_MAX)
    if kind == "sine":
        return m["rms_e_after_1s_m"] <= SINE_RMS_MAX
    return (m["peak_abs_e_m"] <= PEAK_MAX and m["settle_time_s"] <= SETTLED_FROM
            and m["drive_std_V"] <= DRIVE_STD_MAX and not m["limit_cycle"])


# ---- running ------------------------------------------------------------------------------
def execute(config: Config, case: Case, fmu_dir: Path, nominal: dict, csv_dir=None) -> dict:
    """One run: ``{"metrics", "data", "names"}`` (recorded columns) or ``{"error"}``."""
    from orchestrator.experiment import scenario as scenarios
    from orchestrator.experiment.loop import loop_system

    scenario = scenarios.load(case.scenario)
    sets = {"plant": case.plant(nominal)}
    coupling, order = MASTERS[config.coupling]
    try:
        system = loop_system(fmu_dir, config.controller, sets, config.gains, coupling,
                                 config.sensors)
        result = scenario.run(system, coupling=coupling, order=order, progress=False,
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
    from orchestrator.studies.sampling import nominal_values

    nominal = nominal_values(fmu_dir / f"{builder.PLANT}.fmu",
                             fmu_dir / f"{builder.CONTROLLERS['adaptive']}.fmu")
    key = {(c, k): (c.controller, tuple(sorted(gain_set(c.controller, c.gains).items())),
                    c.coupling, c.sensors, k) for c, k in runs}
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
