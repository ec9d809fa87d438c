"""Timed events of an exported archive, in the form each SSP host runs (SSP 1.0 has none).

An event at t = 0 on an input that the FMU's initialisation does not read is the input's start
value (:func:`split_events`); every other event goes on the communication step it acts at in
the project's master (:func:`event_steps`) and is written for libcosim as an OSP scenario file
(:func:`osp_scenario`, at :func:`scenario_path`) and for ecos inside the SSD
(``orchestrator.archives.ssp.ecos_scenario``). OMSimulator and fmpy's SSP runner run none:
:func:`events_warning` names them.
"""
from __future__ import annotations

import math
from pathlib import Path

from orchestrator.master.system import split_name

#: the SSP hosts that run no timed events (an archive's later events do not reach them)
HOSTS_WITHOUT_EVENTS = ("OMSimulator", "fmpy's SSP runner (fmpy.ssp)")


def event_steps(events, step_size: float) -> list[tuple[float, str, str, float]]:
    """``[(time, instance, variable, value)]``: each event at the start of the step it acts
    at in the project's master (the first step starting at or after its time)."""
    out = []
    for event in events:
        time, qualified, value = (event.time, event.variable, event.value) \
            if hasattr(event, "variable") else event
        k = max(0, math.ceil(float(time) / step_size - 1e-6))
        out.append((k * step_size, *split_name(qualified), float(value)))
    return sorted(out, key=lambda e: e[0])


def depends_at_initialisation(description, variable: str) -> bool:
    """True when something the FMU computes in initialization mode depends on its input
    ``variable``, by its ``InitialUnknowns`` (an unknown without ``dependencies`` depends on
    every input, as FMI says; an FMU without the list, likewise)."""
    unknowns = getattr(description, "initialUnknowns", None) or []
    if not unknowns:
        return True
    for unknown in unknowns:
        if unknown.dependencies is None:
            return True
        if any(v.name == variable for v in unknown.dependencies):
            return True
    return False


def split_events(events, step_size: float, descriptions: dict):
    """``(start values {"instance.input": value}, later events)`` of ``events``: an event on the
    first step is the input's start value where the FMU's initialisation does not read that
    input (:func:`depends_at_initialisation`; the controllers start on the measured position),
    every other event stays an event (:func:`event_steps`' form)."""
    starts, later = {}, []
    for t, instance, variable, value in event_steps(events, step_size):
        description = descriptions.get(instance)
        if t == 0.0 and description is not None \
                and not depends_at_initialisation(description, variable):
            starts[f"{instance}.{variable}"] = value   # the last of several at t = 0
        else:
            later.append((t, f"{instance}.{variable}", value))
    return starts, later


def events_warning(events, path=None) -> str | None:
    """The warning for an archive whose ``events`` (the later ones, as :func:`split_events`
    returns them) only some hosts run, or None."""
    if not events:
        return None
    names = sorted({variable for _, variable, _ in events})
    where = f" and in {scenario_path(path)} for libcosim" if path is not None else \
        " and in the OSP scenario file for libcosim"
    return (f"{len(events)} timed events ({', '.join(names)}) are in the SSD for ecos{where}; "
            f"{' and '.join(HOSTS_WITHOUT_EVENTS)} run no timed events and will run the archive "
            "without them")


def osp_scenario(events, step_size: float, stop_time: float, name: str = "") -> dict:
    """The OSP scenario (libcosim's JSON) of ``events``, with ``end`` at ``stop_time``."""
    return {"description": f"{name}: timed inputs exported by agc-cosim",
            "events": [{"time": t, "model": inst, "variable": var, "action": "override",
                        "value": value} for t, inst, var, value in event_steps(events, step_size)],
            "end": float(stop_time)}


def scenario_path(path) -> Path:
    """Where ``orchestrator.archives.ssp.export_ssp`` writes the OSP scenario of the archive
    ``path``."""
    path = Path(path)
    return path.with_name(f"{path.stem}-scenario.json")
