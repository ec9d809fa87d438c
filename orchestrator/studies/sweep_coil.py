"""Campaigns of a coil through the roll stand: ``agc-cosim sweep --scenario COIL --mode MODE``.

``agc-cosim sweep --scenario coil-30 --mode monitor --samples 200 [--controller pid]
[--sensors realistic] [--vary stand.M=x0.8:x1.2 ...] [--set gauge.Ki_gm=30 ...]`` runs one coil
per parameter set of the mill, the electrode, the disturbances and the cylinder, each the run
of ``agc-cosim run --scenario COIL --mode MODE --set ...`` (:func:`orchestrator.mill.stand.run_coil`
on the worker's FMUs, their instances kept and reset between samples), and gives each row the
coil's figures of ``run`` (:func:`orchestrator.mill.stand.metrics`: thickness deviation 2 sigma,
max and mean, porosity deviation 2 sigma and max, roll-force range and largest deviation, over
the coil's steady window). The campaign's folder is the loop's (:mod:`.sweep_engine`: the
table, ``--resume``, faults, TLS); its summary gives the percentiles of every figure, the
failures by reason and the samples of the largest thickness 2 sigma, each as a ready
``agc-cosim run`` command line.

A varied value is the mill's or the strip's *true* value: it goes to the stand or the plant as
a ``--set`` does, while the pass set-up (the piston position and force for the target) and the
gauge controller's model of the mill keep the coil file's values, which is what a mill set up
for its nominal coil meets when the coil or the mill is not quite that.

The default ranges (none given by ``--vary``): the spread a mill engineer expects around the
coil's own values (:data:`STAND_FACTORS`, the reasons beside each), and the cylinder's
model-error ranges of the loop's campaign (:data:`orchestrator.studies.sampling.DEFAULT_FACTORS`:
LuGre friction and dead-zone break points x0.7..x1.3, dead-zone slopes and bulk modulus
x0.8..x1.2, static friction never below Coulomb friction). A disturbance the coil does not
have (amplitude 0) is not varied: ``--vary stand.cw_amplitude=0:0.02`` adds one. With realistic
sensors every sample sees the same noise (the FMUs' seed): the spread is the parameters'.
"""
from __future__ import annotations

import hashlib
import json
import math
import shlex
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from orchestrator.master.fmi import CosimError, close_matches
from orchestrator.mill import coil as coils, stand as mill
from orchestrator.studies import sampling, sweep, sweep_engine, sweep_report
from orchestrator.studies.sweep_cluster import Tls

KIND = "coil"
#: the mill's spread around the coil's values: stand parameter -> (low, high) factor
STAND_FACTORS = {
    # a mill modulus measured by a kiss-roll test moves with roll changes (regrinding: another
    # roll diameter and crown) and the width rolled (assumed +-20 %); the gauge controller's
    # model keeps the coil's value, so this is its model error
    "stand.M": (0.8, 1.2),
    # the compaction law of one batch: slurry, drying and roll temperature change it from coil
    # to coil (assumed +-10 % on its line-load scale and its least porosity)
    "stand.gamma_c": (0.9, 1.1),
    "stand.eps_min": (0.9, 1.1),
    # the coater's weight variation and the backup roll's eccentricity are known as an order
    # of magnitude, not a value
    "stand.cw_amplitude": (0.5, 1.5),
    "stand.ecc_amplitude": (0.5, 1.5),
}
#: the figure the worst samples are ranked by (largest first)
WORST_BY = "h_2sigma_um"
#: the figures of the histogram and of one scatter figure each
HEADLINE = ("h_2sigma_um", "eps_2sigma_pp", "F_range_pct")


@dataclass
class CoilJob:
    """What every sample shares: the coil (with the campaign's step, stop time and sensors),
    the mode, the stand's options with the fixed ``--set`` values, the coupling."""

    coil: object            # orchestrator.mill.coil.Coil
    mode: str
    options: object         # orchestrator.mill.stand.Options
    coupling: str = "gauss-seidel"


def coil_task(index: int, values: dict, job: CoilJob, folder: Path) -> dict:
    """The row of sample ``index``: the coil run with ``values`` ({"stand.M": 4.6e9, ...}) over
    the fixed values, on the FMUs in ``folder``. Never raises: a failure is the row's
    ``status = "failed"`` and ``reason``."""
    row = {"sample": index, **values, "status": "ok", "reason": ""}
    fmus = {}
    try:
        sets = {instance: dict(v) for instance, v in job.options.sets.items()}
        for qualified, value in values.items():
            instance, _, variable = qualified.partition(".")
            sets.setdefault(instance, {})[variable] = value
        options = replace(job.options, sets=sets)
        system = mill.stand_system(Path(folder), job.coil, job.mode, options)
        check_start_values(system, job.coil, options)
        fmus = sweep.cached_instances(system)
        result = mill.run_coil(Path(folder), job.coil, job.mode, job.coupling, options,
                               instances=fmus, progress=False)
        bad = [n for n, col in zip(result.names, result.data.T) if not np.all(np.isfinite(col))]
        if bad:
            raise CosimError(f"non-finite values recorded in {', '.join(bad)}")
        row.update(mill.metrics(result, job.coil))
    except Exception as error:  # noqa: BLE001 - any failure is a result, never fatal
        row.update(status="failed", reason=sweep.failure_reason(error))
    finally:
        sweep.reset_instances(fmus)
    return row


def check_start_values(system, coil, options) -> None:
    """Refuse, as ``agc-cosim run`` does before it runs, start values a model would not take
    (one line naming the value): an impossible stand otherwise shows only as the NaN its
    outputs hand the plant."""
    from orchestrator.experiment import checks

    for name, component in system.components.items():
        given = options.sets.get(name, {})
        own = {k: v for k, v in component.start_values.items() if k not in given}
        checks.check_start_values(name, component.path, {f"coil {coil.name}": own,
                                                         "--set": given})


# ---- client side --------------------------------------------------------------------------------
def coil_digest(coil) -> str:
    """The SHA-256 of what a loaded coil is (its electrode and mill merged in), names and
    descriptions left out: a changed electrode file changes it, a renamed one does not."""
    content = {k: v for k, v in asdict(coil).items()
               if k not in ("name", "description", "electrode_name", "mill_name")}
    return hashlib.sha256(json.dumps(content, sort_keys=True).encode()).hexdigest()


def nominal_values(system) -> dict:
    """``{"stand.M": 5e9, "plant.F_c": 2500.0, ...}``: every Real parameter of the stand's
    system, at the start value the system gives it, else its FMU's."""
    from fmpy import read_model_description

    out = {}
    for name, component in system.components.items():
        for var in read_model_description(str(component.path)).modelVariables:
            if (var.causality == "parameter" and var.type in ("Real", "Float64")
                    and var.start is not None):
                out[f"{name}.{var.name}"] = float(component.start_values.get(var.name,
                                                                             var.start))
    return out


def default_ranges(nominal: dict) -> list[sampling.Range]:
    """The cylinder's model-error ranges, then :data:`STAND_FACTORS` around the coil's values
    (those of value 0 left out: a disturbance the coil has not)."""
    ranges = sampling.default_ranges(nominal)
    for name, (low, high) in STAND_FACTORS.items():
        value = nominal[name]
        if value != 0.0:
            ranges.append(sampling.Range(name, min(low * value, high * value),
                                         max(low * value, high * value)))
    return ranges


def parse_ranges(vary, nominal: dict, mode: str, instances) -> list[sampling.Range]:
    """The ``--vary`` texts as ranges, each of a parameter the stand in ``mode`` has."""
    ranges, seen = [], set()
    for text in vary:
        name = str(text).partition("=")[0].strip()
        instance = name.partition(".")[0]
        if "." in name and name not in nominal:
            if instance not in instances:
                raise CosimError(f"--vary {name}: the {mode} mode has no {instance} "
                                 f"(instances: {', '.join(sorted(instances))})")
            raise CosimError(f"--vary {name}: no such parameter"
                             f"{close_matches(name, nominal)}")
        if name in seen:
            raise CosimError(f"--vary {name}: given twice")
        seen.add(name)
        ranges.append(sampling.parse_range(str(text), nominal))
    return ranges


def fmu_blobs(fmu_dir: Path, mode: str, controller: str) -> dict:
    blobs = {}
    for stem in mill.stand_fmus(mode, controller):
        path = Path(fmu_dir) / f"{stem}.fmu"
        if not path.is_file():
            raise CosimError(f"FMU {path} not found (run agc-cosim build)")
        blobs[path.name] = path.read_bytes()
    return blobs


def metric_kinds(coil) -> dict:
    """The figure columns of a row, from :func:`orchestrator.mill.stand.metrics` on a synthetic
    run of ``coil`` at its set-up."""
    from orchestrator.master.results import Result

    s = mill.setup(coil)
    t = np.linspace(coil.t_settle, coil.t_change, 5, endpoint=False)
    data = np.column_stack([t, np.full_like(t, coil.h_target), np.full_like(t, s["eps"]),
                            np.full_like(t, s["F"])])
    values = mill.metrics(Result(["time", "stand.h", "stand.eps", "stand.F"], data), coil)
    return {name: "float" for name in values}


def coil_campaign(coil: str, mode: str, samples: int, *, controller: str = "adaptive",
                  seed: int | None = 0, vary=(), method: str = "lhs", fixed=None,
                  gains: str | None = None, sensors: str | None = None,
                  fmu_dir: Path = Path("dist"), step=None, stop_time=None,
                  coupling: str = "gauss-seidel") -> sweep_engine.Campaign:
    """The :class:`~orchestrator.studies.sweep_engine.Campaign` of ``samples`` parameter sets
    of ``coil`` (a shipped coil or a path) in ``mode``; ``vary``: ``--vary`` texts (none: the
    default ranges); ``fixed``: ``{instance: {name: value}}`` for every sample."""
    if mode not in coils.MODES:
        raise CosimError(f"--mode {mode!r}: no such mode{close_matches(mode, coils.MODES)}; "
                         f"known: {', '.join(coils.MODES)}")
    base = coils.load(coil)
    run_coil = base.with_options(step_size=step, stop_time=stop_time, sensors=sensors)
    fixed = {instance: dict(values) for instance, values in (fixed or {}).items()}
    options = mill.Options(controller=controller, sets=fixed, gains=gains)
    blobs = fmu_blobs(fmu_dir, mode, controller)
    system = mill.stand_system(Path(fmu_dir), run_coil, mode, options)
    for instance in fixed:
        if instance not in system.components:
            raise CosimError(f"--set {instance}.*: the {mode} mode has no {instance} "
                             f"(instances: {', '.join(sorted(system.components))})")
    nominal = nominal_values(system)
    ranges = (parse_ranges(vary, nominal, mode, system.components) if vary
              else default_ranges(nominal))
    if seed is None:  # drawn now, recorded: a resume draws the same sets again
        seed = int(np.random.SeedSequence().entropy)
    draws = sampling.draw_array(ranges, samples, method, seed)
    definition = {"coil": {"name": str(coil), "digest": coil_digest(base)}, "mode": mode,
                  "controller": controller, "fixed": fixed, "gains": gains, "sensors": sensors,
                  "step": step, "stop_time": stop_time, "coupling": coupling}
    info = dict(scenario=str(coil), coil=run_coil.name, mode=mode, controller=controller,
                gains=gains, sensors=sensors, sensor_set=run_coil.sensors or "ideal",
                fixed=fixed, step=step, stop_time=stop_time, coupling=coupling,
                window_s=[run_coil.t_settle, min(run_coil.t_change, run_coil.stop_time)],
                h_target_um=1e6 * run_coil.h_target)
    return sweep_engine.Campaign(
        KIND, definition, blobs, [r.name for r in ranges],
        {"method": method, "seed": seed, "samples": samples,
         "ranges": [r.exact() for r in ranges]},
        draws, metric_kinds(run_coil), coil_task, CoilJob(run_coil, mode, options, coupling),
        info)


def campaign(coil: str, mode: str, samples: int, *, output_dir: Path | None = None,
             scheduler: str | None = None, tls: Tls = Tls(), workers: int | None = None,
             progress: bool | None = None, plots: bool = True, client=None,
             resume: bool = False, overwrite: bool = False, **what) -> dict:
    """Run (``resume``: continue) a campaign of ``coil`` in ``mode``; write its table, summary
    and plots; the summary. ``what``: the other arguments of :func:`coil_campaign`."""
    plan = coil_campaign(coil, mode, samples, **what)
    out = Path(output_dir or Path("results") / f"sweep-{plan.info['coil']}-{mode}")

    def report(table, info, folder):
        summary = summarise(table, plan.parameters, list(plan.metrics), info)
        summary["figures"] = [p.name for p in write(summary, table, plan.parameters, folder,
                                                    plots)]
        return summary

    return sweep_engine.run(plan, out, resume=resume, overwrite=overwrite, client=client,
                            scheduler=scheduler, tls=tls, workers=workers, progress=progress,
                            report=report)


def recorded(folder: Path) -> dict:
    """The arguments of :func:`campaign` that the coil campaign in ``folder`` was started with."""
    manifest = sweep.read_manifest(folder)
    if manifest.get("kind") != KIND:
        raise CosimError(f"cannot resume {folder}: it holds a {manifest.get('kind')!r} "
                         "campaign, not one of a coil")
    s = manifest["sampling"]
    return dict(coil=manifest["coil"]["name"], mode=manifest["mode"],
                controller=manifest["controller"], samples=s["samples"], seed=s["seed"],
                vary=list(s["ranges"]), method=s["method"], fixed=manifest["fixed"],
                gains=manifest["gains"], sensors=manifest["sensors"], step=manifest["step"],
                stop_time=manifest["stop_time"], coupling=manifest["coupling"])


# ---- summary ------------------------------------------------------------------------------------
def command_line(row: dict, parameters, info: dict) -> str:
    """The ``agc-cosim run`` line that reproduces ``row`` (quoted for a POSIX shell)."""
    words = ["agc-cosim", "run", "--scenario", info["scenario"], "--mode", info["mode"]]
    positioned = not coils.MODES[info["mode"]].get("force")  # force mode: no position controller
    if positioned:
        words += ["--controller", info["controller"]]
    return shlex.join(words + sweep_report.run_options(row, parameters, info, gains=positioned))


def summarise(table, parameters, metrics, info: dict) -> dict:
    """Counts, the percentiles of every figure, the rank correlations of the headline figures
    with the parameters, the failures and the worst samples (the largest thickness 2 sigma
    first), each with its command line."""
    cols = sweep_report.Columns(table)
    ok = cols.values("status") == "ok"
    ok_at = np.flatnonzero(ok)
    ranked = np.nan_to_num(cols.floats(WORST_BY)[ok_at], nan=math.inf)
    worst = cols.rows(ok_at[np.argsort(-ranked, kind="stable")[:sweep_report.WORST]])
    return {
        **info, "finished": cols.n, "ok": len(ok_at), "failed": cols.n - len(ok_at),
        "percentiles": {m: sweep_report.percentiles(sweep_report.finite_or_inf(
            cols.floats(m)[ok_at])) for m in metrics},
        "rank_correlations": {m: sweep_report.rank_correlations(cols, ok_at, parameters, m)
                              for m in HEADLINE if m in metrics},
        "failures": sweep_report.failures(cols, parameters, info, command_line),
        "worst": [{"sample": r["sample"], **{p: r[p] for p in parameters},
                   **{m: r.get(m) for m in metrics}, "command": command_line(r, parameters, info)}
                  for r in worst],
    }


def headline(summary: dict) -> str:
    text = (f"{summary['finished']} of {summary['samples']} samples of {summary['coil']} "
            f"({summary['mode']}) finished: {summary['ok']} ran, {summary['failed']} failed")
    h = summary["percentiles"].get(WORST_BY)
    if h:
        text += (f"; thickness 2 sigma {h['p50']:.3g} um (median), {h['p95']:.3g} um (p95), "
                 f"{h['p100']:.3g} um (largest)")
    if summary.get("resumed_with"):
        text += (f" ({summary['resumed_with']} from before the resume, "
                 f"{summary.get('ran_now', 0)} now)")
    return text + (" (interrupted)" if summary.get("interrupted") else "")


def to_markdown(summary: dict) -> str:
    start, end = summary["window_s"]
    controller = ("" if coils.MODES[summary["mode"]].get("force")
                  else f" / {summary['controller']}")
    lines = [f"# Sweep {summary['coil']} / {summary['mode']}{controller}", "",
             headline(summary) + ".", "",
             f"Sensors {summary['sensor_set']}. Sampling {summary['sampling']}, seed "
             f"{summary['seed']}, ranges: " + ", ".join(f"`{r}`" for r in summary["ranges"])
             + ".", "",
             f"Figures of the steady coil from {start:g} s to {end:g} s (those of `agc-cosim "
             f"run`): thickness deviation from the target {summary['h_target_um']:.4g} um "
             "(2 sigma, max, mean; um), porosity deviation from the set-up porosity (2 sigma, "
             "max; percentage points), roll-force range and largest deviation relative to the "
             "set-up force (%).", "",
             *sweep_report.percentile_lines(summary["percentiles"]),
             *sweep_report.correlation_lines(summary.get("rank_correlations", {}),
                                             summary["ok"]),
             *sweep_report.failure_lines(summary["failures"])]
    if summary["worst"]:
        lines += ["", "## Worst samples (largest thickness 2 sigma)", ""]
        for w in summary["worst"]:
            lines += [f"- sample {w['sample']}: thickness 2 sigma {w['h_2sigma_um']:.4g} um, "
                      f"porosity 2 sigma {w['eps_2sigma_pp']:.4g} pp, force range "
                      f"+-{w['F_range_pct']:.4g} %:", f"  `{w['command']}`"]
    return "\n".join(lines) + "\n"


def plot(table, parameters, out: Path) -> list[Path]:
    """``hist.png`` (thickness and porosity 2 sigma, force range) and one
    ``scatter-<figure>.png`` each against the parameters, the worst 5 % in red."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols = sweep_report.Columns(table)
    ok = np.flatnonzero(cols.values("status") == "ok")
    if not len(ok):
        return []
    out.mkdir(parents=True, exist_ok=True)
    labels = {"h_2sigma_um": "thickness deviation 2 sigma [um]",
              "eps_2sigma_pp": "porosity deviation 2 sigma [pp]",
              "F_range_pct": "roll-force range +- [% of set-up]"}
    fig, axes = plt.subplots(1, len(HEADLINE), figsize=(12, 3.6), constrained_layout=True)
    for ax, name in zip(axes, HEADLINE):
        ax.hist(cols.floats(name)[ok], bins=30, color="tab:blue")
        ax.set_xlabel(labels[name])
        ax.grid(True, alpha=0.3)
    axes[0].set_ylabel("samples")
    paths = [out / "hist.png"]
    fig.savefig(paths[0], dpi=110)
    plt.close(fig)
    h = cols.floats(WORST_BY)[ok]
    colour = np.where(h >= np.quantile(h, 0.95), "tab:red", "tab:blue")
    for name in HEADLINE:
        paths.append(sweep_report.scatter(cols, ok, parameters, cols.floats(name)[ok], colour,
                                          out / f"scatter-{name}.png",
                                          f"{labels[name]} (red: the largest 5 % of thickness "
                                          "2 sigma)"))
    return paths


def write(summary: dict, table, parameters, out: Path, plots: bool = True) -> list[Path]:
    """Write summary.json, summary.md and (with ``plots``) the figures; the figures written."""
    sweep_report.write_summary(summary, out, to_markdown)
    return plot(table, parameters, out) if plots else []
