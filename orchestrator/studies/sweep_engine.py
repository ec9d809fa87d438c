"""Campaigns on Dask: many samples of one study, each a row of a table that survives faults.

A :class:`Campaign` says what a kind of study runs -- a task that turns one parameter set into
one row, the FMUs it needs, the columns of its rows, and what its rows depend on -- and
:func:`run` runs any such campaign the same way:

* **the table** is a :class:`~orchestrator.studies.sweep_store.Store`: a row is one
  appended line as soon as its sample finishes, the client holds none of them, and the table
  is rewritten in sample order (CSV and Parquet) at the end;
* **resume** (``resume=True``) runs only the samples without a row, after checking that the
  campaign is the one the folder holds: the same kind, scenario or coil content, FMU content,
  start values and sampling (one line naming the first difference otherwise);
* **faults**: a sample whose worker dies is run again on another worker by the scheduler (up
  to ``distributed.scheduler.allowed-failures`` times, 3 by default), then recorded as failed
  with that reason; a row is written once per sample, whatever Dask reports twice; a lost
  scheduler stops the campaign with its table written, ready for a resume;
* **memory**: at most a window of samples is submitted at a time (a few per worker thread),
  so neither the client nor the scheduler holds the whole campaign;
* **the FMUs** go to the workers once, in a worker plugin that the scheduler also gives to
  every worker that joins later (a restarted one, or one of an adaptive cluster).

The position loop's campaign is :mod:`orchestrator.studies.sweep`, a coil's in one mode of the
stand :mod:`orchestrator.studies.sweep_coil`: each a builder of a :class:`Campaign` with its own
task, columns and summary.
"""
from __future__ import annotations

import hashlib
import io
import logging
import os
import re
import socket
import sys
import time
import uuid
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from orchestrator.master.fmi import CosimError
from orchestrator.studies import sweep_cluster as clusters
from orchestrator.studies.sweep_store import Store

log = logging.getLogger(__name__)

#: columns every row gets from the engine, after the study's own: where and how long it ran
#: (wall_s against cpu_s, the sample thread's CPU time, tells a worker that waits for a core)
TIMING_COLUMNS = {"worker": "str", "wall_s": "float", "cpu_s": "float"}
#: samples submitted per worker thread ahead of the results (keeps every worker busy)
WINDOW_PER_THREAD = 3
#: how often the window follows the number of workers (an adaptive cluster grows), seconds
RESIZE_EVERY = 5.0


@dataclass
class Campaign:
    """What one campaign runs; built by a study (:func:`orchestrator.studies.sweep.loop_campaign`,
    :func:`orchestrator.studies.sweep_coil.coil_campaign`).

    ``task(index, values, job, folder)`` runs on a worker and returns the row of sample
    ``index`` with the parameter set ``values`` ({"plant.F_c": 2712.5, ...}), ``folder`` being
    the worker's copy of ``fmus``; it should not raise (an exception becomes a failed row).
    ``definition`` (JSON) is what the rows depend on beside the FMUs and the sampling -- the
    scenario and its content digest, the start values, the step -- and ``describe(row)`` may
    give a row's ready command line for the summary.
    """

    kind: str                      # "loop" or "coil": which builder resumes it
    definition: dict
    fmus: dict                     # file name -> bytes
    parameters: list               # qualified names of the varied parameters, in draw order
    sampling: dict                 # {"method", "seed", "samples", "ranges": [...]}: JSON
    draws: np.ndarray              # (samples, parameters): row i is sample i's values
    metrics: dict                  # metric column -> kind ("float", "bool", "str")
    task: Callable
    job: object
    info: dict = field(default_factory=dict)   # carried into the summary

    @property
    def columns(self) -> dict:
        """Every column of the table and its kind, in order."""
        return {"sample": "int", **{p: "float" for p in self.parameters}, "status": "str",
                "reason": "str", **self.metrics, **TIMING_COLUMNS}

    def manifest(self) -> dict:
        """What the campaign's folder records, and a resume compares."""
        return {"kind": self.kind, **self.definition,
                "fmus": {name: content_digest(blob) for name, blob in self.fmus.items()},
                "sampling": self.sampling, "columns": self.columns}

    def values(self, i: int) -> dict:
        return {name: float(self.draws[i, j]) for j, name in enumerate(self.parameters)}


def content_digest(fmu: bytes) -> str:
    """The SHA-256 of an FMU's content: every file of the archive by name, the
    modelDescription's ``guid``/``instantiationToken`` and generation date left out, so that
    building the same sources again gives the same digest."""
    digest = hashlib.sha256()
    with zipfile.ZipFile(io.BytesIO(fmu)) as archive:
        for name in sorted(archive.namelist()):
            data = archive.read(name)
            if name == "modelDescription.xml":
                data = re.sub(rb'\s(guid|instantiationToken|generationDateAndTime)="[^"]*"',
                              b"", data)
            digest.update(name.encode() + b"\0" + hashlib.sha256(data).digest())
    return digest.hexdigest()


def bytes_digest(fmus: dict) -> str:
    return hashlib.sha256(b"".join(fmus[name] for name in sorted(fmus))).hexdigest()


# ---- worker side ------------------------------------------------------------------------------
#: bytes digest of an FMU set -> this worker's folder holding it (filled by the plugin)
FOLDERS: dict[str, Path] = {}
#: called at a worker's teardown (a study's caches of FMU instances register here)
TEARDOWN: list[Callable[[], None]] = []


def fmu_plugin(fmus: dict, ignore_interrupt: bool):
    """A worker plugin that writes ``fmus`` into each worker's local folder at setup -- on
    every worker, those that join later included -- and, on a local cluster, makes the worker
    ignore Ctrl-C (it reaches the whole process group; only the client acts on it)."""
    from distributed import WorkerPlugin  # here: the CLI imports this module without Dask

    class CampaignFmus(WorkerPlugin):
        idempotent = True  # registered again by a resume or another campaign: keep the first

        def __init__(self):
            self.fmus, self.digest = fmus, bytes_digest(fmus)
            self.name = f"agc-campaign-fmus-{self.digest[:16]}"

        def setup(self, worker):  # (the class travels by value: its module by import)
            import signal
            import threading

            from orchestrator.studies import sweep_engine

            if ignore_interrupt and threading.current_thread() is threading.main_thread():
                signal.signal(signal.SIGINT, signal.SIG_IGN)
            folder = Path(worker.local_directory) / f"agc-fmus-{self.digest[:16]}"
            folder.mkdir(parents=True, exist_ok=True)
            for name, blob in self.fmus.items():
                (folder / name).write_bytes(blob)
            sweep_engine.FOLDERS[self.digest] = folder

        def teardown(self, worker):
            import shutil

            from orchestrator.studies import sweep_engine

            for hook in sweep_engine.TEARDOWN:
                hook()
            folder = sweep_engine.FOLDERS.pop(self.digest, None)
            if folder is not None:
                shutil.rmtree(folder, ignore_errors=True)

    return CampaignFmus()


def run_task(task, index: int, values: dict, job, digest: str) -> dict:
    """Run ``task`` for sample ``index`` in a worker; the row, with where and how long it ran.
    Never raises: an exception of the task is the row's ``status = "failed"`` and reason."""
    start, cpu = time.perf_counter(), time.thread_time()
    try:
        folder = FOLDERS.get(digest)
        if folder is None:
            raise CosimError("this worker has not got the campaign's FMUs (its plugin did not "
                             "run)")
        row = task(index, values, job, folder)
    except Exception as error:  # noqa: BLE001 - a failure is a row, never fatal
        row = failed_row(index, values, f"{type(error).__name__}: {error}")
    row["worker"] = f"{socket.gethostname()}:{os.getpid()}"
    row["wall_s"] = time.perf_counter() - start
    row["cpu_s"] = time.thread_time() - cpu
    return row


def code_version() -> str:
    """The version of agc-cosim this process runs (the workers must run the client's)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("agc-cosim")
    except PackageNotFoundError:  # a source tree on sys.path
        return "(not installed)"


def check_workers(client) -> None:
    """A CosimError of one line if a worker cannot run the campaign's code, or runs another
    version of it (its rows would not be this client's)."""
    mine = code_version()
    for worker, theirs in client.run(code_version, on_error="return").items():
        if isinstance(theirs, BaseException):
            raise CosimError(f"worker {worker} cannot run the campaign's code "
                             f"({type(theirs).__name__}: {theirs}): install agc-cosim[sweep] "
                             "in the workers' environment")
        if theirs != mine:
            raise CosimError(f"worker {worker} runs agc-cosim {theirs}, this client {mine}: "
                             "install the same version on every worker")


def failed_row(index: int, values: dict, reason: str) -> dict:
    return {"sample": index, **values, "status": "failed",
            "reason": " ".join(str(reason).split())}


# ---- client side ------------------------------------------------------------------------------
class Rows:
    """Rows kept in memory, for a few samples (tests, benchmarks): what a
    :class:`~orchestrator.studies.sweep_store.Store` is on disk."""

    def __init__(self, n: int):
        self.done, self.rows = np.zeros(n, dtype=bool), []

    def add(self, row: dict) -> bool:
        i = int(row["sample"])
        if self.done[i]:
            return False
        self.done[i] = True
        self.rows.append(row)
        return True


class Lost(Exception):
    """The scheduler went away with samples still to run."""


def run(campaign: Campaign, folder: Path, *, resume: bool = False, overwrite: bool = False,
        client=None, scheduler: str | None = None, tls: clusters.Tls = clusters.Tls(),
        workers: int | None = None, progress: bool | None = None,
        report: Callable | None = None) -> dict:
    """Run (or resume) ``campaign`` into ``folder``; the summary ``report`` makes of the table.

    ``client``: an existing Dask client; else one of ``scheduler`` (with ``tls``), else of a
    new local cluster of ``workers`` processes. ``report(table, info, folder)`` writes the
    summary files and returns the summary (``info`` says how the campaign went). Ctrl-C writes
    the table of what finished and re-raises; a lost scheduler does too and raises a
    CosimError that says how to resume.
    """
    folder = Path(folder)
    manifest = campaign.manifest()
    n = campaign.draws.shape[0]
    if resume:
        store = Store.resume(folder, manifest, campaign.draws, campaign.parameters)
    else:
        store = Store.create(folder, manifest, overwrite)
    before = int(store.done.sum())
    if resume:
        print(f"resuming {folder}: {before} of {n} samples have their row, "
              f"{n - before} to run", file=sys.stderr)
    interrupted, lost = False, None
    start = time.perf_counter()
    own, cluster = client is None and before < n, None
    try:
        if before < n:
            if own:
                if scheduler:
                    client = clusters.connect(scheduler, tls)
                else:
                    client, cluster = clusters.local(workers)
            execute(client, campaign, store, progress)
    except KeyboardInterrupt:
        interrupted = True
    except Lost as error:
        lost = str(error)
    except Exception:
        if not resume and not store.done.any():  # (no scheduler, workers refused): the same
            store.discard()                     # command may simply be run again
        raise
    finally:
        wall = time.perf_counter() - start
        store.close()
        if own and client is not None:
            client.close()
            if cluster is not None:
                cluster.close()
    table = store.finish()
    info = {**campaign.info, "samples": n, "seed": campaign.sampling.get("seed"),
            "sampling": campaign.sampling.get("method"),
            "ranges": list(campaign.sampling.get("ranges", [])),
            "interrupted": interrupted or lost is not None, "resumed_with": before,
            "ran_now": int(store.done.sum()) - before, "wall_s": wall}
    summary = report(table, info, folder) if report is not None else info
    if interrupted:
        raise KeyboardInterrupt
    if lost is not None:
        raise CosimError(f"{lost}; the finished samples are in {folder}: continue with "
                         f"agc-cosim sweep --resume {folder}")
    return summary


def execute(client, campaign: Campaign, store, progress: bool | None = None) -> None:
    """Run every sample of ``campaign`` that has no row in ``store`` (a :class:`Store` or
    :class:`Rows`: ``done`` and ``add(row)``) on ``client``'s cluster, a window at a time, each
    row into ``store`` as it comes."""
    from distributed import KilledWorker, as_completed
    from distributed.client import FutureCancelledError

    local = getattr(client, "cluster", None) is not None
    check_workers(client)
    plugin = fmu_plugin(campaign.fmus, ignore_interrupt=local)
    client.register_plugin(plugin, name=plugin.name)
    todo = list(np.flatnonzero(~store.done)[::-1])  # popped from the end: in sample order
    session = uuid.uuid4().hex[:8]  # a resumed client's keys never meet a dead one's
    inflight: dict = {}
    pending = as_completed()
    bar = _bar(len(store.done), int(store.done.sum()), progress)

    def submit(i: int) -> None:
        future = client.submit(run_task, campaign.task, int(i), campaign.values(i),
                               campaign.job, plugin.digest, pure=False,
                               key=f"agc-{campaign.kind}-{session}-{i}")
        inflight[future.key] = (i, future)
        pending.add(future)

    window, resized = _window(client), time.monotonic()
    try:
        while todo and len(inflight) < window:
            submit(todo.pop())
        for future in pending:
            i, _ = inflight.pop(future.key)
            try:
                row = future.result()
            except FutureCancelledError as error:  # the scheduler went (or was restarted)
                raise Lost(f"lost the Dask scheduler ({error.reason})") from None
            except KilledWorker as error:  # every worker that ran it died
                first = str(error).split(". ")[0]
                row = failed_row(i, campaign.values(i),
                                 f"the workers died while running the sample ({first})")
            except Exception as error:  # noqa: BLE001 - e.g. the task did not reach a worker
                row = failed_row(i, campaign.values(i), f"{type(error).__name__}: {error}")
            future.release()
            if store.add(row):
                bar.update(1)
                if row.get("status") != "ok":
                    bar.failed += 1
                    bar.set_postfix_str(f"{bar.failed} failed", refresh=False)
            if time.monotonic() - resized > RESIZE_EVERY:
                window, resized = _window(client), time.monotonic()
            while todo and len(inflight) < window:
                submit(todo.pop())
        if todo:
            raise Lost("lost the Dask scheduler")
    except KeyboardInterrupt:
        client.cancel([f for _, f in inflight.values()])
        raise
    finally:
        bar.close()


def _window(client) -> int:
    return max(8, WINDOW_PER_THREAD * clusters.threads(client))


def _bar(total: int, done: int, enabled: bool | None):
    """The progress bar of a campaign on stderr (tqdm: drawn on a terminal only, unless
    ``enabled`` says otherwise)."""
    from tqdm.auto import tqdm

    bar = tqdm(total=total, initial=done, unit="sample", file=sys.stderr, smoothing=0.05,
               disable=None if enabled is None else not enabled, dynamic_ncols=True,
               desc="samples")
    bar.failed = 0
    return bar
