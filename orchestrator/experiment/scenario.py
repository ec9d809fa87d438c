"""Scenarios as data: one small JSON file each in ``orchestrator/data/scenarios/`` (like OSP's).

A scenario file holds::

    {"description": "one line",
     "stop_time": 3.0, "step_size": 0.001,
     "start_values": {"plant": {"x_start": 0.0005}},          # per instance, before init
     "inputs": {"controller.x_ref": 0.0005},                  # input values before init
     "events": [{"time": 0.0, "variable": "controller.x_ref", "value": 0.0}],
     "sensors": "realistic",                                  # optional, default ideal
     "sines": [{"variable": "controller.x_ref", "amplitude": 2e-4, "frequency": 2.0}]}

``sines`` (optional) drive an input with ``amplitude sin(2 pi frequency t)`` [SI, Hz], set
before every step (System.run's ``input_functions``), instead of events.

Input values apply before initialisation (the controller's prefilter starts at rest on them);
an event at ``t`` applies before the doStep that starts at ``t``, so a step at ``t = 0`` is
``x_ref(0-)`` = the initial input and ``x_ref(0+)`` = the event's value.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, replace
from pathlib import Path

from orchestrator.master.fmi import CosimError, check_finite, close_matches
from orchestrator.master.system import System, check_grid, require_component, split_name

SCENARIO_DIR = Path(__file__).resolve().parents[1] / "data" / "scenarios"
KEYS = {"description", "stop_time", "step_size", "start_values", "inputs", "events", "sensors",
        "sines"}


@dataclass
class Event:
    """At ``time``, set the input ``variable`` (``"instance.name"``) to ``value``."""

    time: float
    variable: str
    value: float


@dataclass
class Scenario:
    name: str
    description: str
    stop_time: float
    step_size: float
    start_values: dict = field(default_factory=dict)
    inputs: dict = field(default_factory=dict)
    events: list = field(default_factory=list)
    sensors: str | None = None     # a set of fmu_plant.sensors.SENSOR_SETS; None: ideal
    sines: dict = field(default_factory=dict)     # {variable: (amplitude, frequency [Hz])}

    @classmethod
    def from_dict(cls, name: str, data) -> "Scenario":
        """The scenario ``name`` from its parsed JSON ``data``; a CosimError naming the first
        problem (wrong shape, a missing or non-finite number, an event outside the run)."""
        where = f"scenario {name}"
        if not isinstance(data, dict):
            raise CosimError(f"{where}: the top level must be a JSON object, not "
                             f"{_json_type(data)}")
        unknown = set(data) - KEYS
        if unknown:
            raise CosimError(f"{where}: unknown keys {', '.join(sorted(map(repr, unknown)))} "
                             f"(known: {', '.join(sorted(KEYS))})")
        if "stop_time" not in data:
            raise CosimError(f"{where}: stop_time is missing")
        stop_time = check_finite(f"{where}: stop_time", data["stop_time"])
        step_size = check_finite(f"{where}: step_size", data.get("step_size", 1e-3))
        try:
            check_grid(stop_time, step_size)  # positive, and the step divides the run
        except CosimError as error:
            raise CosimError(f"{where}: {error}") from None
        start_values = _mapping(data.get("start_values", {}), f"{where}: start_values")
        for instance, values in start_values.items():
            values = _mapping(values, f"{where}: start_values.{instance}")
            start_values[instance] = {str(k): check_finite(f"{where}: {instance}.{k}", v)
                                      for k, v in values.items()}
        inputs = {str(k): check_finite(f"{where}: {k}", v) for k, v in
                  _mapping(data.get("inputs", {}), f"{where}: inputs").items()}
        raw_events = data.get("events", [])
        if not isinstance(raw_events, list):
            raise CosimError(f"{where}: events must be a list, not {_json_type(raw_events)}")
        events = []
        for k, e in enumerate(raw_events):
            if not isinstance(e, dict) or set(e) != {"time", "variable", "value"}:
                raise CosimError(f"{where}: event {k} must be an object with exactly time, "
                                 f"variable and value; got {json.dumps(e)[:80]}")
            time = check_finite(f"{where}: event {k} time", e["time"])
            if not 0.0 <= time <= stop_time:
                raise CosimError(f"{where}: event {k} at t = {time:g} s lies outside the run "
                                 f"[0, {stop_time:g}] s")
            events.append(Event(time, str(e["variable"]),
                                check_finite(f"{where}: event {k} value", e["value"])))
        for qualified in list(inputs) + [e.variable for e in events] + [
                f"{i}.{v}" for i, values in start_values.items() for v in values]:
            if not qualified.isprintable() or any(c.isspace() for c in qualified):
                raise CosimError(f"{where}: {qualified!r} is not a variable name")
            try:
                split_name(qualified)
            except CosimError as error:
                raise CosimError(f"{where}: {error}") from None
        sensors = data.get("sensors")
        if sensors is not None:
            from fmu_plant.sensors import SENSOR_SETS

            if sensors not in SENSOR_SETS:
                raise CosimError(f"{where}: sensors {sensors!r} is not one of "
                                 f"{', '.join(SENSOR_SETS)}")
        raw_sines = data.get("sines", [])
        if not isinstance(raw_sines, list):
            raise CosimError(f"{where}: sines must be a list, not {_json_type(raw_sines)}")
        sines = {}
        for k, w in enumerate(raw_sines):
            if not isinstance(w, dict) or set(w) != {"variable", "amplitude", "frequency"}:
                raise CosimError(f"{where}: sine {k} must be an object with exactly variable, "
                                 f"amplitude and frequency; got {json.dumps(w)[:80]}")
            sines[str(w["variable"])] = (check_finite(f"{where}: sine {k} amplitude",
                                                      w["amplitude"]),
                                         check_finite(f"{where}: sine {k} frequency",
                                                      w["frequency"]))
        for qualified in sines:
            split_name(qualified)
        return cls(name=name, description=str(data.get("description", "")),
                   stop_time=stop_time, step_size=step_size, start_values=start_values,
                   inputs=inputs, events=sorted(events, key=lambda e: e.time),
                   sensors=sensors, sines=sines)

    def value_at(self, variable: str, t):
        """The scenario's value of ``variable`` at the times ``t`` (after the events at t)."""
        import numpy as np

        t = np.asarray(t, dtype=float)
        if variable in self.sines:
            amplitude, frequency = self.sines[variable]
            return amplitude * np.sin(2.0 * np.pi * frequency * t)
        out = np.full(t.shape, self.inputs.get(variable, math.nan))
        for event in self.events:
            if event.variable == variable:
                out[t >= event.time - 1e-9] = event.value
        return out

    def event_times(self, variable: str) -> list[float]:
        return [e.time for e in self.events if e.variable == variable]

    def configured(self, system: System) -> System:
        """A copy of ``system`` with this scenario's start values added; ``system`` itself is
        left as it was, so the next scenario run on it starts from its own values."""
        for instance in self.start_values:
            require_component(instance, system.components, f"scenario {self.name}")
        copy = System()
        copy.components = {
            name: replace(c, start_values={**self.start_values.get(name, {}), **c.start_values})
            for name, c in system.components.items()}
        copy.connections = list(system.connections)
        return copy

    def run(self, system: System, step_size: float | None = None,
            stop_time: float | None = None, **options):
        """Run ``system`` through this scenario; the :class:`~orchestrator.master.results.Result`.

        Start values already set on the system's components (``--set``) take precedence over
        the scenario's; ``step_size`` and ``stop_time`` override the scenario's.
        """
        system = self.configured(system)
        meta = dict(scenario=self.name, **options.pop("meta", {}))
        if self.sines:
            options.setdefault("input_functions", {}).update(
                {variable: _sine(a, f) for variable, (a, f) in self.sines.items()})
        return system.run(stop_time if stop_time is not None else self.stop_time,
                          step_size if step_size is not None else self.step_size,
                          inputs=self.inputs,
                          events=[(e.time, e.variable, e.value) for e in self.events],
                          meta=meta, **options)


def _json_type(value) -> str:
    return {dict: "an object", list: "a list", str: "a string", bool: "a boolean",
            type(None): "null"}.get(type(value), "a number")


def _mapping(value, where: str) -> dict:
    if not isinstance(value, dict):
        raise CosimError(f"{where} must be an object, not {_json_type(value)}")
    return dict(value)


def _sine(amplitude: float, frequency: float):
    return lambda t: amplitude * math.sin(2.0 * math.pi * frequency * t)


def scenario_names() -> list[str]:
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.json"))


def load(name_or_path) -> Scenario:
    """The scenario called ``name_or_path`` (a file of :data:`SCENARIO_DIR`) or at that path."""
    path = Path(name_or_path)
    if path.suffix != ".json" or not path.is_file():
        path = SCENARIO_DIR / f"{name_or_path}.json"
    if not path.is_file():
        raise CosimError(f"unknown scenario {str(name_or_path)!r}"
                         f"{close_matches(str(name_or_path), scenario_names())}; "
                         f"known: {', '.join(scenario_names())}")
    try:
        data = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise CosimError(f"scenario file {path}: invalid JSON ({error})") from error
    except OSError as error:
        raise CosimError(f"scenario file {path}: cannot read it ({error})") from error
    return Scenario.from_dict(path.stem, data)


def all_scenarios() -> list[Scenario]:
    return [load(name) for name in scenario_names()]
