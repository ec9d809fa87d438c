"""Monte-Carlo robustness campaigns on Dask: ``agc-cosim sweep``.

``agc-cosim sweep --scenario step-up --controller adaptive --samples 200 [--seed 0]
[--vary plant.F_c=2000:3500 ...] [--sampling lhs|uniform] [--scheduler tcp://host:port]``
draws the plant parameter sets up front (:mod:`orchestrator.studies.sampling`; default: the model-error
ranges), runs one co-simulation per set and writes into ``--output-dir``:

* ``samples.csv`` (and ``samples.parquet`` when pyarrow is importable): one row per sample,
  its parameters, status and failure reason, every metric of :mod:`orchestrator.experiment.metrics`,
  ``limit_cycle`` and ``meets_targets``. Rows are appended as they complete (an interrupted
  sweep keeps them) and the file is rewritten in sample order at the end;
* ``summary.json`` and ``summary.md``: percentiles of each metric, the fraction of samples that
  meet the control targets, the failures by reason and the worst samples, each as a ready
  ``agc-cosim run ... --set`` command line; ``hist.png`` (peak |e|, settle time) and
  ``scatter-<metric>.png`` (each metric against each varied parameter).

Execution: without ``--scheduler`` a local Dask cluster of worker *processes* (every FMU in a
process shares its one interpreter lock, so threads would not run in parallel), one thread
each. The FMU files go to the workers once (``client.scatter``); each worker keeps its FMU
instances in a module-level cache and resets them (fmi2Reset) between samples instead of
loading the shared library again. A sample runs the same code as ``agc-cosim run --set``:
:func:`orchestrator.experiment.loop.loop_system`, the scenario's start values and events, the master's
plan and loop, :func:`orchestrator.experiment.metrics.from_result`. A failure (refused parameter, doStep
error, NaN, even a dead worker) becomes a row with its reason; it never stops the sweep.
"""
from __future__ import annotations

import hashlib
import logging
import os
import shutil
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from orchestrator import build
from orchestrator.studies import sampling, sweep_report
from orchestrator.experiment import scenario as scenarios
from orchestrator.studies.sweep_report import Progress, Table
from orchestrator.master.fmi import CosimError, close_matches

#: control targets: |e| below metrics.TOLERANCE (1 um) from this time on, and no limit cycle
SETTLE_BY = 2.5
#: (the limit cycle is orchestrator.experiment.metrics.limit_cycle, the rule of `agc-cosim report`)
TIMING_COLUMNS = ("worker", "wall_s")


@dataclass
class Job:
    """What every sample shares: the scenario, the controller and the fixed start values."""

    scenario: object                 # orchestrator.experiment.scenario.Scenario (pickled to the workers)
    controller: str                  # key of orchestrator.build.CONTROLLERS
    fmu_names: tuple                 # FMU file names, in the order of the scattered bytes
    digest: str                      # of the FMU bytes: names the workers' local copy
    fixed: dict = field(default_factory=dict)   # {"plant": {...}, "controller": {...}}
    gains: str | None = None
    step: float | None = None
    stop_time: float | None = None
    coupling: str = "gauss-seidel"


# ---- worker side: one process keeps its FMU files and instances ------------------------------
_FOLDERS: dict[str, Path] = {}      # digest -> folder holding this worker's copy of the FMUs
_INSTANCES: dict[tuple, object] = {}  # (FMU path, instance name) -> orchestrator.master.fmi.Fmu


def _folder(job: Job, blobs) -> Path:
    folder = _FOLDERS.get(job.digest)
    if folder is None:
        folder = Path(tempfile.mkdtemp(prefix=f"agc-sweep-{job.digest[:8]}-"))
        for name, blob in zip(job.fmu_names, blobs):
            (folder / name).write_bytes(blob)
        _FOLDERS[job.digest] = folder
    return folder


def _instances(system) -> dict:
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
    """Delete this worker's FMU copies and its instances' unpacked folders (at teardown). The
    instances stay loaded: unloading pythonfmu libraries at exit is what can crash."""
    for fmu in _INSTANCES.values():
        if fmu._unzipdir:
            shutil.rmtree(fmu._unzipdir, ignore_errors=True)
    for folder in _FOLDERS.values():
        shutil.rmtree(folder, ignore_errors=True)
    _FOLDERS.clear()


def _in_worker() -> bool:
    try:
        from distributed import get_worker
        get_worker()
    except (ImportError, ValueError):
        return False
    return True


def _reset(fmus: dict) -> None:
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


def run_on(fmus: dict, system, scenario, step_size=None, stop_time=None,
           coupling="gauss-seidel"):
    """:meth:`Scenario.run` of ``system`` on already instantiated ``fmus`` ({instance: Fmu}).

    The caller owns the instances and resets them between samples (``System.run(instances=)``).
    """
    return scenario.run(system, instances=fmus, step_size=step_size, stop_time=stop_time,
                        coupling=coupling, progress=False)


def sample_metrics(result, scenario) -> dict:
    """The metrics of ``agc-cosim run`` (limit cycle included) plus ``meets_targets``."""
    from orchestrator.experiment import metrics

    loads = scenario.event_times("plant.F_load")
    out = metrics.from_result(result, t_load=loads[0] if loads else None)
    out["meets_targets"] = bool(out["settle_time_s"] <= SETTLE_BY and not out["limit_cycle"])
    return out


def run_sample(index: int, values: dict, job: Job, *blobs) -> dict:
    """Run sample ``index`` with the start values ``values`` ({"plant.F_c": 3000.0, ...}).

    Runs inside a worker process (or in the caller's process with ``blobs`` the FMU bytes).
    Never raises: a failure is the row's ``status = "failed"`` and ``reason``.
    """
    from orchestrator.experiment.loop import loop_system

    start = time.perf_counter()
    row = {"sample": index, **values, "status": "ok", "reason": ""}
    fmus = {}
    try:
        sets = {inst: dict(vals) for inst, vals in job.fixed.items()}
        for qualified, value in values.items():
            instance, _, variable = qualified.partition(".")
            sets.setdefault(instance, {})[variable] = value
        system = loop_system(_folder(job, blobs), job.controller, sets, job.gains)
        fmus = _instances(system)
        result = run_on(fmus, system, job.scenario, job.step, job.stop_time, job.coupling)
        bad = [n for n, col in zip(result.names, result.data.T) if not np.all(np.isfinite(col))]
        if bad:
            raise CosimError(f"non-finite values recorded in {', '.join(bad)}")
        row.update(sample_metrics(result, job.scenario))
    except Exception as error:  # noqa: BLE001 - any failure is a result, never fatal
        row.update(status="failed", reason=_reason(error), meets_targets=False)
    finally:
        _reset(fmus)
    row["worker"] = os.getpid()
    row["wall_s"] = time.perf_counter() - start
    return row


def _reason(error: Exception) -> str:
    """One line: the error and the FMU's last error message (the cause, e.g. a refused value)."""
    lines = [line.strip() for line in str(error).splitlines() if line.strip()]
    head = lines[0] if lines else type(error).__name__
    logged = [line for line in lines[1:] if line.startswith("[Error]") or line.startswith("[Fatal]")]
    return head + (f" | {logged[0]}" if logged else "")


# ---- client side --------------------------------------------------------------------------------
def make_job(scenario_name: str, controller: str, fmu_dir: Path, fixed=None, gains=None,
             step=None, stop_time=None, coupling="gauss-seidel"):
    """The :class:`Job` and the FMU bytes to send to the workers."""

    if controller not in build.CONTROLLERS:
        raise CosimError(f"unknown controller {controller!r}; known: {', '.join(build.CONTROLLERS)}")
    names = (f"{build.PLANT}.fmu", f"{build.CONTROLLERS[controller]}.fmu")
    blobs = []
    for name in names:
        path = Path(fmu_dir) / name
        if not path.is_file():
            raise CosimError(f"FMU {path} not found (run agc-cosim build)")
        blobs.append(path.read_bytes())
    digest = hashlib.sha256(b"".join(blobs)).hexdigest()
    job = Job(scenarios.load(scenario_name), controller, names, digest, dict(fixed or {}), gains,
              step, stop_time, coupling)
    return job, blobs


def metric_names(job: Job) -> list[str]:
    """The metric columns of a row, from :func:`sample_metrics` on a tiny synthetic run."""
    from orchestrator.master.results import Result

    t = np.linspace(0.0, 1.0, 5)
    names = ["time", "plant.x", "controller.x_d", "controller.v"]
    return list(sample_metrics(Result(names, np.column_stack([t, t, t, t])), job.scenario))


def start_client(scheduler: str | None, workers: int | None):
    """``(client, cluster)``: a client of ``scheduler``, or of a new local process cluster."""
    from distributed import Client, LocalCluster

    if scheduler:
        client = Client(scheduler)
        client.register_plugin(_worker_plugin(ignore_interrupt=False))
        return client, None
    logging.getLogger("distributed").setLevel(logging.ERROR)  # its INFO lines drown the bar
    cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1,
                           processes=True, dashboard_address=None, silence_logs=logging.ERROR)
    client = Client(cluster)
    client.register_plugin(_worker_plugin(ignore_interrupt=True))
    return client, cluster


def _worker_plugin(ignore_interrupt: bool):
    """A worker plugin that deletes the worker's FMU files at teardown and, on a local cluster,
    ignores Ctrl-C in the workers: it reaches the whole process group, but only the client acts
    on it (cancels, keeps the finished rows, closes the cluster)."""
    from distributed import WorkerPlugin  # here: the CLI imports this module without Dask

    class SweepWorker(WorkerPlugin):
        name = "agc-sweep-worker"
        idempotent = True  # registered again by a later sweep: keep the first (no teardown)

        def setup(self, worker):
            import signal
            import threading

            if ignore_interrupt and threading.current_thread() is threading.main_thread():
                signal.signal(signal.SIGINT, signal.SIG_IGN)

        def teardown(self, worker):
            _remove_files()

    return SweepWorker()


def execute(client, job: Job, blobs, samples: list[dict], table: Table | None = None,
            progress: Progress | None = None) -> list[dict]:
    """Run ``samples`` on ``client``'s cluster; every row, in completion order.

    Ctrl-C cancels what has not finished and raises KeyboardInterrupt; ``table`` keeps the rows
    that did.
    """
    from distributed import as_completed

    # sent once, kept on every worker; unique keys: a second sweep must not share (and release)
    # the first one's copies
    shared = client.scatter(list(blobs), broadcast=True, hash=False)
    futures = {client.submit(run_sample, i, values, job, *shared, pure=False,
                             key=f"agc-sample-{job.digest[:8]}-{i}-{os.getpid()}-{time.time_ns()}"): i
               for i, values in enumerate(samples)}
    rows = []
    try:
        for future in as_completed(futures):
            i = futures[future]
            try:
                row = future.result()
            except Exception as error:  # noqa: BLE001 - e.g. the worker died (KilledWorker)
                row = {"sample": i, **samples[i], "status": "failed", "meets_targets": False,
                       "reason": f"worker failed: {type(error).__name__}: {error}"}
            rows.append(row)
            if table is not None:
                table.add(row)
            if progress is not None:
                progress.update(row)
    except KeyboardInterrupt:
        client.cancel(list(futures))
        raise
    finally:
        if progress is not None:
            progress.close()
    return rows


def campaign(scenario: str, controller: str, samples: int, *, seed: int | None = 0,
             vary=(), method: str = "lhs", fixed=None, gains: str | None = None,
             fmu_dir: Path = Path("dist"), output_dir: Path | None = None,
             scheduler: str | None = None, workers: int | None = None, step=None,
             stop_time=None, coupling: str = "gauss-seidel", progress: bool | None = None,
             plots: bool = True, client=None) -> dict:
    """Draw ``samples`` parameter sets, run them on Dask, write the table, summary and plots.

    ``vary`` holds ``--vary`` texts (none: the model-error ranges); ``client`` an existing Dask
    client (then ``scheduler`` and ``workers`` are ignored). Returns the summary; Ctrl-C writes
    what finished and re-raises.
    """
    job, blobs = make_job(scenario, controller, fmu_dir, fixed, gains, step, stop_time, coupling)
    nominal = sampling.nominal_values(Path(fmu_dir) / job.fmu_names[0],
                                      Path(fmu_dir) / job.fmu_names[1])
    ranges = ([sampling.parse_range(text, nominal) for text in vary] if vary
              else sampling.default_ranges(nominal))
    for r in ranges:
        if r.name not in nominal:
            raise CosimError(f"--vary {r.name}: no such parameter"
                             f"{close_matches(r.name, nominal)}")
    draws = sampling.draw(ranges, samples, method, seed)
    out = Path(output_dir or Path("results") / f"sweep-{scenario}-{controller}")
    columns = (["sample"] + [r.name for r in ranges] + ["status", "reason"] + metric_names(job)
               + list(TIMING_COLUMNS))
    table = Table(out / "samples.csv", columns)
    own = client is None
    cluster = None
    if own:
        client, cluster = start_client(scheduler, workers)
    interrupted = False
    start = time.perf_counter()
    try:
        execute(client, job, blobs, draws, table, Progress(samples, progress))
    except KeyboardInterrupt:
        interrupted = True
    finally:
        wall = time.perf_counter() - start
        rows = table.finish()
        if own:
            client.close()
            if cluster is not None:
                cluster.close()
    info = dict(scenario=scenario, controller=controller, samples=samples, seed=seed,
                sampling=method, ranges=[str(r) for r in ranges], gains=gains,
                fixed=job.fixed, step=step, stop_time=stop_time, coupling=coupling,
                interrupted=interrupted, wall_s=wall, settle_by_s=SETTLE_BY)
    summary = sweep_report.summarise(rows, [r.name for r in ranges], metric_names(job), info)
    summary["figures"] = [p.name for p in sweep_report.write(summary, rows,
                                                             [r.name for r in ranges], out, plots)]
    if interrupted:
        raise KeyboardInterrupt
    return summary
