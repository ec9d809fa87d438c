"""What a calibration changes in the loop: a loop scenario with the adaptive controller and the
PID, through the FMUs in the project's master, on the nominal plant and on the fitted one.

The plant gets the fitted values; the controllers keep their nominal model of the plant (what
they would run on the machine before anyone tells them the calibration), so the comparison shows
how the machine as measured differs from the machine as assumed; ``controller_nominal`` also
gives the adaptive controller the fitted values as its nominal ones, as ``--controller-nominal``
does.
"""
from __future__ import annotations

from orchestrator.experiment import metrics, scenario as scenarios
from orchestrator.experiment.loop import loop_system
from orchestrator.experiment.parameters import controller_names

CONTROLLERS = ("adaptive", "pid")


def compare(fmu_dir, fitted: dict, scenario: str = "load-step", sensors: str = "realistic",
            controllers=CONTROLLERS, controller_nominal: bool = False) -> dict:
    """``{(controller, "nominal"|"fitted"): (Result, metrics)}`` of ``scenario``."""
    chosen = scenarios.load(scenario)
    loads = chosen.event_times("plant.F_load")
    out = {}
    for controller in controllers:
        for label, plant in (("nominal", {}), ("fitted", dict(fitted))):
            sets = {"plant": plant}
            if controller_nominal and label == "fitted":
                names = controller_names(controller)
                sets["controller"] = {k: v for k, v in plant.items() if k in names}
            system = loop_system(fmu_dir, controller, sets, None, sensors=sensors)
            result = chosen.run(system, progress=False, meta={"controller": controller})
            out[controller, label] = (result, metrics.from_result(
                result, t_load=loads[0] if loads else None))
    return out
