"""A system of FMI 2.0 or 3.0 Co-Simulation components and the fixed-step master that runs it.

Works for any FMI 2.0 or 3.0 CS FMUs, in any mix: components are named instances (FMU path + start values),
connections join a Real output to a Real input (``"plant.x" -> "controller.x"``).

Timing and coupling convention (``h`` the communication step, ``t_k = t_0 + k*h``):

* Start values (including input start values, e.g. a scenario's initial ``x_ref``) are set
  right after instantiation, before initialisation, so a component initialises on them.
* Initialisation: every component enters initialization mode; they leave it in the reverse
  order they were added (the plant, then the controller), whatever the coupling order, each
  after its connected inputs were set from its sources' outputs (initialised sources give their
  initial outputs). So the controller starts from the plant's measured initial state, also
  when the plant steps first.
* Row 0 of the recording is ``t_0`` after initialisation.
* Step ``k`` (from ``t_k`` to ``t_k+1``): first the events at ``t_k`` apply (an event at ``t``
  acts before the doStep that starts at ``t``: a step "at t = 0" gives ``x_ref(0-)`` at
  initialisation and ``x_ref(0+)`` over the first step), then

  - **Gauss-Seidel** (default), in coupling order, e.g. controller then plant: each component's
    inputs are set from the latest outputs - the controller's from the plant at ``t_k``, the
    plant's ``v`` from the controller's step just taken - then it does ``doStep(t_k, h)``;
  - **Jacobi**: every input is set from the outputs at ``t_k``, then every component steps.

  Then every output of every component (or those chosen with ``record``) is read into row
  ``k+1`` (time ``t_k+1 = t_0 + (k+1)*(t_end - t_0)/n``, not an accumulated sum).

With this project's controllers, ``controller.x_d`` in row ``k+1`` is the reference at
``t_k+1`` (aligned with ``plant.x`` there), ``controller.v`` the command held over step ``k``
and ``controller.e`` the error of the sample at ``t_k``.

Speed: value references are resolved once; connected inputs go through one preallocated ctypes
buffer per component (one ``fmi2SetReal`` a step), scenario inputs are set only at the steps
where they change, and outputs are read by one ``fmi2GetReal`` straight into the preallocated
numpy recording. The steps run in :mod:`orchestrator.master.stepping`: in C between events when
its compiled loop is built (the FMUs' functions called directly, under a microsecond a step
for the master), else in Python (a few microseconds a step); same calls, same results.
"""
from __future__ import annotations

import ctypes
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Mapping

from orchestrator.master import stepping
from orchestrator.master.fmi import CosimError, Fmu, check_finite, close_matches, is_real
from orchestrator.master.results import Result

COUPLINGS = ("gauss-seidel", "jacobi")
#: more communication steps than this in one run is a typo (1e9 steps take days), refused
MAX_STEPS = 1e9
#: the project's closed loop: the plant's measured outputs (fmu_plant.sensors; ideal by
#: default) -> controller inputs, and the command back
AGC_WIRING = (("plant.x_m", "controller.x"), ("plant.xdot_m", "controller.xdot"),
              ("plant.p_L_m", "controller.p_L"), ("controller.v", "plant.v"))


@dataclass
class Component:
    """A named instance of the FMU at ``path`` with ``start_values`` ({variable: value})."""

    name: str
    path: Path
    start_values: dict = field(default_factory=dict)


def split_name(qualified: str) -> tuple[str, str]:
    """``"plant.x"`` -> ``("plant", "x")`` (the variable may contain dots)."""
    instance, dot, variable = str(qualified).partition(".")
    if not dot or not instance or not variable:
        raise CosimError(f"{qualified!r} is not of the form INSTANCE.VARIABLE")
    return instance, variable


def require_component(instance: str, components, context: str = "") -> None:
    """Refuse an ``instance`` that is not among ``components``, naming the close matches."""
    if instance not in components:
        prefix = f"{context}: " if context else ""
        raise CosimError(f"{prefix}no component {instance!r}{close_matches(instance, components)}")


def check_grid(stop_time: float, step_size: float, start_time: float = 0.0) -> int:
    """The number of steps of ``step_size`` from ``start_time`` to ``stop_time``.

    Raises CosimError when the step is not a positive finite number or does not divide the
    interval (to a relative tolerance of 1e-6 of a step).
    """
    h = check_finite("step size", step_size)
    if h <= 0.0:
        raise CosimError(f"step size = {h!r} must be > 0")
    span = check_finite("stop time", stop_time) - check_finite("start time", start_time)
    if span <= 0.0:
        raise CosimError(f"stop time {stop_time!r} must be after start time {start_time!r}")
    steps = span / h
    if not steps <= MAX_STEPS:
        raise CosimError(f"{steps:.3g} steps of {h!r} s to {stop_time!r} s: more than the "
                         f"{MAX_STEPS:.0e} a run may take")
    n = round(steps)
    if n < 1 or abs(n * h - span) > 1e-6 * h:
        raise CosimError(f"step size {h!r} does not divide the run length {span!r} "
                         f"({span / h:.6g} steps)")
    return n


class System:
    """Named components and connections; :meth:`run` simulates them with a fixed step."""

    def __init__(self):
        self.components: dict[str, Component] = {}
        self.connections: list[tuple[str, str]] = []

    def add_component(self, name: str, path, start_values: Mapping | None = None) -> Component:
        if not name or "." in name:
            raise CosimError(f"component name {name!r} must be non-empty and without dots")
        if name in self.components:
            raise CosimError(f"component {name!r} already exists")
        component = Component(name, Path(path), dict(start_values or {}))
        self.components[name] = component
        return component

    def connect(self, source: str, target: str) -> None:
        """Connect the output ``source`` (``"a.y"``) to the input ``target`` (``"b.u"``)."""
        for qualified in (source, target):
            require_component(split_name(qualified)[0], self.components,
                              f"connection {source} -> {target}")
        if any(t == target for _, t in self.connections):
            raise CosimError(f"input {target} is already connected")
        self.connections.append((source, target))

    def set_start(self, qualified: str, value) -> None:
        """Set the start value ``"instance.variable"`` (checked against the FMU when run)."""
        instance, variable = split_name(qualified)
        require_component(instance, self.components)
        self.components[instance].start_values[variable] = value

    def run(self, stop_time: float, step_size: float, *, start_time: float = 0.0,
            inputs: Mapping[str, float] | None = None, events=(),
            input_functions: Mapping[str, Callable[[float], float]] | None = None,
            order=None, coupling: str = "gauss-seidel", progress: bool | None = None,
            record=None, instances: Mapping[str, Fmu] | None = None,
            meta: dict | None = None) -> Result:
        """Simulate from ``start_time`` to ``stop_time``; the recording of every output.

        Parameters
        ----------
        stop_time, step_size : float
            End time and communication step, s; the step must divide the run.
        inputs : mapping, optional
            Initial values of unconnected inputs, ``{"controller.x_ref": 0.0}``, set as start
            values before initialisation.
        events : iterable of (time, "instance.input", value)
            Timed changes of unconnected inputs; one at ``t`` applies before the step from ``t``.
        input_functions : mapping, optional
            ``{"plant.F_load": f}``: the input is set to ``f(t_k)`` before each step.
        order : sequence of str, optional
            Coupling order of the components; default: the order they were added.
        coupling : {"gauss-seidel", "jacobi"}
        progress : bool, optional
            Draw a progress bar on stderr once a run takes over a second; default: when stderr
            is a terminal.
        record : iterable of "instance.output", optional
            Record only these outputs (and the connected ones); default: every output. Each
            recorded output costs a little in ``fmi2GetReal``: sweeps may want fewer.
        instances : mapping of name -> Fmu, optional
            Already instantiated (fresh or ``fmi2Reset``) instances to run instead of loading
            the components' FMUs; the caller owns them: they are terminated, not freed.
        """
        n = check_grid(stop_time, step_size, start_time)
        h = float(step_size)
        if coupling not in COUPLINGS:
            raise CosimError(f"coupling {coupling!r} is not one of {', '.join(COUPLINGS)}")
        order = list(order or self.components)
        if sorted(order) != sorted(self.components):
            raise CosimError(f"order {order} must name each component once: "
                             f"{', '.join(self.components)}")
        if not self.components:
            raise CosimError("the system has no components")
        if progress is None:
            progress = sys.stderr.isatty()
        lent = dict(instances or {})
        unknown = set(lent) - set(self.components)
        if unknown:
            raise CosimError(f"instances {sorted(unknown)} are not components of the system")
        loop = stepping.choice()  # before loading anything: a bad AGC_COSIM_MASTER_LOOP
        fmus: dict[str, Fmu] = {}
        try:
            for name in order:
                fmus[name] = lent.get(name) or Fmu(self.components[name].path, name)
            plan = _Plan(self, fmus, order, dict(inputs or {}), list(events),
                         dict(input_functions or {}), start_time, h, n, record)
            plan.span = float(stop_time) - float(start_time)
            plan.initialise(start_time, stop_time)
            data = stepping.run(plan, coupling == "jacobi", progress, loop)
            for fmu in fmus.values():
                fmu.terminate()
        finally:
            for name, fmu in fmus.items():
                if name not in lent:
                    fmu.close()
        info = dict(stop_time=stop_time, step_size=h, coupling=coupling, order=order,
                    master_loop=loop)
        info.update(meta or {})
        return Result(plan.columns, data, info)


class _Port:
    """The preallocated inputs of one component: ``names`` set from ``buffer`` in one call."""

    def __init__(self, fmu: Fmu, names: list[str]):
        self.names = names
        self.n = len(names)
        self.buffer = (ctypes.c_double * max(self.n, 1))()
        self.address = ctypes.addressof(self.buffer)
        self.vr = fmu.value_references(names)
        for j, var in enumerate(names):
            self.buffer[j] = float(fmu.variable(var).start or 0.0)


class _Plan:
    """Resolved value references, buffers and events of one run (built once, then looped).

    Per component: the recorded outputs (a contiguous block of columns, read in one call), the
    connected inputs (set every step in one call) and the externally driven inputs (set in one
    call, only at the steps where an event or an input function changes them).
    """

    def __init__(self, system, fmus, order, inputs, events, functions, t0, h, n, record):
        self.fmus, self.order, self.t0, self.h, self.n = fmus, order, t0, h, n
        self.system, self.inputs = system, inputs
        self.span = n * h
        rank = {name: i for i, name in enumerate(order)}
        for source, target in system.connections:
            _require(fmus[split_name(source)[0]], split_name(source)[1], "output",
                     f"connection {source} -> {target}")
            _require(fmus[split_name(target)[0]], split_name(target)[1], "input",
                     f"connection {source} -> {target}")
        wanted = set(record) if record is not None else None
        if wanted is not None:
            for qualified in wanted:
                inst, var = split_name(qualified)
                require_component(inst, fmus, f"record {qualified}")
                _require(fmus[inst], var, "output", f"record {qualified}")
            wanted |= {source for source, _ in system.connections}
        # Recording layout: time, then each component's outputs, in coupling order.
        self.columns, self.outputs, self.out_offset = ["time"], {}, {}
        for name in order:
            outs = [v for v in fmus[name].names("output")
                    if wanted is None or f"{name}.{v}" in wanted]
            self.outputs[name], self.out_offset[name] = outs, len(self.columns)
            self.columns += [f"{name}.{v}" for v in outs]
        col = {c: i for i, c in enumerate(self.columns)}
        # Connected inputs: (buffer index, source column, source stepped earlier this step).
        self.links = {name: [] for name in order}
        self.linked = {name: _Port(fmus[name], [split_name(t)[1] for _, t in system.connections
                                                if split_name(t)[0] == name]) for name in order}
        for source, target in system.connections:
            t_inst, t_var = split_name(target)
            j = self.linked[t_inst].names.index(t_var)
            self.links[t_inst].append((j, col[source], rank[split_name(source)[0]] < rank[t_inst]))
        connected = {t for _, t in system.connections}
        driven = sorted(set(inputs) | {e[1] for e in events} | set(functions))
        for qualified in driven:
            inst, var = split_name(qualified)
            require_component(inst, fmus, f"input {qualified}")
            _require(fmus[inst], var, "input", f"scenario input {qualified}")
            if qualified in connected:
                raise CosimError(f"input {qualified} is connected; a scenario cannot drive it")
        self.external = {name: _Port(fmus[name], [split_name(q)[1] for q in driven
                                                  if split_name(q)[0] == name])
                         for name in order}
        self.index = {q: (split_name(q)[0], self.external[split_name(q)[0]].names.index(
            split_name(q)[1])) for q in driven}
        for qualified, value in inputs.items():
            inst, j = self.index[qualified]
            self.external[inst].buffer[j] = check_finite(qualified, value)
        self.events = {}                              # step index -> [(inst, j, value)]
        for t, qualified, value in events:
            k = max(0, math.ceil((check_finite("event time", t) - t0) / h - 1e-6))
            self.events.setdefault(k, []).append((*self.index[qualified],
                                                  check_finite(qualified, value)))
        self.functions = [(*self.index[q], f) for q, f in functions.items()]

    def initialise(self, t0, stop_time):
        errors_before = {name: fmu.errors_logged for name, fmu in self.fmus.items()}
        for name in self.order:
            fmu = self.fmus[name]
            for var, value in self.system.components[name].start_values.items():
                fmu.set(var, value)
            for qualified, value in self.inputs.items():
                inst, var = split_name(qualified)
                if inst == name:
                    fmu.set(var, value)
            fmu.setup(t0, stop_time)
        for name in reversed(list(self.system.components)):
            fmu = self.fmus[name]
            for source, target in self.system.connections:
                t_inst, t_var = split_name(target)
                if t_inst == name:
                    s_inst, s_var = split_name(source)
                    fmu.set(t_var, self.fmus[s_inst].get(s_var))
            fmu.exit_initialization()
            # a refused start value is only logged by the FMU (fmi2SetReal cannot fail in
            # pythonfmu): stop here, not steps later, and at the first FMU in the order they
            # initialise, the cause (an FMU with impossible parameters has NaN outputs, which
            # the FMUs initialised after it would refuse in turn)
            if fmu.errors_logged > errors_before[name]:
                reason = next((m for m in reversed(fmu.recent_log) if m.startswith("[Error]")),
                              "").removeprefix("[Error] ").splitlines()[:1]
                raise CosimError(f"{name}: the FMU refused its start values or initialisation"
                                 f"{': ' + reason[0] if reason else ''}; last log messages:\n"
                                 f"{fmu.log_tail()}")


def _require(fmu: Fmu, variable: str, causality: str, context: str) -> None:
    var = fmu.variables.get(variable)
    if var is None:
        raise CosimError(f"{context}: {fmu.name} has no variable {variable!r}"
                         f"{close_matches(variable, fmu.variables)}")
    if var.causality != causality or not is_real(var):
        raise CosimError(f"{context}: {fmu.name}.{variable} is a {var.causality} {var.type}, "
                         f"not a Real {causality}")


def agc_system(plant_fmu, controller_fmu, plant_start: Mapping | None = None,
               controller_start: Mapping | None = None) -> System:
    """The project's loop: ``controller`` then ``plant``, wired as :data:`AGC_WIRING`."""
    system = System()
    system.add_component("controller", controller_fmu, controller_start)
    system.add_component("plant", plant_fmu, plant_start)
    for source, target in AGC_WIRING:
        system.connect(source, target)
    return system
