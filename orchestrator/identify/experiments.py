"""The designed commissioning experiments: run on the plant FMU, they make the logs a machine
would make, and they say which parameters each one is for.

Each is a ``"plant"`` scenario in ``orchestrator/data/scenarios/`` (``ident-*.json``), the
cylinder alone, driven open loop through ``plant.v`` and ``plant.F_load``, with the realistic
sensors; its ``excites`` names what it is designed to determine. :func:`run` runs one through
the project's master on the plant FMU and returns the recording with the inputs as columns,
the log :mod:`.logs` reads (``agc-cosim run --scenario ident-ramps --output log.csv`` writes
the same CSV).
"""
from __future__ import annotations

from pathlib import Path

from orchestrator import build
from orchestrator.experiment import checks, scenario as scenarios
from orchestrator.experiment.loop import sensor_set

#: the set that determines every parameter of the plant's dead zone, friction, leakage and
#: oil column (60 s of logs)
DESIGNED = ("ident-ramps", "ident-hold", "ident-speeds", "ident-prbs", "ident-chirp")


def designed() -> list[str]:
    """Every shipped plant experiment, the designed ones first."""
    names = scenarios.scenario_names("plant")
    return [n for n in DESIGNED if n in names] + [n for n in names if n not in DESIGNED]


def excited_by() -> dict[str, list[str]]:
    """``{parameter: [experiments designed to excite it]}``."""
    out: dict[str, list[str]] = {}
    for name in designed():
        for parameter in scenarios.load(name).excites:
            out.setdefault(parameter, []).append(name)
    return out


def preset(experiments) -> list[str]:
    """The parameters the named experiments excite, in the plant's order."""
    from fmu_plant import physics

    wanted = {p for name in experiments if name for p in scenarios.load(name).excites}
    if any(name for name in experiments) and {"F_c", "F_s"} & wanted:
        wanted.add("v_s")   # the Stribeck velocity is fitted with the friction, never assumed
    return [s.name for s in physics.PARAMETERS if s.name in wanted]


def plant_system(fmu_dir, start_values: dict | None = None, sensors: str | None = None):
    """The plant alone (:func:`orchestrator.experiment.scenario.plant_system`) with the
    sensor set ``sensors`` beneath ``start_values``."""
    plant = Path(fmu_dir) / f"{build.PLANT}.fmu"
    return scenarios.plant_system(plant, {**sensor_set(sensors), **(start_values or {})})


def run(fmu_dir, name_or_path, start_values: dict | None = None, sensors: str | None = None,
        step_size: float | None = None, stop_time: float | None = None):
    """Run the plant experiment ``name_or_path`` on the plant FMU in ``fmu_dir``; the
    recording with its input columns (:meth:`~orchestrator.experiment.scenario.Scenario
    .with_inputs`). ``sensors`` defaults to the scenario's."""
    from orchestrator.master.fmi import CosimError

    scenario = scenarios.load(name_or_path)
    if scenario.kind != "plant":
        raise CosimError(f"scenario {scenario.name} is a {scenario.kind} scenario, not a plant "
                         "experiment")
    system = plant_system(fmu_dir, start_values, sensors or scenario.sensors)
    checks.check_against_fmus(system, scenario)
    result = scenario.run(system, step_size=step_size, stop_time=stop_time, progress=False)
    return scenario.with_inputs(result)
