"""The model a fit simulates: the plant FMU's own physics module, run on a log's inputs.

:func:`plant_physics` imports ``fmu_plant.physics`` from the plant FMU's ``resources/``: the
module the FMU itself runs, compiled by Cython from the same ``physics.py`` when the FMU was
built with a C compiler (``agc-cosim build``; :mod:`orchestrator.build.compile_core`), the
``.py`` otherwise. No second copy of the equations exists: :func:`simulate` calls
``physics.advance`` once per logged sample, with the logged command and load held over the
sample, exactly as the FMU's ``doStep`` does.

A log starts at rest (``xdot = 0``), in the equilibrium of the forces: the bristles hold what
the pressure and the load leave, ``sigma0 z0 = f0 = A_c p0 - F_L(0)``, within the static
friction. Its initial position ``x0`` and friction ``f0`` (and so ``p0``) are unknowns of the
fit: a pressure off that equilibrium would be worked off within milliseconds by a motion of a
few micrometres, a valley along which a fit would wander.
"""
from __future__ import annotations

import importlib
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from orchestrator.master.fmi import CosimError


class SimulationFailed(ArithmeticError):
    """The plant refused a step (``physics.StepRefused``) with these parameters."""


@dataclass
class Physics:
    """A physics module and where it came from (for the report)."""

    module: object
    origin: str

    @property
    def compiled(self) -> bool:
        return not str(getattr(self.module, "__file__", "")).endswith(".py")


_LOADED: dict = {}


def plant_physics(fmu_path) -> Physics:
    """The ``fmu_plant.physics`` module bundled in the plant FMU at ``fmu_path`` (unzipped
    once per process into a temporary folder; the FMU's compiled core when it has one)."""
    import fmpy

    from orchestrator.master import isolation

    fmu_path = Path(fmu_path).resolve()
    key = (fmu_path, fmu_path.stat().st_mtime)
    if key not in _LOADED:
        folder = tempfile.mkdtemp(prefix="agc-identify-")
        try:
            unzipped = fmpy.extract(str(fmu_path), unzipdir=folder)
        except Exception as error:  # noqa: BLE001 - a broken archive
            raise CosimError(f"{fmu_path}: cannot unzip the plant FMU ({error})") from None
        with isolation.own_modules(unzipped):
            module = importlib.import_module("fmu_plant.physics")
        kind = "compiled" if not module.__file__.endswith(".py") else "pure-Python"
        _LOADED[key] = Physics(module, f"{kind} core of {fmu_path.name} "
                                       f"({os.path.basename(module.__file__)})")
    return _LOADED[key]


def source_physics() -> Physics:
    """The source tree's ``fmu_plant.physics`` (pure Python): for tests of the fit alone."""
    from fmu_plant import physics

    return Physics(physics, "source tree (pure Python)")


def initial_state(f0: float, load0: float, params: dict, x0: float = 0.0) -> tuple:
    """``(x0, 0, p0, z0)``: at rest with the friction ``f0`` [N] and the load ``load0``:
    ``sigma0 z0 = f0``, ``A_c p0 = load0 + f0`` (not clipped to the static friction, so that
    a fit always sees a slope; beyond it the bristles slip at once)."""
    f0 = float(f0)
    return float(x0), 0.0, (load0 + f0) / params["A_c"], f0 / params["sigma0"]


def simulate(physics, v, load, dt, params: dict, state0,
             load_offset: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Position and pressure at every sample of a log driven by ``v`` and ``load``.

    Parameters
    ----------
    physics : module
        ``fmu_plant.physics`` (:func:`plant_physics`).
    v, load : sequence of float
        Command [V] and load [N] applied over each sample interval (row ``k`` over
        ``[t_k, t_k+1]``).
    dt : float or sequence of float
        The sample time [s], or each interval's (one fewer than the samples).
    params : dict
        Every plant parameter.
    state0 : tuple
        ``(x, xdot, p_L, z)`` at the first sample.
    load_offset : float
        A constant force [N] added to ``load`` (what the load column does not show: a load
        cell's bias, the roll's weight or its balance).

    Returns
    -------
    (x, p) : numpy arrays, one value per sample.

    Raises
    ------
    SimulationFailed
        When the plant refuses a step (its message says why).
    """
    advance = physics.advance
    params = physics.plant(params)  # the typed parameters once, not one per sample
    n = len(v)
    xs, ps = [0.0] * n, [0.0] * n
    state = state0
    vs = v.tolist() if hasattr(v, "tolist") else list(v)
    loads = (np.asarray(load, dtype=float) + float(load_offset)).tolist()
    steady = not hasattr(dt, "__len__")
    steps = None if steady else (dt.tolist() if hasattr(dt, "tolist") else list(dt))
    try:
        for k in range(n - 1):
            xs[k] = state[0]
            ps[k] = state[2]
            state = advance(state, (vs[k], loads[k]), dt if steady else steps[k], params)
    except physics.StepRefused as refusal:
        raise SimulationFailed(str(refusal)) from None
    xs[n - 1], ps[n - 1] = state[0], state[2]
    return np.array(xs), np.array(ps)


def steady_dt(log) -> float | np.ndarray:
    """The log's sample time as one float when it is steady to 1e-9 of itself (rounded to 12
    digits: the step a controller or a master was given, 0.001, not the mean of the log's
    rounded time stamps), else each."""
    dt = log.dt
    mean = float(np.mean(dt))
    return float(f"{mean:.12g}") if np.max(np.abs(dt - mean)) <= 1e-9 * mean else dt


# ---- running many simulations: in this process or in worker processes ----------------------
_WORK: dict = {}


def _run(task):
    """One simulation in a worker: ``(index, tag, params, state0, load offset)`` -> ``(index,
    tag, x, p)``, ``x`` None and ``p`` the refusal's text when the plant refused a step."""
    index, tag, params, state0, offset = task
    physics, logs = _WORK["physics"], _WORK["logs"]
    v, load, dt = logs[index]
    try:
        x, p = simulate(physics, v, load, dt, params, state0, offset)
    except SimulationFailed as failure:
        return index, tag, None, str(failure)
    return index, tag, x, p


class Runner:
    """Runs the simulations of a fit, in ``jobs`` processes (forked from this one, so each
    has the same physics module and logs) or here with ``jobs = 1``."""

    def __init__(self, physics, logs, jobs: int = 1):
        self.physics = physics
        self.inputs = [(log.v + 0.0, log.load + 0.0, steady_dt(log)) for log in logs]
        self.jobs = max(1, int(jobs))
        self._pool = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(cancel_futures=True)
            self._pool = None

    def _executor(self):
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        if self._pool is None:
            _WORK.update(physics=self.physics, logs=self.inputs)
            self._pool = ProcessPoolExecutor(self.jobs,
                                             mp_context=multiprocessing.get_context("fork"))
        return self._pool

    def map(self, tasks) -> list:
        """``[(index, tag, x, p)]`` of ``tasks`` ``[(log index, tag, params, state0, load
        offset)]``, in their order (``x`` None and ``p`` the refusal's text for a refused
        one)."""
        import multiprocessing

        tasks = list(tasks)
        if self.jobs == 1 or len(tasks) < 2 or "fork" not in \
                multiprocessing.get_all_start_methods():
            _WORK.update(physics=self.physics, logs=self.inputs)
            return [_run(task) for task in tasks]
        return list(self._executor().map(_run, tasks, chunksize=1))
