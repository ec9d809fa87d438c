"""Coils, electrodes and mills as data files: what a mill engineer writes to run their own line.

A coil is a scenario file of kind ``"coil"`` (``orchestrator/data/scenarios``, or the user's own
``.json`` anywhere a name goes); it names or writes inline the electrode and the mill::

    {"kind": "coil",
     "description": "one line",
     "electrode": "graphite",                     # a name in orchestrator/data/electrodes, a
                                                  # path (from this file's folder), or inline:
                                                  # {"base": "graphite", "gamma_c": 8e5, ...}
     "mill": "pilot-calender",                    # likewise, orchestrator/data/mills
     "width": 0.30,                               # coated width in the gap [m]
     "disturbances": {"cw_amplitude": 0.02, "cw_wavelength": 4.0, "cw_seed": 0,
                      "ecc_amplitude": 1.5e-6, "ecc_phase": 0.3},
     "target": [[0.0, 124e-6], [13.0, 122e-6]],   # exit-thickness target, steps at the times
     "speed": [[0.0, 0.5], [8.0, 0.5], [10.0, 0.75]],  # strip speed, linear between points
     "stop_time": 20.0, "step_size": 0.001,
     "t_settle": 3.0,                             # the steady-coil figures start here
     "sensors": "realistic",                      # optional: ideal (default) or realistic
     "start_values": {"stand": {"s_start": 0.0}}} # optional: any instance's start values

An electrode file holds the strip's material (:data:`ELECTRODE_KEYS`, the stand's parameters
of the same names, with their ``sources``); a mill file the stand's machine
(:data:`MILL_KEYS`), optionally its ``cylinder`` (the plant's parameters, e.g. a fitted
``A_c`` or ``C_t``) and its ``sensors`` (the values of its encoder, transducer, gauge and load
cell, used when the sensors are realistic). Every file is checked against its schema
(:mod:`orchestrator.experiment.files`: one line per mistake, with the path of the key), then
the merged stand parameters against the stand's own validation and the target against what
the strip can be rolled to.

:data:`MODES` are the four ways of running the stand that ``agc-cosim compare`` puts side by side.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass, field, replace
from pathlib import Path

from fmu_plant import mill_sensors, physics, sensors as plant_sensors, stand
from orchestrator.experiment import files
from orchestrator.master.fmi import CosimError, close_matches

#: mode -> what runs the cylinder: a gauge-controller mode over the position controller, or
#: the force loop
MODES = {
    "position": {"gauge_mode": 0.0},
    "gaugemeter": {"gauge_mode": 1.0},
    "monitor": {"gauge_mode": 2.0},
    "force": {"force": True},
}
#: the stand's parameters an electrode file gives (the strip's material)
ELECTRODE_KEYS = ("t_foil", "coating_thickness", "eps_0", "eps_min", "gamma_c", "sides",
                  "rho_solid", "springback")
#: the stand's parameters a mill file gives (the machine)
MILL_KEYS = ("M", "gap_offset", "roll_diameter", "gauge_distance")
#: the stand's parameters of a coil's disturbances
DISTURBANCE_KEYS = ("cw_amplitude", "cw_wavelength", "cw_seed", "ecc_amplitude", "ecc_phase")
#: the instances of the stand's systems whose start values a coil may give
INSTANCES = ("plant", "controller", "stand", "gauge", "force")
SENSOR_SETS = ("ideal", "realistic")


def _described(properties: dict, required=()) -> dict:
    return files.strict({**properties, "description": {"type": "string"},
                         "sources": {"type": "object", "additionalProperties": {"type": "string"}}},
                        required)


@functools.lru_cache(maxsize=None)
def electrode_schema(inline: bool = False) -> dict:
    """An electrode file (or, ``inline``, an electrode written in a coil: it may name a
    ``base``)."""
    extra = {"base": {"type": "string"}} if inline else {}
    return _described({**files.parameters(stand.PARAMETERS, ELECTRODE_KEYS), **extra},
                      () if inline else ELECTRODE_KEYS)


@functools.lru_cache(maxsize=None)
def mill_schema(inline: bool = False) -> dict:
    """A mill file (or, ``inline``, a mill written in a coil)."""
    extra = {"base": {"type": "string"}} if inline else {}
    sensor_specs = plant_sensors.PARAMETERS + mill_sensors.PARAMETERS
    return _described({**files.parameters(stand.PARAMETERS, MILL_KEYS), **extra,
                       "cylinder": files.strict(files.parameters(physics.PARAMETERS)),
                       "sensors": files.strict(files.parameters(sensor_specs))},
                      () if inline else MILL_KEYS)


@functools.lru_cache(maxsize=None)
def schema() -> dict:
    """A coil file (module docstring)."""
    number = files.number
    return files.strict({
        "kind": {"const": "coil"},
        "description": {"type": "string"},
        "electrode": {"oneOf": [{"type": "string"}, electrode_schema(inline=True)]},
        "mill": {"oneOf": [{"type": "string"}, mill_schema(inline=True)]},
        "width": number("positive", 100.0, "coated width in the gap [m]"),
        "disturbances": files.strict(files.parameters(stand.PARAMETERS, DISTURBANCE_KEYS)),
        "target": files.timeline(number("positive", 1.0), "exit-thickness target [m], steps"),
        "speed": files.timeline(number("nonnegative", 100.0), "strip speed [m/s], linear"),
        "stop_time": number("positive", 1e6),
        "step_size": number("positive", 1.0),
        "t_settle": number("nonnegative", 1e6),
        "sensors": {"enum": list(SENSOR_SETS)},
        "start_values": files.strict({name: {"type": "object", "additionalProperties": number()}
                                      for name in INSTANCES}),
    }, required=("kind", "electrode", "mill", "target", "speed", "stop_time"))


@dataclass(frozen=True)
class Coil:
    """A coil through the stand, loaded and checked (:func:`load`)."""

    name: str
    description: str
    electrode: dict                 # the stand's electrode parameters
    mill: dict                      # the stand's machine parameters
    width: float
    disturbances: dict
    target: tuple                   # ((t, h), ...)
    speed: tuple                    # ((t, v), ...)
    stop_time: float
    step_size: float = 1e-3
    t_settle: float = 0.0
    sensors: str | None = None
    start_values: dict = field(default_factory=dict)
    cylinder: dict = field(default_factory=dict)   # the mill's plant parameters
    mill_sensors: dict = field(default_factory=dict)  # the mill's sensor values (realistic)
    electrode_name: str = ""
    mill_name: str = ""

    @property
    def h_target(self) -> float:
        """The first thickness target [m] (the set-up of the pass)."""
        return self.target[0][1]

    @property
    def t_change(self) -> float:
        """When the target first changes [s] (the end of the steady-coil window), or the stop."""
        return self.target[1][0] if len(self.target) > 1 else self.stop_time

    @property
    def h_change(self) -> float:
        """The target after its first change [m] (the first target when it does not change)."""
        return self.target[1][1] if len(self.target) > 1 else self.target[0][1]

    def stand_params(self) -> dict:
        """The stand's parameters: its defaults, the electrode, the mill, the coil's own, then
        the coil's start values for the stand."""
        return {**stand.DEFAULTS, **self.electrode, **self.mill, "width": self.width,
                **self.disturbances, **self.start_values.get("stand", {})}

    def target_at(self, t: float) -> float:
        """The thickness target at time ``t`` (after the steps at ``t``)."""
        h = self.target[0][1]
        for t_k, h_k in self.target[1:]:
            if t >= t_k - 1e-9:
                h = h_k
        return h

    def speed_at(self, t: float) -> float:
        """The strip speed [m/s] at time ``t`` (linear between the points, held after)."""
        points = self.speed
        if t <= points[0][0]:
            return points[0][1]
        for (t0, v0), (t1, v1) in zip(points, points[1:]):
            if t < t1:
                return v0 + (v1 - v0) * (t - t0) / (t1 - t0)
        return points[-1][1]

    def quiet(self) -> "Coil":
        """This coil without the coating-weight variation and the eccentricity."""
        return replace(self, disturbances={**self.disturbances, "cw_amplitude": 0.0,
                                           "ecc_amplitude": 0.0})

    def with_options(self, step_size=None, stop_time=None, sensors=None) -> "Coil":
        """This coil run with another step, stop time or sensor set (``--step``,
        ``--stop-time``, ``--sensors``), checked as the file is."""
        from orchestrator.master.fmi import check_finite

        for option, value in (("--step", step_size), ("--stop-time", stop_time)):
            if value is not None:
                check_finite(option, value)
        if sensors is not None and sensors not in SENSOR_SETS:
            raise CosimError(f"--sensors {sensors!r}: no such sensor set"
                             f"{close_matches(sensors, SENSOR_SETS)}; known: "
                             f"{', '.join(SENSOR_SETS)}")
        coil = replace(self, step_size=self.step_size if step_size is None else step_size,
                       stop_time=self.stop_time if stop_time is None else stop_time,
                       sensors=self.sensors if sensors is None else sensors)
        origin = "--stop-time" if stop_time is not None else "the stop time"
        files.fail(f"coil {self.name}", coil.timing_problems(origin))
        return coil

    def timing_problems(self, origin: str = "the stop time") -> list[str]:
        """The lines for a step that does not divide the run, and a settle time or a timeline
        point after the end (``origin``: what set the end)."""
        from orchestrator.master.system import check_grid

        out = []
        try:
            check_grid(self.stop_time, self.step_size)
        except CosimError as error:
            out.append(str(error))
        end = f"{origin} {self.stop_time:g} s"
        if not self.t_settle < self.stop_time:
            out.append(f"t_settle = {self.t_settle:g} s: {end} ends before the steady-coil "
                       "figures start")
        for name, points in (("target", self.target), ("speed", self.speed)):
            late = [k for k, (t, _) in enumerate(points) if t > self.stop_time]
            if late:
                times = ", ".join(f"{points[k][0]:g}" for k in late)
                out.append(f"{name}[{late[0]}:] at t = {times} s: {end} ends before "
                           f"{'them' if len(late) > 1 else 'it'}, which the run would lose")
        return out

    def plant_sensor_values(self) -> dict:
        """The plant's sensor parameters of the coil's sensor set (the mill's own values when
        realistic)."""
        if self.sensors != "realistic":
            return {}
        names = {s.name for s in plant_sensors.PARAMETERS}
        return {**plant_sensors.SENSOR_SETS["realistic"],
                **{k: v for k, v in self.mill_sensors.items() if k in names}}

    def stand_sensor_values(self) -> dict:
        """The stand's sensor parameters (gauge, load cell) of the coil's sensor set."""
        if self.sensors != "realistic":
            return {}
        names = {s.name for s in mill_sensors.PARAMETERS}
        return {**mill_sensors.SENSOR_SETS["realistic"],
                **{k: v for k, v in self.mill_sensors.items() if k in names}}


def _named(value, folder: str, what: str, schema_of, home=None) -> tuple[dict, str]:
    """``(values, name)`` of an electrode or mill given by name, path or inline; a relative
    path is taken from the folder of the file that names it (``home``)."""
    if isinstance(value, str):
        if value.endswith(".json") and home is not None and not Path(value).is_absolute():
            value = str(Path(home) / value)
        path = files.find(value, folder, what)
        data = files.read_json(path, what)
        files.check(data, schema_of(inline=False), f"{what} {path.stem}")
        return dict(data), path.stem
    data = dict(value)
    base = data.pop("base", None)
    if base is None:
        return data, "inline"
    values, name = _named(base, folder, what, schema_of, home)
    merged = {**values, **data}
    for key in ("cylinder", "sensors"):  # nested sets merge key by key
        if key in values or key in data:
            merged[key] = {**values.get(key, {}), **data.get(key, {})}
    return merged, f"{name}, modified"


def from_dict(name: str, data, home=None) -> Coil:
    """The coil ``name`` from its parsed JSON ``data``; one CosimError with a line per problem.
    ``home``: the folder of its file, where a relative electrode or mill path starts."""
    where = f"coil {name}"
    files.check(data, schema(), where)
    try:
        electrode, electrode_name = _named(data["electrode"], "electrodes", "electrode",
                                           electrode_schema, home)
        mill, mill_name = _named(data["mill"], "mills", "mill", mill_schema, home)
    except CosimError as error:
        files.fail(where, str(error).splitlines())
    coil = Coil(
        name=name, description=str(data.get("description", "")),
        electrode={k: float(electrode[k]) for k in ELECTRODE_KEYS if k in electrode},
        mill={k: float(mill[k]) for k in MILL_KEYS if k in mill},
        width=float(data.get("width", stand.DEFAULTS["width"])),
        disturbances={k: float(v) for k, v in data.get("disturbances", {}).items()},
        target=tuple((float(t), float(h)) for t, h in data["target"]),
        speed=tuple((float(t), float(v)) for t, v in data["speed"]),
        stop_time=float(data["stop_time"]), step_size=float(data.get("step_size", 1e-3)),
        t_settle=float(data.get("t_settle", 0.0)), sensors=data.get("sensors"),
        start_values={i: {k: float(v) for k, v in values.items()}
                      for i, values in data.get("start_values", {}).items()},
        cylinder={k: float(v) for k, v in mill.get("cylinder", {}).items()},
        mill_sensors={k: float(v) for k, v in mill.get("sensors", {}).items()},
        electrode_name=electrode_name, mill_name=mill_name)
    problems = files.ordered_times(data["target"], "target")
    problems += files.ordered_times(data["speed"], "speed")
    for key, points in (("target", data["target"]), ("speed", data["speed"])):
        if points[0][0] != 0.0:
            problems.append(f"{key}[0] at t = {points[0][0]:g} s: the timeline starts at t = 0")
    missing = [k for k in ELECTRODE_KEYS if k not in coil.electrode
               and k not in coil.start_values.get("stand", {})]
    if missing:
        problems.append(f"electrode ({electrode_name}): {', '.join(missing)} missing")
    problems += coil.timing_problems()
    files.fail(where, problems)
    params = coil.stand_params()
    files.fail(where, stand.validate_parameters(params))
    files.fail(where, physics.validate_parameters({**physics.DEFAULTS, **coil.cylinder,
                                                   **coil.start_values.get("plant", {})}))
    files.fail(where, [f"target[{k}] = {h * 1e6:.4g} um: {problem}"
                       for k, (_, h) in enumerate(coil.target)
                       for problem in [stand.target_problem(h, params)] if problem])
    return coil


def load(name_or_path) -> Coil:
    """The coil called ``name_or_path`` (shipped) or at that path."""
    path = files.find(name_or_path, "scenarios", "scenario")
    data = files.read_json(path, "scenario")
    if isinstance(data, dict) and data.get("kind") != "coil":
        raise CosimError(f"scenario {path.stem} is a {data.get('kind', 'loop')} scenario, not a "
                         "coil")
    return from_dict(path.stem, data, path.parent)


def electrode(name_or_path) -> dict:
    """The stand values of the electrode ``name_or_path`` (shipped, or a user's ``.json``):
    its foil, coating, compaction law and sides, checked as a coil's electrode is."""
    values, _ = _named(str(name_or_path), "electrodes", "electrode", electrode_schema)
    return {k: float(values[k]) for k in ELECTRODE_KEYS if k in values}


def electrode_names() -> list[str]:
    """The shipped electrodes."""
    return files.shipped("electrodes")


def coil_names() -> list[str]:
    """The shipped coils."""
    from orchestrator.experiment import scenario

    return scenario.scenario_names("coil")
