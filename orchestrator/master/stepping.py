"""The master's stepping loop: the compiled one (:mod:`orchestrator.master._stepper`) or its Python
reference, the same FMI calls in the same order either way.

:class:`~orchestrator.master.system.System` resolves a run into a plan (value references, buffers,
events) and hands it to :func:`run`. Per step ``k``: the events at ``t_k`` and the input
functions set the scenario inputs of the components they touch (one ``SetReal`` each), then
each component in coupling order gets its connected inputs (one ``SetReal``), does ``DoStep``
and has its outputs read into row ``k + 1`` (one ``GetReal``); in Jacobi every connected input
is taken from row ``k`` before anyone steps.

The Python loop calls the FMUs through ctypes: about 0.5 us of argument conversion a call, and
the GIL released and taken back by a pythonfmu binary each time. The compiled loop runs the
steps between two events in C through the FMUs' own function pointers (``pip install`` builds
it when a C compiler is there; ``setup.py``). Which one runs: ``AGC_COSIM_MASTER_LOOP`` =
``auto`` (default: compiled when built), ``python`` or ``compiled`` (an error if not built);
:func:`describe` says which and why; a run records it as ``meta["master_loop"]``.
"""
from __future__ import annotations

import ctypes
import logging
import os
import sys

import numpy as np

from orchestrator.master.fmi import HOT_CALLS, CosimError, check_finite

try:
    from orchestrator.master import _stepper
    _WHY_NOT = ""
except ImportError as error:  # not built (no compiler at install, another Python): Python loop
    _stepper = None
    _WHY_NOT = f"{error}".splitlines()[0] if str(error) else type(error).__name__

log = logging.getLogger("orchestrator.master.stepping")


def _stale_warning() -> str:
    """A warning when the built loop is older than its source beside it (an editable install
    whose ``_stepper.pyx`` changed since ``pip install``), else ``""``."""
    built = getattr(_stepper, "__file__", None) or ""
    source = os.path.join(os.path.dirname(built), "_stepper.pyx")
    if built and os.path.isfile(source) and os.path.getmtime(source) > os.path.getmtime(built):
        return (f"{source} is newer than the compiled loop {os.path.basename(built)}: run "
                "pip install -e . again to rebuild it")
    return ""


#: the environment variable that chooses the loop, and its values
CHOICE_VARIABLE = "AGC_COSIM_MASTER_LOOP"
CHOICES = ("auto", "python", "compiled")
_STALE = _stale_warning() if _stepper is not None else ""
#: a progress bar update (and, compiled, one call into the loop) every this many steps at most
CHUNK = 512


def choice() -> str:
    """``"compiled"`` or ``"python"``: the loop the next run takes (:data:`CHOICE_VARIABLE`)."""
    wanted = os.environ.get(CHOICE_VARIABLE, "auto").strip().lower() or "auto"
    if wanted not in CHOICES:
        raise CosimError(f"{CHOICE_VARIABLE}={wanted!r} is not one of {', '.join(CHOICES)}")
    if wanted == "compiled" and _stepper is None:
        raise CosimError(f"{CHOICE_VARIABLE}=compiled, but the compiled loop is not built here "
                         f"({_WHY_NOT}); reinstall with a C compiler, or unset it")
    return "compiled" if wanted != "python" and _stepper is not None else "python"


def describe() -> str:
    """One line: which loop runs and why (``agc-cosim --version``, the benchmarks); a
    :class:`CosimError` where a run would raise one (a bad :data:`CHOICE_VARIABLE`)."""
    loop = choice()
    if _stepper is None:
        return f"{loop} (the compiled loop is not built: {_WHY_NOT})"
    path = os.path.basename(getattr(_stepper, "__file__", "") or "")
    stale = _stale_warning()
    return (f"{loop} ({CHOICE_VARIABLE}={os.environ.get(CHOICE_VARIABLE, 'auto')}; "
            f"compiled loop {path}{'; ' + stale if stale else ''})")


def run(plan, jacobi: bool, progress: bool, loop: str | None = None) -> np.ndarray:
    """The recording of ``plan`` (a ``system._Plan``) stepped to its end with ``loop``
    (``"compiled"`` or ``"python"``; default :func:`choice`)."""
    loop = loop or choice()
    global _STALE
    if loop == "compiled" and _STALE:  # once a process
        log.warning(_STALE)
        _STALE = ""
    log.debug("%d steps of %g s on the %s loop", plan.n, plan.h, loop)
    data = np.zeros((plan.n + 1, len(plan.columns)))
    # t_k = t0 + k*span/n, not an accumulated sum: 2502*5.0/5000 is exactly 2.502.
    data[:, 0] = plan.t0 + np.arange(plan.n + 1) * plan.span / plan.n
    units = [_Unit(plan, name, jacobi) for name in plan.order]
    for unit in units:
        unit.read_initial_outputs(data)
    bar = progress_bar(plan.n, enabled=True) if progress else None  # (System.run: on a terminal)
    (_compiled_loop if loop == "compiled" else _python_loop)(plan, units, data, jacobi, bar)
    if bar is not None:
        bar.close()
    return data


class _Unit:
    """One component of a run: its entry points, buffers and links."""

    def __init__(self, plan, name, jacobi):
        self.name, self.fmu = name, plan.fmus[name]
        self.set_real, self.do_step, self.get_real = self.fmu.fast_calls()
        self.out_vr = self.fmu.value_references(plan.outputs[name])
        self.n_out = len(plan.outputs[name])
        self.calls = HOT_CALLS[self.fmu.api]  # for messages
        self.out_column = plan.out_offset[name]
        self.linked, self.external = plan.linked[name], plan.external[name]
        # (buffer index, source column, 1 if from row k+1: the source stepped before, G-S)
        self.links = [(j, column, 1 if (after and not jacobi) else 0)
                      for j, column, after in plan.links[name]]

    def read_initial_outputs(self, data):
        if self.n_out and self.get_real(self.fmu.component, self.out_vr, self.n_out,
                                        data.ctypes.data + self.out_column * 8) > 1:
            raise CosimError(f"{self.name}: {self.calls[2]} of the initial outputs failed"
                             f"\n{self.fmu.log_tail()}")

    def set_external(self, t):
        external = self.external
        if self.set_real(self.fmu.component, external.vr, external.n, external.address) > 1:
            raise CosimError(f"{self.name}: setting {', '.join(external.names)} at "
                             f"t = {t:.9g} s failed\n{self.fmu.log_tail()}")

    def failure(self, call, status, t, h) -> CosimError:
        """The error of ``call`` (0 SetReal, 1 DoStep, 2 GetReal) at the step from ``t``."""
        fmu = self.fmu
        if call == 1:
            return fmu.step_error(status, t)
        if call == 0:
            return CosimError(f"{self.name}: {self.calls[0]} at t = {t:.9g} s failed\n"
                              f"{fmu.log_tail()}")
        return CosimError(f"{self.name}: {self.calls[2]} at t = {t + h:.9g} s failed\n"
                          f"{fmu.log_tail()}")


def _set_scenario_inputs(plan, units, k, t) -> None:
    """The events at step ``k`` and the input functions at ``t``, each touched component's
    scenario inputs set in one call, before any component steps."""
    touched = set()
    for inst, j, value in plan.events.get(k, ()):
        plan.external[inst].buffer[j] = value
        touched.add(inst)
    for inst, j, function in plan.functions:
        plan.external[inst].buffer[j] = check_finite(f"input function at t = {t}", function(t))
        touched.add(inst)
    for unit in units:
        if unit.name in touched:
            unit.set_external(t)


def _python_loop(plan, units, data, jacobi, bar) -> None:
    h, width = plan.h, data.shape[1]
    times = data[:, 0].tolist()
    base, row_bytes = data.ctypes.data, width * 8
    flat = memoryview(data.reshape(-1))
    events, functions = plan.events, plan.functions
    steps = [(u, u.fmu.component, u.set_real, u.do_step, u.get_real, u.linked.vr, u.linked.n,
              u.linked.address, u.linked.buffer, u.links, u.out_vr, u.n_out, u.out_column * 8)
             for u in units]
    for k in range(plan.n):
        t = times[k]
        if k in events or functions:
            _set_scenario_inputs(plan, units, k, t)
        row = k * width
        if jacobi:  # every input from the outputs at t_k, before anyone steps
            for step in steps:
                buf = step[8]
                for j, column, _ in step[9]:
                    buf[j] = flat[row + column]
        for (unit, c, set_real, do_step, get_real, in_vr, n_in, in_addr, buf, links, out_vr,
             n_out, out_off) in steps:
            if not jacobi:
                for j, column, after in links:
                    buf[j] = flat[row + after * width + column]
            if n_in and set_real(c, in_vr, n_in, in_addr) > 1:
                raise unit.failure(0, 2, t, h)
            status = do_step(c, t, h, 1)
            if status > 1:
                raise unit.failure(1, status, t, h)
            if n_out and get_real(c, out_vr, n_out, base + (k + 1) * row_bytes + out_off) > 1:
                raise unit.failure(2, 2, t, h)
        if bar is not None and not k & (CHUNK - 1):
            bar.update(k - bar.n)


def _compiled_loop(plan, units, data, jacobi, bar) -> None:
    """The steps between scenario inputs in :class:`orchestrator.master._stepper.Stepper`; the steps
    with events or input functions one at a time, after their inputs are set from Python."""
    address = ctypes.addressof
    specs = []
    for u in units:
        entry = u.fmu.entry_points()
        specs.append((u.fmu.component, entry["fmi3"], entry["hold_gil"], entry["set"],
                      entry["step"], entry["get"], address(u.linked.vr), u.linked.n,
                      u.linked.address, u.links, address(u.out_vr), u.n_out, u.out_column))
    stepper = _stepper.Stepper(specs, data.ctypes.data, data.shape[0], data.shape[1], plan.h,
                               jacobi, keep=(units, data))  # they own the arrays it points at
    n, times = plan.n, data[:, 0]
    stops = sorted(k for k in plan.events if k < n) if not plan.functions else range(n)
    k = 0
    for stop in [*stops, n]:
        while k < stop:  # up to the next scenario input, in chunks for the progress bar
            end = min(stop, (k // CHUNK + 1) * CHUNK)
            _check(stepper.run(k, end), units, times, plan.h)
            if bar is not None and not end & (CHUNK - 1):
                bar.update(end - bar.n)
            k = end
        if stop < n:  # the inputs of the step from t_stop, which the next chunk starts with
            _set_scenario_inputs(plan, units, stop, float(times[stop]))


def _check(result, units, times, h) -> None:
    if result is not None:
        k, index, call, status = result
        raise units[index].failure(call, status, float(times[k]), h)


def progress_bar(n: int, enabled: bool | None = None):
    """The bar of a run of ``n`` steps on stderr (tqdm), drawn once the run has taken a second,
    and only on a terminal unless ``enabled``; it leaves no line behind."""
    from tqdm.auto import tqdm

    return tqdm(total=n, unit="step", delay=1.0, leave=False, file=sys.stderr,
                disable=None if enabled is None else not enabled, dynamic_ncols=True)
