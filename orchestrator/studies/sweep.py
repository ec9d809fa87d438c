"""Monte-Carlo robustness campaigns of the position loop: ``agc-cosim sweep``.

``agc-cosim sweep --scenario step-up --controller adaptive --samples 200 [--seed 0]
[--vary plant.F_c=2000:3500 ...] [--sampling lhs|uniform] [--scheduler tls://host:port ...]``
draws the plant parameter sets up front (:mod:`orchestrator.studies.sampling`; default: the
model-error ranges), runs one co-simulation per set on Dask (:mod:`.sweep_engine`: the table,
resume, faults) and writes into ``--output-dir``:

* ``campaign.json``: what the campaign is (scenario and its content, FMUs, start values,
  sampling), which ``--resume DIR`` checks before it runs the samples still missing;
* ``samples.csv`` and ``samples.parquet``: one row per sample, its parameters, status and
  failure reason, every metric of :mod:`orchestrator.experiment.metrics`, ``limit_cycle`` and
  ``meets_targets``, where (``worker``) and how long (``wall_s``, ``cpu_s``) it ran. Rows are
  appended as they finish; at the end the table is in sample order;
* ``summary.json`` and ``summary.md``: percentiles of each metric, the fraction of samples that
  meet the control targets, the failures by reason and the worst samples, each as a ready
  ``agc-cosim run ... --set`` command line; ``hist.png`` and ``scatter-<metric>.png``.

A sample runs the same code as ``agc-cosim run --set``: :func:`orchestrator.experiment.loop.loop_system`,
the scenario's start values and events, the master's plan and loop,
:func:`orchestrator.experiment.metrics.from_result`. Each worker keeps its FMU instances and
resets them (fmi2Reset) between samples instead of loading the shared library again. A failure
(refused parameter, doStep error, NaN, a worker that died every time it ran the sample) is a
row with its reason; it never stops the campaign. A coil through the roll stand has its own
campaign, :mod:`orchestrator.studies.sweep_coil`, on the same engine and worker caches.
"""
from __future__ import annotations

import hashlib
import json
import logging
import shutil
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from orchestrator import build
from orchestrator.experiment import scenario as scenarios
from orchestrator.master.fmi import CosimError, close_matches
from orchestrator.studies import sampling, sweep_engine, sweep_report
from orchestrator.studies.sweep_cluster import Tls

#: control targets: |e| below metrics.TOLERANCE (1 um) from this time on, and no limit cycle
SETTLE_BY = 2.5
#: (the limit cycle is orchestrator.experiment.metrics.limit_cycle, the rule of `agc-cosim report`)
KIND = "loop"


@dataclass
class Job:
    """What every sample shares: the scenario, the controller and the fixed start values."""

    scenario: object                 # orchestrator.experiment.scenario.Scenario (pickled to the workers)
    controller: str                  # key of orchestrator.build.CONTROLLERS
    fmu_names: tuple                 # the plant's and the controller's FMU file names
    fixed: dict = field(default_factory=dict)   # {"plant": {...}, "controller": {...}}
    gains: str | None = None
    step: float | None = None
    stop_time: float | None = None
    coupling: str = "gauss-seidel"


# ---- worker side: one process keeps its FMU instances -----------------------------------------
_INSTANCES: dict[tuple, object] = {}  # (FMU path, instance name) -> orchestrator.master.fmi.Fmu


def cached_instances(system) -> dict:
    """This worker's instances of ``system``'s components, loaded once per (FMU, instance
    name) and kept for the next sample (:func:`reset_instances` after each)."""
    from orchestrator.master.fmi import Fmu

    if not _INSTANCES and _in_worker():  # a refused sample's FMU errors are in its row already
        logging.getLogger("fmu").setLevel(logging.CRITICAL)
    fmus = {}
    for name, component in system.components.items():
        key = (str(component.path), name)
        if key not in _INSTANCES:
            _INSTANCES[key] = Fmu(component.path, name)
        fmus[name] = _INSTANCES[key]
    return fmus


def _remove_files() -> None:
    """Delete this worker's instances' unpacked folders (at teardown). The instances stay
    loaded: unloading pythonfmu libraries at exit is what can crash."""
    for fmu in _INSTANCES.values():
        if fmu._unzipdir:
            shutil.rmtree(fmu._unzipdir, ignore_errors=True)


sweep_engine.TEARDOWN.append(_remove_files)


def _in_worker() -> bool:
    try:
        from distributed import get_worker
        get_worker()
    except (ImportError, ValueError):
        return False
    return True


def reset_instances(fmus: dict) -> None:
    """fmi2Reset every instance for the next sample; one that refuses is dropped (reloaded)."""
    for name, fmu in fmus.items():
        fmu.recent_log.clear()
        try:
            fmu.reset()
        except Exception:  # noqa: BLE001 - a broken instance is replaced, never reused
            for key, cached in list(_INSTANCES.items()):
                if cached is fmu:
                    del _INSTANCES[key]
            fmu.close()


#: what a loop sample records: the channels its metrics read (:func:`sample_metrics`), beside
#: the connected outputs the master records anyway; each output recorded is one more value in
#: every step's ``fmi2GetReal``
RECORDED = ("plant.x", "controller.x_d", "controller.v")


def run_on(fmus: dict, system, scenario, step_size=None, stop_time=None,
           coupling="gauss-seidel", record=None):
    """:meth:`Scenario.run` of ``system`` on already instantiated ``fmus`` ({instance: Fmu}),
    recording every output or those of ``record``.

    The caller owns the instances and resets them between samples (``System.run(instances=)``).
    """
    return scenario.run(system, instances=fmus, step_size=step_size, stop_time=stop_time,
                        coupling=coupling, progress=False, record=record)


def sample_metrics(result, scenario) -> dict:
    """The metrics of ``agc-cosim run`` (limit cycle included) plus ``meets_targets``."""
    from orchestrator.experiment import metrics

    loads = scenario.event_times("plant.F_load")
    out = metrics.from_result(result, t_load=loads[0] if loads else None)
    out["meets_targets"] = bool(out["settle_time_s"] <= SETTLE_BY and not out["limit_cycle"])
    return out


def loop_task(index: int, values: dict, job: Job, folder: Path) -> dict:
    """The row of sample ``index``: the loop run with the start values ``values``
    ({"plant.F_c": 3000.0, ...}) on the FMUs in ``folder``. Never raises: a failure is the
    row's ``status = "failed"`` and ``reason``."""
    from orchestrator.experiment.loop import loop_system

    row = {"sample": index, **values, "status": "ok", "reason": ""}
    fmus = {}
    try:
        sets = {inst: dict(vals) for inst, vals in job.fixed.items()}
        for qualified, value in values.items():
            instance, _, variable = qualified.partition(".")
            sets.setdefault(instance, {})[variable] = value
        system = loop_system(Path(folder), job.controller, sets, job.gains)
        fmus = cached_instances(system)
        result = run_on(fmus, system, job.scenario, job.step, job.stop_time, job.coupling,
                        record=RECORDED)
        bad = [n for n, col in zip(result.names, result.data.T) if not np.all(np.isfinite(col))]
        if bad:
            raise CosimError(f"non-finite values recorded in {', '.join(bad)}")
        row.update(sample_metrics(result, job.scenario))
    except Exception as error:  # noqa: BLE001 - any failure is a result, never fatal
        row.update(status="failed", reason=failure_reason(error), meets_targets=False)
    finally:
        reset_instances(fmus)
    return row


def failure_reason(error: Exception) -> str:
    """One line: the error and the FMU's last error message (the cause, e.g. a refused value)."""
    lines = [line.strip() for line in str(error).splitlines() if line.strip()]
    head = lines[0] if lines else type(error).__name__
    logged = [line for line in lines[1:] if line.startswith("[Error]") or line.startswith("[Fatal]")]
    return head + (f" | {logged[0]}" if logged else "")


# ---- client side --------------------------------------------------------------------------------
def make_job(scenario_name: str, controller: str, fmu_dir: Path, fixed=None, gains=None,
             step=None, stop_time=None, coupling="gauss-seidel"):
    """The :class:`Job` and the FMU bytes (``{file name: bytes}``) to send to the workers."""
    if controller not in build.CONTROLLERS:
        raise CosimError(f"unknown controller {controller!r}; known: {', '.join(build.CONTROLLERS)}")
    names = (f"{build.PLANT}.fmu", f"{build.CONTROLLERS[controller]}.fmu")
    blobs = {}
    for name in names:
        path = Path(fmu_dir) / name
        if not path.is_file():
            raise CosimError(f"FMU {path} not found (run agc-cosim build)")
        blobs[name] = path.read_bytes()
    job = Job(scenarios.load(scenario_name), controller, names, dict(fixed or {}), gains,
              step, stop_time, coupling)
    return job, blobs


def metric_kinds(job: Job) -> dict:
    """The metric columns of a row and their kinds, from :func:`sample_metrics` on a tiny
    synthetic run."""
    from orchestrator.master.results import Result

    t = np.linspace(0.0, 1.0, 5)
    names = ["time", *RECORDED]
    values = sample_metrics(Result(names, np.column_stack([t] * len(names))), job.scenario)
    return {name: "bool" if isinstance(v, (bool, np.bool_)) else "float"
            for name, v in values.items()}


def metric_names(job: Job) -> list[str]:
    return list(metric_kinds(job))


def scenario_digest(scenario) -> str:
    """The SHA-256 of what a scenario does (its description left out)."""
    content = {k: v for k, v in asdict(scenario).items() if k not in ("name", "description")}
    return hashlib.sha256(json.dumps(content, sort_keys=True).encode()).hexdigest()


def loop_campaign(scenario: str, controller: str, samples: int, *, seed: int | None = 0,
                  vary=(), method: str = "lhs", fixed=None, gains: str | None = None,
                  fmu_dir: Path = Path("dist"), step=None, stop_time=None,
                  coupling: str = "gauss-seidel") -> sweep_engine.Campaign:
    """The :class:`~orchestrator.studies.sweep_engine.Campaign` of ``samples`` parameter sets
    of the loop (``vary``: ``--vary`` texts; none: the model-error ranges)."""
    job, blobs = make_job(scenario, controller, fmu_dir, fixed, gains, step, stop_time, coupling)
    nominal = sampling.nominal_values(*(Path(fmu_dir) / name for name in job.fmu_names))
    for text in vary:  # before the bounds: a factor of an unknown name has no nominal
        name = str(text).partition("=")[0].strip()
        instance = name.partition(".")[0]
        if "." in name and instance not in ("plant", "controller"):
            raise CosimError(f"--vary {name}: the loop has no {instance} (instances: plant, "
                             "controller; a coil scenario runs the stand's)")
        if "." in name and name not in nominal:
            raise CosimError(f"--vary {name}: no such parameter{close_matches(name, nominal)}")
    ranges = ([sampling.parse_range(text, nominal) for text in vary] if vary
              else sampling.default_ranges(nominal))
    if seed is None:  # drawn now, recorded: a resume draws the same sets again
        seed = int(np.random.SeedSequence().entropy)
    draws = sampling.draw_array(ranges, samples, method, seed)
    definition = {"scenario": {"name": str(scenario), "digest": scenario_digest(job.scenario)},
                  "controller": controller, "fixed": job.fixed, "gains": gains, "step": step,
                  "stop_time": stop_time, "coupling": coupling}
    info = dict(scenario=str(scenario), controller=controller, gains=gains, fixed=job.fixed,
                step=step, stop_time=stop_time, coupling=coupling, settle_by_s=SETTLE_BY)
    return sweep_engine.Campaign(
        KIND, definition, blobs, [r.name for r in ranges],
        {"method": method, "seed": seed, "samples": samples,
         "ranges": [r.exact() for r in ranges]},
        draws, metric_kinds(job), loop_task, job, info)


def campaign(scenario: str, controller: str, samples: int, *, seed: int | None = 0,
             vary=(), method: str = "lhs", fixed=None, gains: str | None = None,
             fmu_dir: Path = Path("dist"), output_dir: Path | None = None,
             scheduler: str | None = None, tls: Tls = Tls(), workers: int | None = None,
             step=None, stop_time=None, coupling: str = "gauss-seidel",
             progress: bool | None = None, plots: bool = True, client=None,
             resume: bool = False, overwrite: bool = False) -> dict:
    """Run (``resume``: continue) a campaign of the loop; write its table, summary and plots.

    ``client`` is an existing Dask client (then ``scheduler``, ``tls`` and ``workers`` are
    ignored). Returns the summary; Ctrl-C writes what finished and re-raises.
    """
    plan = loop_campaign(scenario, controller, samples, seed=seed, vary=vary, method=method,
                         fixed=fixed, gains=gains, fmu_dir=fmu_dir, step=step,
                         stop_time=stop_time, coupling=coupling)
    out = Path(output_dir or Path("results") / f"sweep-{scenario}-{controller}")

    def report(table, info, folder):
        summary = sweep_report.summarise(table, plan.parameters, list(plan.metrics), info)
        summary["figures"] = [p.name for p in sweep_report.write(summary, table,
                                                                 plan.parameters, folder, plots)]
        return summary

    return sweep_engine.run(plan, out, resume=resume, overwrite=overwrite, client=client,
                            scheduler=scheduler, tls=tls, workers=workers, progress=progress,
                            report=report)


def read_manifest(folder: Path) -> dict:
    """The manifest of the campaign in ``folder`` (what :func:`recorded` reads; its ``kind``
    says which builder continues it); a CosimError of one line if there is none."""
    from orchestrator.studies.sweep_store import MANIFEST

    path = Path(folder) / MANIFEST
    try:
        manifest = json.loads(path.read_text())
    except FileNotFoundError:
        raise CosimError(f"cannot resume {folder}: it holds no campaign ({MANIFEST} is "
                         "missing)") from None
    except (OSError, json.JSONDecodeError) as error:
        raise CosimError(f"cannot resume {folder}: {MANIFEST} is unreadable ({error})") from None
    if not isinstance(manifest, dict):
        raise CosimError(f"cannot resume {folder}: {MANIFEST} is not a campaign's manifest")
    return manifest


def recorded(folder: Path) -> dict:
    """The arguments of :func:`campaign` that the campaign in ``folder`` was started with."""
    manifest = read_manifest(folder)
    if manifest.get("kind") != KIND:
        raise CosimError(f"cannot resume {folder}: it holds a {manifest.get('kind')!r} "
                         f"campaign, not one of the loop")
    s = manifest["sampling"]
    return dict(scenario=manifest["scenario"]["name"], controller=manifest["controller"],
                samples=s["samples"], seed=s["seed"], vary=list(s["ranges"]), method=s["method"],
                fixed=manifest["fixed"], gains=manifest["gains"], step=manifest["step"],
                stop_time=manifest["stop_time"], coupling=manifest["coupling"])


# ---- a few samples in memory (tests, benchmarks) ------------------------------------------------
def start_client(scheduler: str | None, workers: int | None, tls: Tls = Tls()):
    """``(client, cluster)``: a client of ``scheduler``, or of a new local process cluster."""
    from orchestrator.studies import sweep_cluster

    if scheduler:
        return sweep_cluster.connect(scheduler, tls), None
    return sweep_cluster.local(workers)


def execute(client, job: Job, blobs: dict, samples: list[dict], progress=False) -> list[dict]:
    """Run the parameter sets ``samples`` on ``client``'s cluster; every row, in completion
    order, kept in memory (a campaign writes them to its table instead)."""
    names = list(samples[0]) if samples else []
    draws = np.array([[s[n] for n in names] for s in samples], dtype=float).reshape(
        len(samples), len(names))
    plan = sweep_engine.Campaign(KIND, {}, blobs, names, {}, draws, metric_kinds(job),
                                 loop_task, job)
    rows = sweep_engine.Rows(len(samples))
    sweep_engine.execute(client, plan, rows, progress)
    return rows.rows
