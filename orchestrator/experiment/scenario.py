"""Scenarios as data: one small JSON file each in ``orchestrator/data/scenarios/`` (like OSP's),
or the user's own file, given by its path wherever a name is.

Every scenario file names its ``kind`` (:data:`KINDS`; ``"loop"`` when it names none): a loop
scenario drives the plant and a position controller (this module); a ``"coil"`` runs a coil
through the roll stand (:mod:`orchestrator.mill.coil`). A loop scenario file holds::

    {"kind": "loop",                                          # optional
     "description": "one line",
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

The file is checked against :func:`schema` (:mod:`orchestrator.experiment.files`): every
mistake is one line, ``scenario my-run: events[0].time = -1.0 must be >= 0``.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field, replace

from orchestrator.experiment import files
from orchestrator.master.fmi import CosimError
from orchestrator.master.system import System, check_grid, require_component

FOLDER = "scenarios"
SCENARIO_DIR = files.DATA / FOLDER
#: the kinds of scenario file and what each runs (the ``kind`` key; a loop by default)
KINDS = {"loop": "plant + position controller", "coil": "a coil through the roll stand"}
#: an ``"instance.variable"`` name
NAME = {"type": "string", "pattern": r"^[^.\s]+\.\S+$",
        "description": "of the form INSTANCE.VARIABLE"}


@functools.lru_cache(maxsize=None)
def schema() -> dict:
    """The JSON Schema of a loop scenario file (module docstring)."""
    from fmu_plant.sensors import SENSOR_SETS

    number = files.number
    return files.strict({
        "kind": {"enum": ["loop"]},
        "description": {"type": "string"},
        "stop_time": number("positive", 1e9),
        "step_size": number("positive", 1e3),
        "start_values": {"type": "object", "additionalProperties": {
            "type": "object", "additionalProperties": number()}},
        "inputs": {"type": "object", "propertyNames": NAME, "additionalProperties": number()},
        "events": {"type": "array", "items": files.strict(
            {"time": number("nonnegative", 1e9), "variable": NAME, "value": number()},
            required=("time", "variable", "value"))},
        "sensors": {"enum": list(SENSOR_SETS)},
        "sines": {"type": "array", "items": files.strict(
            {"variable": NAME, "amplitude": number(), "frequency": number("nonnegative", 1e6)},
            required=("variable", "amplitude", "frequency"))},
    }, required=("stop_time",))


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
    kind: str = "loop"

    @classmethod
    def from_dict(cls, name: str, data) -> "Scenario":
        """The scenario ``name`` from its parsed JSON ``data``; a CosimError with one line per
        problem (wrong shape, a missing or non-finite number, an unknown key, an event outside
        the run, a step that does not divide it)."""
        where = f"scenario {name}"
        if isinstance(data, dict) and data.get("kind", "loop") != "loop":
            raise CosimError(f"{where} is a {data['kind']} scenario, not a loop: "
                             f"{_kind_hint(data['kind'])}")
        files.check(data, schema(), where)
        stop_time = float(data["stop_time"])
        step_size = float(data.get("step_size", 1e-3))
        problems = []
        try:
            check_grid(stop_time, step_size)  # the step divides the run
        except CosimError as error:
            problems.append(str(error))
        events = [Event(float(e["time"]), e["variable"], float(e["value"]))
                  for e in data.get("events", [])]
        problems += [f"event {k} at t = {e.time:g} s lies outside the run [0, {stop_time:g}] s"
                     for k, e in enumerate(events) if e.time > stop_time]
        files.fail(where, problems)
        return cls(name=name, description=str(data.get("description", "")),
                   stop_time=stop_time, step_size=step_size,
                   start_values={i: {k: float(v) for k, v in values.items()}
                                 for i, values in data.get("start_values", {}).items()},
                   inputs={k: float(v) for k, v in data.get("inputs", {}).items()},
                   events=sorted(events, key=lambda e: e.time), sensors=data.get("sensors"),
                   sines={w["variable"]: (float(w["amplitude"]), float(w["frequency"]))
                          for w in data.get("sines", [])})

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


def _kind_hint(kind: str) -> str:
    return (f"it runs the roll stand ({KINDS['coil']}): run it with --mode, without --controller "
            "(or with --controller adaptive|pid for the stand's position controller)"
            if kind == "coil" else f"one of {', '.join(KINDS)}")


def _sine(amplitude: float, frequency: float):
    return lambda t: amplitude * math.sin(2.0 * math.pi * frequency * t)


def scenario_names(kind: str | None = "loop") -> list[str]:
    """The shipped scenarios of ``kind`` (every kind for None)."""
    return [name for name in files.shipped(FOLDER)
            if kind is None or kind_of(files.DATA / FOLDER / f"{name}.json") == kind]


def kind_of(path) -> str:
    """The ``kind`` of the scenario file at ``path`` (``"loop"`` when it names none)."""
    data = files.read_json(path, "scenario")
    kind = data.get("kind", "loop") if isinstance(data, dict) else "loop"
    return kind if isinstance(kind, str) else "loop"


def find(name_or_path):
    """The file of the scenario ``name_or_path`` (a shipped name, or a ``.json`` path)."""
    return files.find(name_or_path, FOLDER, "scenario")


def load(name_or_path) -> Scenario:
    """The loop scenario called ``name_or_path`` (shipped) or at that path."""
    path = find(name_or_path)
    return Scenario.from_dict(path.stem, files.read_json(path, "scenario"))


def catalog() -> list[tuple[str, str, str, str]]:
    """``(name, kind, length, description)`` of every shipped scenario, for the listing."""
    out = []
    for name in files.shipped(FOLDER):
        data = files.read_json(files.DATA / FOLDER / f"{name}.json", "scenario")
        data = data if isinstance(data, dict) else {}
        out.append((name, str(data.get("kind", "loop")), f"{data.get('stop_time', '?'):g} s"
                    if isinstance(data.get("stop_time"), (int, float)) else "?",
                    str(data.get("description", ""))))
    return out


def all_scenarios() -> list[Scenario]:
    """Every shipped loop scenario."""
    return [load(name) for name in scenario_names()]
