"""GaugeController.fmu: gaugemeter and monitor AGC writing x_ref (:mod:`fmu_controller.gauge`).

Registration only: the law is in :mod:`fmu_controller.gauge`, the predictor's delay line in
:mod:`fmu_common.delay`, the FMI handling in :mod:`fmu_common.slave`. Wiring:
``stand.F -> gauge.F_m``, ``plant.x -> gauge.x``, ``stand.h_gauge -> gauge.h_gauge``,
``stand.s_strip -> gauge.s_strip``, ``gauge.x_ref -> controller.x_ref``.
"""
from fmu_common.delay_slave import DelaySlave as Fmi2Slave  # the binary looks for "(Fmi2Slave):"
from fmu_controller import gauge


class GaugeController(Fmi2Slave):
    """Gaugemeter AGC with a monitor (Smith predictor) and eccentricity compensation."""

    description = ("Gauge control of a roll stand: set-up, gaugemeter AGC (mill-stretch "
                   "compensation from the measured force), monitor AGC on the delayed gauge "
                   "through a Smith predictor, backup-roll eccentricity estimate; writes x_ref")
    PARAMETERS = gauge.PARAMETERS
    INPUTS = gauge.INPUTS
    INPUT_LIMITS = gauge.INPUT_LIMITS
    OUTPUTS = gauge.OUTPUTS
    LOCALS = gauge.STATES

    def validate(self):
        return super().validate() or gauge.validate(self.parameter_values())

    def initialize(self):
        self.prepare()
        gauge.reset(self, self.params, self.delay)

    def prepare(self):
        self.params = self.parameter_values()
        self.make_delay(self.params["gauge_distance_model"])

    def step(self, current_time, step_size):
        gauge.update(self, self.params, self.delay, current_time, step_size)
