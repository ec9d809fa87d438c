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
before every step (System.run's ``input_functions``), instead of events. So do the signals a
commissioning test needs (:class:`Signal`), each with its ``variable``:

* ``ramps``: ``{"points": [[t, value], ...]}``, a piecewise-linear table (times that do not
  decrease; two points at one time are a jump), the first value before it, the last after it;
* ``chirps``: ``{"offset", "amplitude", "f0", "f1", "start", "stop"}``, a linear sweep
  ``offset + amplitude sin(2 pi (f0 tau + (f1 - f0) tau^2 / (2 T)))`` from ``start`` to
  ``stop`` (``tau = t - start``, ``T = stop - start``), ``offset`` outside;
* ``prbs``: ``{"offset", "amplitude", "period", "start", "stop", "order", "seed"}``, a maximum
  length binary sequence (a Fibonacci LFSR of ``order`` 5-16 bits started on ``seed``), one bit
  per ``period``: ``offset +- amplitude`` between ``start`` and ``stop``, ``offset`` outside.

One input is driven by one signal; its input value before initialisation is the signal's at 0.
``excites`` (optional) names the plant parameters the experiment is designed to excite, which
``agc-cosim scenarios`` lists and ``agc-cosim identify`` fits from it by default.

A ``"plant"`` scenario drives the cylinder alone, open loop, through ``plant.v`` and
``plant.F_load`` (the commissioning tests: :func:`plant_system`); its inputs, events, signals
and start values may name the plant only.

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
KINDS = {"loop": "plant + position controller", "coil": "a coil through the roll stand",
         "plant": "the cylinder alone, open loop (drive voltage and load as inputs)"}
#: the kinds this module runs
RUNS = ("loop", "plant")
#: an ``"instance.variable"`` name
NAME = {"type": "string", "pattern": r"^[^.\s]+\.\S+$",
        "description": "of the form INSTANCE.VARIABLE"}
#: a plant scenario's variables name the plant
PLANT_NAME = {"type": "string", "pattern": r"^plant\.\S+$",
              "description": "a variable of the plant, plant.NAME (a plant scenario has no "
                             "other instance)"}
SIGNAL_KEYS = ("sines", "ramps", "chirps", "prbs")


@functools.lru_cache(maxsize=None)
def schema(kind: str = "loop") -> dict:
    """The JSON Schema of a ``kind`` scenario file, loop or plant (module docstring)."""
    from fmu_plant import physics
    from fmu_plant.sensors import SENSOR_SETS

    number = files.number
    name = PLANT_NAME if kind == "plant" else NAME
    time = number("nonnegative", 1e9)

    def signal(properties, required):
        return {"type": "array", "items": files.strict({"variable": name, **properties},
                                                       required=("variable",) + required)}

    return files.strict({
        "kind": {"enum": [kind]},
        "description": {"type": "string"},
        "stop_time": number("positive", 1e9),
        "step_size": number("positive", 1e3),
        "start_values": {"type": "object", "additionalProperties": {
            "type": "object", "additionalProperties": number()},
            **({"propertyNames": {"enum": ["plant"]}} if kind == "plant" else {})},
        "inputs": {"type": "object", "propertyNames": name, "additionalProperties": number()},
        "events": {"type": "array", "items": files.strict(
            {"time": time, "variable": name, "value": number()},
            required=("time", "variable", "value"))},
        "sensors": {"enum": list(SENSOR_SETS)},
        "excites": {"type": "array", "items": {"enum": [s.name for s in physics.PARAMETERS]}},
        "sines": signal({"amplitude": number(), "frequency": number("nonnegative", 1e6)},
                        ("amplitude", "frequency")),
        "ramps": signal({"points": files.timeline(number())}, ("points",)),
        "chirps": signal({"offset": number(), "amplitude": number(),
                          "f0": number("nonnegative", 1e6), "f1": number("nonnegative", 1e6),
                          "start": time, "stop": time},
                         ("amplitude", "f0", "f1", "start", "stop")),
        "prbs": signal({"offset": number(), "amplitude": number(),
                        "period": number("positive", 1e6), "start": time, "stop": time,
                        "order": {"type": "integer", "minimum": 5, "maximum": 16},
                        "seed": {"type": "integer", "minimum": 1, "maximum": 65535}},
                       ("amplitude", "period", "start", "stop")),
    }, required=("stop_time",))


class Signal:
    """One input as a function of time: :meth:`at` of an array, ``signal(t)`` of a float.

    ``kind`` is a key of :data:`SIGNAL_KEYS` (``"sines"``, ``"ramps"``, ...), ``spec`` its
    object in the scenario file (module docstring). Jumps (two ramp points at one time, a
    PRBS bit) take effect at their time, to 1e-9 s, so that the master's step times and the
    recording's give the same value.
    """

    TOL = 1e-9

    def __init__(self, kind: str, spec: dict):
        import numpy as np

        self.kind, self.spec = kind, dict(spec)
        if kind == "ramps":
            self.times = np.array([float(p[0]) for p in spec["points"]])
            self.values = np.array([float(p[1]) for p in spec["points"]])
        elif kind == "prbs":
            n_bits = int(math.ceil((spec["stop"] - spec["start"]) / spec["period"])) + 1
            self.bits = np.array(prbs_bits(int(spec.get("order", 9)), n_bits,
                                           int(spec.get("seed", 1))), dtype=float)

    def at(self, t):
        import numpy as np

        t = np.asarray(t, dtype=float)
        s = self.spec
        if self.kind == "sines":
            return s["amplitude"] * np.sin(2.0 * np.pi * s["frequency"] * t)
        if self.kind == "ramps":
            i = np.searchsorted(self.times, t + self.TOL, side="right") - 1
            j = np.clip(i + 1, 0, len(self.times) - 1)
            i = np.clip(i, 0, len(self.times) - 1)
            span = self.times[j] - self.times[i]
            frac = np.where(span > 0.0, (t - self.times[i]) / np.where(span > 0, span, 1.0),
                            0.0)
            out = self.values[i] + (self.values[j] - self.values[i]) * np.clip(frac, 0.0, 1.0)
            return np.where(t + self.TOL < self.times[0], self.values[0], out)
        offset, inside = s.get("offset", 0.0), (t + self.TOL >= s["start"]) & (
            t + self.TOL < s["stop"])
        tau = t - s["start"]
        if self.kind == "chirps":
            span = s["stop"] - s["start"]
            phase = 2.0 * np.pi * (s["f0"] * tau + (s["f1"] - s["f0"]) * tau ** 2 / (2 * span))
            return np.where(inside, offset + s["amplitude"] * np.sin(phase), offset)
        k = np.clip(np.floor((tau + self.TOL) / s["period"]).astype(int), 0, len(self.bits) - 1)
        return np.where(inside, offset + s["amplitude"] * (2.0 * self.bits[k] - 1.0), offset)

    def __call__(self, t: float) -> float:
        return float(self.at(t))


def prbs_bits(order: int, count: int, seed: int = 1) -> list[int]:
    """``count`` bits of the maximum-length sequence of a Fibonacci LFSR of ``order`` bits
    (period ``2**order - 1``; taps of the primitive polynomials in Xilinx XAPP052) started on
    the state ``seed`` (1 ... 2**order - 1)."""
    taps = {5: (5, 3), 6: (6, 5), 7: (7, 6), 8: (8, 6, 5, 4), 9: (9, 5), 10: (10, 7),
            11: (11, 9), 12: (12, 6, 4, 1), 13: (13, 4, 3, 1), 14: (14, 5, 3, 1), 15: (15, 14),
            16: (16, 15, 13, 4)}[order]
    state = seed % (2 ** order - 1) or 1
    out = []
    for _ in range(count):
        out.append(state & 1)
        feedback = 0
        for tap in taps:
            feedback ^= (state >> (order - tap)) & 1
        state = (state >> 1) | (feedback << (order - 1))
    return out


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
    signals: dict = field(default_factory=dict)   # {variable: Signal}: ramps, chirps, prbs
    excites: tuple = ()                           # plant parameters the experiment excites

    @classmethod
    def from_dict(cls, name: str, data) -> "Scenario":
        """The scenario ``name`` from its parsed JSON ``data``; a CosimError with one line per
        problem (wrong shape, a missing or non-finite number, an unknown key, an event outside
        the run, a step that does not divide it)."""
        where = f"scenario {name}"
        kind = data.get("kind", "loop") if isinstance(data, dict) else "loop"
        if kind not in RUNS:
            raise CosimError(f"{where} is a {kind} scenario, not a loop: {_kind_hint(kind)}")
        files.check(data, schema(kind), where)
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
        driven = {}
        for key in SIGNAL_KEYS:
            for k, spec in enumerate(data.get(key, [])):
                variable = spec["variable"]
                if variable in driven:
                    problems.append(f"{key}[{k}]: {variable} is driven by {driven[variable]} "
                                    "already; one signal per input")
                driven[variable] = f"{key}[{k}]"
                if key == "ramps":
                    problems += files.ordered_times(spec["points"], f"{key}[{k}].points",
                                                    strictly=False)
                elif key in ("chirps", "prbs") and not spec["stop"] > spec["start"]:
                    problems.append(f"{key}[{k}]: stop = {spec['stop']:g} s must be after "
                                    f"start = {spec['start']:g} s")
        problems += [f"{driven[e.variable]} and the events both drive {e.variable}: one "
                     "signal per input" for e in events if e.variable in driven]
        files.fail(where, problems)
        signals = {}
        for key in SIGNAL_KEYS[1:]:
            for spec in data.get(key, []):
                signals[spec["variable"]] = Signal(key, spec)
        inputs = {k: float(v) for k, v in data.get("inputs", {}).items()}
        for variable, signal in signals.items():
            inputs.setdefault(variable, signal(0.0))
        return cls(name=name, description=str(data.get("description", "")),
                   stop_time=stop_time, step_size=step_size,
                   start_values={i: {k: float(v) for k, v in values.items()}
                                 for i, values in data.get("start_values", {}).items()},
                   inputs=inputs,
                   events=sorted(events, key=lambda e: e.time), sensors=data.get("sensors"),
                   sines={w["variable"]: (float(w["amplitude"]), float(w["frequency"]))
                          for w in data.get("sines", [])},
                   kind=kind, signals=signals, excites=tuple(data.get("excites", ())))

    def value_at(self, variable: str, t):
        """The scenario's value of ``variable`` at the times ``t`` (after the events at t)."""
        import numpy as np

        t = np.asarray(t, dtype=float)
        if variable in self.sines:
            amplitude, frequency = self.sines[variable]
            return amplitude * np.sin(2.0 * np.pi * frequency * t)
        if variable in self.signals:
            return self.signals[variable].at(t)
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
        if self.sines or self.signals:
            options.setdefault("input_functions", {}).update(
                {variable: _sine(a, f) for variable, (a, f) in self.sines.items()})
            options["input_functions"].update(self.signals)
        return system.run(stop_time if stop_time is not None else self.stop_time,
                          step_size if step_size is not None else self.step_size,
                          inputs=self.inputs,
                          events=[(e.time, e.variable, e.value) for e in self.events],
                          meta=meta, **options)


    def driven(self) -> list[str]:
        """Every input the scenario sets, in a stable order."""
        names = list(self.inputs) + [e.variable for e in self.events] + list(self.sines) \
            + list(self.signals)
        return sorted(set(names))

    def with_inputs(self, result):
        """``result`` with a column per driven input (``plant.v``, ``plant.F_load``): row ``k``
        holds the value set before the step from ``t_k``, the one applied over ``[t_k,
        t_k+1]``, as a machine's log holds its command next to its measurements."""
        import numpy as np

        from orchestrator.master.results import Result

        extra = [v for v in self.driven() if v not in result]
        columns = [self.value_at(v, result.time) for v in extra]
        return Result(result.names + extra, np.column_stack([result.data] + columns),
                      result.meta)


def plant_system(plant_fmu, start_values=None) -> System:
    """The cylinder alone, the system a ``"plant"`` scenario runs: one component ``plant``."""
    system = System()
    system.add_component("plant", plant_fmu, start_values)
    return system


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
    """The loop or plant scenario called ``name_or_path`` (shipped) or at that path."""
    path = find(name_or_path)
    return Scenario.from_dict(path.stem, files.read_json(path, "scenario"))


def catalog() -> list[tuple[str, str, str, str]]:
    """``(name, kind, length, description)`` of every shipped scenario, for the listing; an
    experiment's description ends with what it excites."""
    out = []
    for name in files.shipped(FOLDER):
        data = files.read_json(files.DATA / FOLDER / f"{name}.json", "scenario")
        data = data if isinstance(data, dict) else {}
        excites = data.get("excites") if isinstance(data.get("excites"), list) else []
        out.append((name, str(data.get("kind", "loop")), f"{data.get('stop_time', '?'):g} s"
                    if isinstance(data.get("stop_time"), (int, float)) else "?",
                    str(data.get("description", ""))
                    + (f" [excites {', '.join(map(str, excites))}]" if excites else "")))
    return out


def all_scenarios() -> list[Scenario]:
    """Every shipped loop scenario."""
    return [load(name) for name in scenario_names()]
