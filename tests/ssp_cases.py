"""The archives the project exports, each with the project's Jacobi master's final values:
what the third-party host tests (fmpy's SSP runner, OMSimulator) run and compare with."""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from conftest import require_fmu, require_fmu3
from orchestrator.archives import ssp
from orchestrator.experiment import scenario as scenarios
from orchestrator.experiment.loop import loop_system
from orchestrator.mill import coil, stand as mill

LOOP_NAMES = ("plant.x", "plant.xdot", "plant.p_L", "plant.x_m", "controller.v", "controller.x_d")
STAND_NAMES = ("plant.x", "plant.p_L", "stand.F", "stand.h", "stand.h_gauge")
MODES = tuple(coil.MODES)


def fmus(version: str, fmu_dir: Path, fmu3_dir: Path, names) -> Path:
    """The folder of the FMI ``version`` ("2" or "3") FMUs, each of ``names`` required there."""
    require = require_fmu if version == "2" else require_fmu3
    folder = fmu_dir if version == "2" else fmu3_dir
    for name in names:
        require(folder, name)
    return folder


def loop_case(fmus: Path, controller: str, sensors: str, folder: Path, stop_time: float):
    """``(archive, step, {name: final value in the master})``: the loop with ``controller`` and the
    sensor set ``sensors``, through the 0.5 mm step-up (an event at t = 0), as
    ``agc-cosim export-ssp --scenario step-up`` writes it, to ``stop_time``."""
    scenario = scenarios.load("step-up")
    system = loop_system(fmus, controller, {}, None, "jacobi", sensors)
    archive = ssp.export_ssp(scenario.configured(system), folder / "AgcLoop.ssp",
                             stop_time=stop_time, step_size=scenario.step_size,
                             inputs=dict(scenario.inputs), events=scenario.events)
    result = scenario.run(system, coupling="jacobi", stop_time=stop_time, progress=False)
    return archive, scenario.step_size, {name: float(result[name][-1]) for name in LOOP_NAMES}


def stand_case(fmus: Path, mode: str, folder: Path, stop_time: float):
    """``(archive, step, {name: final value in the master})``: the roll stand of coil-30 (its
    first speed and target) in ``mode`` as the stand export writes it (``export_setup``), to
    ``stop_time``; the master starts from the same consistent start values."""
    full = coil.load("coil-30")
    chosen = replace(full, stop_time=stop_time, target=full.target[:1], speed=full.speed[:1])
    system, starts, events = mill.export_setup(fmus, chosen, mode)
    inputs, _, _ = mill.run_inputs(chosen, mode)
    archive = ssp.export_ssp(system, folder / f"RollStand_{mode}.ssp", name=f"RollStand_{mode}",
                             stop_time=stop_time, step_size=chosen.step_size, inputs=starts,
                             events=events)
    reference = mill.stand_system(fmus, chosen, mode)
    for qualified, value in mill.consistent_starts(reference, chosen, mode).items():
        if qualified not in inputs:
            reference.set_start(qualified, value)
    result = reference.run(stop_time, chosen.step_size, inputs=inputs, events=events,
                           coupling="jacobi", order=mill.order_of(reference), progress=False)
    return archive, chosen.step_size, {name: float(result[name][-1]) for name in STAND_NAMES}
