"""Logged signals of a commissioning test: a CSV file, its columns mapped to the plant's signals.

A log is what a machine records at its sample rate: the time, the drive command ``v`` [V], the
measured piston position [m] and load pressure [Pa], and optionally the load on the piston
``F_load`` [N]. Row ``k`` holds the measurements at ``t_k`` and the command applied over
``[t_k, t_k+1]`` (a PLC logs the command it sends next to what it read); a log whose command
column is ``lag`` rows late (the co-simulation master's CSV of a closed loop records in row
``k+1`` the command held over the step from ``t_k``: ``v_lag = 1``) is read with ``v_lag``.

The columns are named by option; the defaults are those of ``agc-cosim run`` on a plant
experiment (``plant.v``, ``plant.x_m``, ``plant.p_L_m``, ``plant.F_load``). A ``--data``
argument is ``PATH`` or ``PATH:key=value,...`` with the keys of :data:`SPEC_KEYS` (the log's
own column names, its ``experiment``, a ``start``/``stop`` window in s); a log whose file name
is a designed experiment's (``ident-ramps.csv``) is that experiment.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from orchestrator.master.fmi import CosimError, close_matches

#: signal -> default column (the master's CSV of a plant experiment)
DEFAULT_COLUMNS = {"time": "time", "v": "plant.v", "x": "plant.x_m", "p": "plant.p_L_m",
                   "load": "plant.F_load"}
SPEC_KEYS = tuple(DEFAULT_COLUMNS) + ("experiment", "v_lag", "start", "stop")
#: a sample time that varies by more than this fraction of the mean is not a sampled log
JITTER = 0.05


@dataclass
class Log:
    """One experiment's signals, as float arrays of one length (a row per sample).

    ``load`` is zeros when the log has no load column (``has_load`` False); ``dt[k]`` is
    ``t[k+1] - t[k]`` (one shorter than the signals).
    """

    name: str
    t: np.ndarray
    v: np.ndarray
    x: np.ndarray
    p: np.ndarray
    load: np.ndarray
    has_load: bool = False
    experiment: str | None = None
    columns: dict = field(default_factory=dict)

    @property
    def dt(self) -> np.ndarray:
        return np.diff(self.t)

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    def __len__(self) -> int:
        return len(self.t)


def parse_spec(text: str, defaults: dict | None = None) -> dict:
    """``PATH[:key=value,...]`` -> ``{"path": Path, key: value}`` (module docstring)."""
    text = str(text)
    path, _, options = (text, "", "") if Path(text).expanduser().is_file() \
        else text.partition(":")
    spec = {**DEFAULT_COLUMNS, **(defaults or {}), "path": Path(path).expanduser()}
    for item in filter(None, (o.strip() for o in options.split(","))):
        key, eq, value = item.partition("=")
        key = key.strip()
        if not eq or key not in SPEC_KEYS:
            raise CosimError(f"--data {text}: {item!r} is not KEY=VALUE with a key of "
                             f"{', '.join(SPEC_KEYS)}{close_matches(key, SPEC_KEYS)}")
        spec[key] = value.strip()
    for key, kind, what in (("v_lag", int, "an integer"), ("start", float, "a number"),
                            ("stop", float, "a number")):
        if key in spec:
            try:
                spec[key] = kind(spec[key])
            except ValueError:
                raise CosimError(f"--data {text}: {key} = {spec[key]!r} is not {what}") from None
    return spec


def _read_table(path: Path, where: str) -> tuple[list[str], np.ndarray]:
    if not path.is_file():
        raise CosimError(f"{where}: no such file")
    try:
        with open(path, encoding="utf-8") as f:
            header = f.readline()
        names = [n.strip().strip('"') for n in header.strip().split(",")]
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    except (ValueError, UnicodeDecodeError) as error:
        raise CosimError(f"{where}: not a CSV of numbers under one header line "
                         f"({str(error).splitlines()[0]})") from None
    except OSError as error:
        raise CosimError(f"{where}: cannot read it ({error.strerror or error})") from None
    if data.shape[1] != len(names):
        raise CosimError(f"{where}: {data.shape[1]} values a row under {len(names)} names")
    return names, data


def read(spec, defaults: dict | None = None) -> Log:
    """The log of ``spec`` (a ``--data`` text or a :func:`parse_spec` dict), checked: every
    mapped column present (the close names said), at least 100 rows, time increasing at a
    steady rate, every value finite."""
    if not isinstance(spec, dict):
        spec = parse_spec(spec, defaults)
    path = spec["path"]
    where = f"log {path}"
    names, data = _read_table(path, where)
    index = {n: i for i, n in enumerate(names)}
    missing = [f"{signal} column {spec[signal]!r}{close_matches(spec[signal], names)}"
               for signal in ("time", "v", "x", "p") if spec[signal] not in index]
    if missing:
        raise CosimError(f"{where}: no {'; no '.join(missing)}; its columns: "
                         f"{', '.join(names[:12])}{' ...' if len(names) > 12 else ''}")
    has_load = spec.get("load") in index
    if spec.get("load") and not has_load and spec["load"] != DEFAULT_COLUMNS["load"]:
        raise CosimError(f"{where}: no load column {spec['load']!r}"
                         f"{close_matches(spec['load'], names)}")
    column = {s: data[:, index[spec[s]]] for s in ("time", "v", "x", "p")}
    load = data[:, index[spec["load"]]] if has_load else np.zeros(len(data))
    lag = int(spec.get("v_lag", 0))
    if lag:
        if not 0 < lag < 10:
            raise CosimError(f"{where}: v_lag = {lag} must be 0 ... 9 rows")
        v = column["v"]
        column["v"] = np.concatenate([v[lag:], np.repeat(v[-1:], lag)])
    keep = np.ones(len(data), dtype=bool)
    if "start" in spec:
        keep &= column["time"] >= spec["start"] - 1e-12
    if "stop" in spec:
        keep &= column["time"] <= spec["stop"] + 1e-12
    t = column["time"][keep]
    problems = []
    if len(t) < 100:
        problems.append(f"{len(t)} rows (in the window): a fit needs at least 100 samples")
    for signal, values in (("time", column["time"]), ("v", column["v"]), ("x", column["x"]),
                           ("p", column["p"]), ("load", load)):
        bad = np.flatnonzero(~np.isfinite(values[keep]))
        if bad.size:
            problems.append(f"{signal} ({spec.get(signal)}) is not finite in {bad.size} rows, "
                            f"the first at row {int(np.flatnonzero(keep)[bad[0]]) + 1}")
    if not problems:
        dt = np.diff(t)
        mean = float(np.mean(dt)) if len(dt) else math.nan
        if not (dt > 0).all():
            k = int(np.flatnonzero(dt <= 0)[0])
            problems.append(f"time does not increase at row {k + 2} ({t[k + 1]!r} after "
                            f"{t[k]!r})")
        elif np.max(np.abs(dt - mean)) > JITTER * mean:
            problems.append(f"the sample time varies from {dt.min():.6g} to {dt.max():.6g} s: "
                            "a log sampled at a steady rate is needed (resample it first)")
    if problems:
        raise CosimError("\n".join(f"{where}: {line}" for line in problems))
    experiment = spec.get("experiment") or _experiment_of(path)
    return Log(name=path.stem, t=t - 0.0, v=column["v"][keep], x=column["x"][keep],
               p=column["p"][keep], load=load[keep], has_load=has_load,
               experiment=experiment,
               columns={k: spec[k] for k in DEFAULT_COLUMNS if k in spec})


def _experiment_of(path: Path) -> str | None:
    """The designed experiment a log's file name names (``ident-ramps.csv``), else None."""
    from orchestrator.experiment import scenario

    names = scenario.scenario_names("plant")
    return path.stem if path.stem in names else None


def from_result(result, name: str, experiment: str | None = None, v: str = "plant.v",
                v_lag: int = 0, sensors: bool = True) -> Log:
    """A :class:`Log` straight from a master's :class:`~orchestrator.master.results.Result`
    (the measured columns, or the true ones with ``sensors`` False)."""
    suffix = "_m" if sensors else ""
    command = np.asarray(result[v], dtype=float)
    if v_lag:
        command = np.concatenate([command[v_lag:], np.repeat(command[-1:], v_lag)])
    has_load = "plant.F_load" in result
    load = np.asarray(result["plant.F_load"], dtype=float) if has_load \
        else np.zeros(len(result))
    return Log(name=name, t=np.asarray(result.time, dtype=float), v=command,
               x=np.asarray(result["plant.x" + suffix], dtype=float),
               p=np.asarray(result["plant.p_L" + suffix], dtype=float), load=load,
               has_load=has_load, experiment=experiment)
