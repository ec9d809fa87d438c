"""Scenarios as data: one small JSON file each in ``orchestrator/scenarios/`` (like OSP's).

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
from dataclasses import dataclass, field
from pathlib import Path

from orchestrator.fmi import CosimError, check_finite, close_matches
from orchestrator.system import System, require_component, split_name

SCENARIO_DIR = Path(__file__).resolve().parent / "scenarios"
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
    def from_dict(cls, name: str, data: dict) -> "Scenario":
        unknown = set(data) - KEYS
        if unknown:
            raise CosimError(f"scenario {name}: unknown keys {', '.join(sorted(unknown))} "
                             f"(known: {', '.join(sorted(KEYS))})")
        try:
            events = [Event(check_finite(f"scenario {name}: event time", e["time"]),
                            str(e["variable"]), check_finite(f"scenario {name}: {e['variable']}",
                                                             e["value"]))
                      for e in data.get("events", [])]
            scenario = cls(name=name, description=str(data.get("description", "")),
                           stop_time=check_finite(f"scenario {name}: stop_time", data["stop_time"]),
                           step_size=check_finite(f"scenario {name}: step_size",
                                                  data.get("step_size", 1e-3)),
                           start_values={str(k): dict(v) for k, v in
                                         data.get("start_values", {}).items()},
                           inputs={str(k): check_finite(f"scenario {name}: {k}", v)
                                   for k, v in data.get("inputs", {}).items()},
                           events=sorted(events, key=lambda e: e.time),
                           sensors=data.get("sensors"),
                           sines={str(w["variable"]): (
                               check_finite(f"scenario {name}: amplitude", w["amplitude"]),
                               check_finite(f"scenario {name}: frequency", w["frequency"]))
                               for w in data.get("sines", [])})
        except (KeyError, TypeError, AttributeError) as error:
            raise CosimError(f"scenario {name}: malformed ({error!r})") from error
        for qualified in list(scenario.inputs) + [e.variable for e in scenario.events]:
            split_name(qualified)
        if scenario.sensors is not None:
            from fmu_plant.sensors import SENSOR_SETS

            if scenario.sensors not in SENSOR_SETS:
                raise CosimError(f"scenario {name}: sensors {scenario.sensors!r} is not one of "
                                 f"{', '.join(SENSOR_SETS)}")
        return scenario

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

    def run(self, system: System, step_size: float | None = None,
            stop_time: float | None = None, **options):
        """Run ``system`` through this scenario; the :class:`~orchestrator.results.Result`.

        Start values already set on the system's components (``--set``) take precedence over
        the scenario's; ``step_size`` and ``stop_time`` override the scenario's.
        """
        for instance, values in self.start_values.items():
            require_component(instance, system.components, f"scenario {self.name}")
            for variable, value in values.items():  # values set on the system win
                system.components[instance].start_values.setdefault(variable, value)
        meta = dict(scenario=self.name, **options.pop("meta", {}))
        if self.sines:
            options.setdefault("input_functions", {}).update(
                {variable: _sine(a, f) for variable, (a, f) in self.sines.items()})
        return system.run(stop_time if stop_time is not None else self.stop_time,
                          step_size if step_size is not None else self.step_size,
                          inputs=self.inputs,
                          events=[(e.time, e.variable, e.value) for e in self.events],
                          meta=meta, **options)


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
    except json.JSONDecodeError as error:
        raise CosimError(f"scenario file {path}: invalid JSON ({error})") from error
    return Scenario.from_dict(path.stem, data)


def all_scenarios() -> list[Scenario]:
    return [load(name) for name in scenario_names()]
