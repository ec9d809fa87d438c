"""The one validation of an experiment that ``run``, ``compare`` and ``export-ssp`` share.

Two stages, so that a typo fails before anything is built:

* :func:`check_static` (no FMU needed): the ``--set`` syntax, the scenario file, the step size
  against the stop time (:func:`~orchestrator.master.system.check_grid`) and the scenario's event times
  against the stop time actually run;
* :func:`check_against_fmus`, once the FMUs exist: every ``--set`` and scenario start value
  names a parameter or an input of its FMU (an output or a local is refused: the FMU would
  only log it and the run would go on), lies within the modelDescription's ``min``/``max``, and
  passes the model's own parameter validation when the FMU is one of this project's (the same
  :meth:`validate` the FMU runs at initialisation, e.g. ``m_c <= 0`` or ``F_s < F_c``); every
  scenario input and event names an input.

Each failure is one :class:`~orchestrator.master.fmi.CosimError` line.
"""
from __future__ import annotations

import functools
import importlib.util
import logging
import math
from pathlib import Path

from orchestrator.master.fmi import CosimError, check_finite, close_matches, read_description
from orchestrator.master.system import check_grid, split_name

log = logging.getLogger(__name__)
SETTABLE = ("parameter", "input")


def parse_set(items, instances=("plant", "controller")) -> dict[str, dict[str, float]]:
    """``["plant.F_c=3250", ...]`` -> ``{"plant": {"F_c": 3250.0}}``."""
    out: dict[str, dict] = {}
    for item in items or ():
        name, eq, text = str(item).partition("=")
        instance, dot, variable = name.strip().partition(".")
        if not eq or not dot or not instance or not variable:
            raise CosimError(f"--set {item!r}: expected INSTANCE.NAME=VALUE")
        if instance not in instances:
            raise CosimError(f"--set {item!r}: no instance {instance!r}"
                             f"{close_matches(instance, instances)} "
                             f"(instances: {', '.join(instances)})")
        try:
            value = float(text)
        except ValueError:
            raise CosimError(f"--set {item!r}: {text!r} is not a number") from None
        if not math.isfinite(value):
            raise CosimError(f"--set {item!r}: {text!r} is not finite")
        out.setdefault(instance, {})[variable] = value
    return out


def check_static(scenario, step: float | None, stop_time: float | None) -> tuple[float, float]:
    """``(stop_time, step)`` actually run: the scenario's unless overridden, checked."""
    stop = scenario.stop_time if stop_time is None else check_finite("--stop-time", stop_time)
    h = scenario.step_size if step is None else check_finite("--step", step)
    check_grid(stop, h)
    for event in scenario.events:
        if not 0.0 <= event.time <= stop:
            raise CosimError(f"scenario {scenario.name}: event {event.variable} at "
                             f"t = {event.time:g} s lies outside the run [0, {stop:g}] s")
    return stop, h


@functools.lru_cache(maxsize=None)
def _project_slave(model_identifier: str):
    """This project's slave class for ``model_identifier`` (None for another FMU)."""
    from orchestrator import build
    from fmu_common.slave import GuardedSlave

    if model_identifier not in build.FMUS:
        return None
    script = build.ROOT / build.FMUS[model_identifier][0]
    spec = importlib.util.spec_from_file_location(f"_checked_{model_identifier}", script)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    classes = [c for c in vars(module).values() if isinstance(c, type)
               and issubclass(c, GuardedSlave) and c.__module__ == module.__name__]
    return classes[0] if classes else None


def model_problems(model_identifier: str, values: dict) -> list[str]:
    """The project's own parameter validation of ``values`` for that FMU ([] if not ours)."""
    try:
        cls = _project_slave(model_identifier)
    except Exception as error:  # noqa: BLE001 - a broken source tree must not hide the run
        log.info("no parameter validation for %s: %s", model_identifier, error)
        return []
    if cls is None:
        return []
    slave = cls(instance_name="check")   # controllers list their parameters per instance
    names = {spec.name for spec in slave.PARAMETERS}
    for name, value in values.items():
        if name in names:
            setattr(slave, name, float(value))
    return slave.validate()


def check_start_values(instance: str, path, sources: dict) -> None:
    """Refuse start values the FMU at ``path`` would not take; ``sources`` maps where they come
    from (``"--set"``, ``"scenario step-up"``) to ``{name: value}``, later ones winning."""
    description = read_description(path, instance)
    variables = {v.name: v for v in description.modelVariables}
    merged = {}
    for origin, values in sources.items():
        for name, value in values.items():
            var = variables.get(name)
            if var is None:
                raise CosimError(f"{origin} {instance}.{name}: {instance} has no variable "
                                 f"{name!r}{close_matches(name, variables)}")
            if var.causality not in SETTABLE or var.variability == "constant":
                raise CosimError(f"{origin} {instance}.{name}: {name} is a {var.variability} "
                                 f"{var.causality}, not a parameter or an input: it cannot be set")
            value = check_finite(f"{origin} {instance}.{name}", value)
            low, high = (float(b) if b not in (None, "") else None
                         for b in (getattr(var, "min", None), getattr(var, "max", None)))
            if (low is not None and value < low) or (high is not None and value > high):
                raise CosimError(f"{origin} {instance}.{name} = {value:g} is outside its range "
                                 f"[{'-inf' if low is None else f'{low:g}'}, "
                                 f"{'inf' if high is None else f'{high:g}'}]")
            merged[name] = value
    problems = model_problems(description.coSimulation.modelIdentifier, merged)
    if problems:
        raise CosimError(f"{' / '.join(o for o, v in sources.items() if v) or 'start values'} "
                         f"on {instance}: {'; '.join(problems)}")


def check_inputs(scenario, components: dict) -> None:
    """Every scenario input and event names a Real input of its component's FMU."""
    for qualified in list(scenario.inputs) + [e.variable for e in scenario.events]:
        instance, name = split_name(qualified)
        if instance not in components:
            raise CosimError(f"scenario {scenario.name}: no component {instance!r}"
                             f"{close_matches(instance, components)}")
        variables = {v.name: v for v in
                     read_description(components[instance], instance).modelVariables}
        var = variables.get(name)
        if var is None:
            raise CosimError(f"scenario {scenario.name}: {instance} has no variable {name!r}"
                             f"{close_matches(name, variables)}")
        if var.causality != "input":
            raise CosimError(f"scenario {scenario.name}: {qualified} is a {var.causality}, "
                             "not an input: a scenario drives inputs only")


def check_against_fmus(system, scenario=None) -> None:
    """The FMU-side checks of ``system``'s start values and of ``scenario`` (see the module)."""
    paths = {name: c.path for name, c in system.components.items()}
    if scenario is not None:
        for instance in scenario.start_values:
            if instance not in paths:
                raise CosimError(f"scenario {scenario.name}: no component {instance!r}"
                                 f"{close_matches(instance, paths)}")
    for name, component in system.components.items():
        sources = {}
        if scenario is not None:
            sources[f"scenario {scenario.name}"] = scenario.start_values.get(name, {})
        sources["--set"] = component.start_values
        check_start_values(name, component.path, sources)
    if scenario is not None:
        check_inputs(scenario, paths)


def output_path(path, suffix: str) -> Path:
    """``path`` as a file to write: not a folder, with ``suffix``, its folder creatable."""
    path = Path(path)
    if path.is_dir():
        raise CosimError(f"--output {path}: is a folder; name the {suffix} file to write")
    if path.suffix != suffix:
        raise CosimError(f"--output {path}: expected a {suffix} file name")
    return path


def loop_rate(model_identifier: str, values: dict) -> tuple[float, str] | None:
    """``(rate in 1/s, how it was found)``: the fastest rate the controller's gains ask of the
    sampled loop, for this project's controllers (None for any other FMU).

    Backstepping (traditional, and the adaptive controller's full-state law, ``state_feedback
    = 1``): each step's convergence rate k1, k2, k3 is a pole of the error dynamics, so the
    largest is the rate the loop must be sampled against. PID and the adaptive controller's
    default (feedforward along the reference with position feedback): the crossover
    Kp D_p K_m / A_c (the pump's velocity per volt times the position gain).
    """
    try:
        cls = _project_slave(model_identifier)
    except Exception:  # noqa: BLE001
        return None
    if cls is None:
        return None
    p = {spec.name: spec.start for spec in cls(instance_name="check").PARAMETERS}
    p.update(values)
    if all(k in p for k in ("k1", "k2", "k3")) and p.get("state_feedback", 1.0) != 0.0:
        name = max(("k1", "k2", "k3"), key=lambda k: p[k])
        return float(p[name]), f"{name} = {p[name]:g} 1/s"
    if all(k in p for k in ("Kp", "D_p", "K_m", "A_c")):
        rate = p["Kp"] * p["D_p"] * p["K_m"] / p["A_c"]
        return float(rate), f"crossover Kp D_p K_m / A_c = {rate:.3g} 1/s"
    return None


def step_warning(system, step: float, controller: str = "controller") -> str | None:
    """A warning when ``step`` is longer than ``1 / rate`` of :func:`loop_rate`: the sampled
    loop is then no longer the continuous design the gains were derived for."""
    component = system.components.get(controller)
    if component is None:
        return None
    description = read_description(component.path, controller)
    found = loop_rate(description.coSimulation.modelIdentifier, component.start_values)
    if found is None or not found[0] > 0 or step * found[0] <= 1.0:
        return None
    rate, how = found
    return (f"the communication step {step:g} s is longer than {controller} "
            f"({description.modelName}) was designed for: {how} asks for a step below "
            f"{1 / rate:.3g} s; expect a degraded or oscillating loop")
