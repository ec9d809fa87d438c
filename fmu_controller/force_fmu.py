"""ForceController.fmu: fixed roll-force rolling (:mod:`fmu_controller.force`).

Registration only: the law is in :mod:`fmu_controller.force`, the FMI handling in
:mod:`fmu_common.slave`. Wiring: ``stand.F -> force.F_m`` (load cell), ``plant.p_L -> force.p_L``,
``force.v -> plant.v`` (instead of a position controller).
"""
from fmu_common.slave import GuardedSlave as Fmi2Slave  # "(Fmi2Slave):"
from fmu_controller import force


class ForceController(Fmi2Slave):
    """PI roll-force controller with leakage feedforward for the pump-driven AGC cylinder."""

    description = ("Fixed roll-force rolling: PI force loop on the load cell (or the load "
                   "pressure) with leakage feedforward through the dead-zone inverse, driving "
                   "the AGC pump (output v)")
    PARAMETERS = force.PARAMETERS
    INPUTS = force.INPUTS
    INPUT_LIMITS = force.INPUT_LIMITS
    OUTPUTS = force.OUTPUTS
    LOCALS = force.STATES

    def validate(self):
        return super().validate() or force.validate(self.parameter_values())

    def initialize(self):
        self.params = self.parameter_values()
        force.reset(self, self.params)

    def after_restore(self):
        self.params = self.parameter_values()

    def step(self, current_time, step_size):
        force.update(self, self.params, step_size)
