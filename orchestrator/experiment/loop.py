"""The plant + controller loop of an experiment: gain sets, sensor sets and the wired system.

What ``run``, ``compare``, ``sweep``, ``report`` and ``export-ssp`` share to build the loop they
simulate or export: the start values of a law module's gain set (:func:`gain_set`), of a
measurement model (:func:`sensor_set`) and the system itself (:func:`loop_system`), where values
given with ``--set`` win over both sets.
"""
from __future__ import annotations

import importlib
from pathlib import Path

from orchestrator import build
from orchestrator.master.fmi import CosimError, close_matches
from orchestrator.master.system import System, agc_system

#: controller name -> the module of its law (the gain sets are its GAIN_SETS)
LAW_MODULES = {"adaptive": "fmu_controller.adaptive", "backstepping": "fmu_controller.backstepping",
               "pid": "fmu_controller.pid"}


def gain_set(controller: str, name: str | None) -> dict:
    """The start values of the gain set ``name`` of ``controller``'s law module."""
    if not name:
        return {}
    try:
        module = importlib.import_module(LAW_MODULES[controller])
    except ImportError as error:
        raise CosimError(f"--gains: cannot import {LAW_MODULES[controller]} ({error})") from None
    sets = getattr(module, "GAIN_SETS", {})
    if name not in sets:
        raise CosimError(f"--gains {name!r}: {controller} has no such gain set"
                         f"{close_matches(name, sets)}; known: {', '.join(sets) or 'none'}")
    return dict(sets[name])


def sensor_set(name: str | None) -> dict:
    """The plant start values of the sensor set ``name`` (fmu_plant.sensors.SENSOR_SETS)."""
    from fmu_plant.sensors import SENSOR_SETS

    if not name:
        return {}
    if name not in SENSOR_SETS:
        raise CosimError(f"--sensors {name!r}: no such sensor set{close_matches(name, SENSOR_SETS)}"
                         f"; known: {', '.join(SENSOR_SETS)}")
    return dict(SENSOR_SETS[name])


def loop_system(fmu_dir: Path, controller: str, sets: dict, gains: str | None,
                coupling: str = "gauss-seidel", sensors: str | None = None) -> System:
    """The plant + ``controller`` system; ``--set`` values win over the gain and sensor sets.

    Nothing depends on ``coupling`` (kept for the callers): the controllers' defaults serve
    Gauss-Seidel and Jacobi masters alike (fmu_controller.adaptive, ``sample_delay``).
    """
    controller_start = {**gain_set(controller, gains), **sets.get("controller", {})}
    plant_start = {**sensor_set(sensors), **sets.get("plant", {})}
    return agc_system(Path(fmu_dir) / f"{build.PLANT}.fmu",
                      Path(fmu_dir) / f"{build.CONTROLLERS[controller]}.fmu",
                      plant_start=plant_start, controller_start=controller_start)
