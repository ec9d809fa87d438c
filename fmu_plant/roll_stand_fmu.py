"""RollStand.fmu: the roll stand with a coated electrode foil in the gap (FMI 2.0 CS slave).

Registration only: the equations are in :mod:`fmu_plant.stand`, the gauge's transport delay in
:mod:`fmu_common.delay`, the thickness gauge's and the load cell's measurement model in
:mod:`fmu_plant.mill_sensors` (ideal by default: ``h_gauge_m == h_gauge``, ``F_m == F``), the
FMI state machine and checks in :mod:`fmu_common.slave`.

Wiring to the cylinder (AgcPlant): ``plant.x -> stand.x``, ``stand.F -> plant.F_load``,
``stand.k_F -> plant.k_load``, ``stand.x_F -> plant.x_load``: the plant follows the force
linearised about the position it was solved at inside its step, so the stiff strip never lags.
"""
from fmu_common.delay_slave import DelaySlave as Fmi2Slave  # the binary looks for "(Fmi2Slave):"
from fmu_common.variables import Var
from fmu_plant import mill_sensors, stand


class RollStand(Fmi2Slave):
    """Roll stand: mill stretch, electrode compaction (Meyer et al. 2017), gauge delay."""

    description = ("Roll stand of an electrode calender: gaugemeter mill stretch, coated foil "
                   "compacted by the line load (Meyer et al. 2017), force solved at every "
                   "communication point, thickness gauge downstream, coating-weight and "
                   "backup-roll eccentricity disturbances")
    PARAMETERS = stand.PARAMETERS + mill_sensors.PARAMETERS
    LOCALS = mill_sensors.STATES
    INPUTS = (
        Var("x", "m", 0.0, "AGC piston displacement (extension closes the gap)"),
        Var("v_strip", "m/s", 0.5, "Strip speed through the gap (>= 0; a negative value is "
                                   "taken as 0)"),
    )
    INPUT_LIMITS = {"x": 10.0, "v_strip": 100.0}
    OUTPUTS = (
        Var("F", "N", 0.0, "Roll force (load cell), opposing the piston's extension: wire to "
                           "plant.F_load"),
        Var("k_F", "N/m", 0.0, "dF/dx at x_F, mill and strip in series: wire to plant.k_load"),
        Var("x_F", "m", 0.0, "Piston position F was solved at: wire to plant.x_load"),
        Var("h", "m", 0.0, "Exit thickness (after springback)"),
        Var("h_gap", "m", 0.0, "Thickness in the loaded gap, S + F/M"),
        Var("eps", "1", 0.0, "Exit porosity of the coating"),
        Var("rho_c", "kg/m3", 0.0, "Exit coating density rho_solid*(1 - eps)"),
        Var("h_gauge", "m", 0.0, "Thickness under the gauge gauge_distance downstream"),
        Var("tau_gauge", "s", 0.0, "Transport delay of the gauge now (time since the gauged "
                                   "material was in the gap)"),
        Var("S", "m", 0.0, "Unloaded roll gap gap_offset - x + ecc"),
        Var("H", "m", 0.0, "Entry thickness of the strip at the gap"),
        Var("w_c", "kg/m2", 0.0, "Entry coating weight of one side at the gap"),
        Var("q", "N/m", 0.0, "Line load F/width"),
        Var("ecc", "m", 0.0, "Backup-roll eccentricity at the gap (gap opening)"),
        Var("s_strip", "m", 0.0, "Strip length that has passed the gap"),
    ) + mill_sensors.OUTPUTS

    def validate(self):
        values = self.parameter_values()
        return stand.validate_parameters(values) or mill_sensors.validate(values)

    def initialize(self):
        self.prepare()
        self.s_strip = self.s_start
        self._publish(0.0)
        self.delay.reset(self.s_strip, self.time, self.h, self.v_strip)
        self.h_gauge, self.tau_gauge = self.h, self.delay.delay(self.s_strip, self.time)
        mill_sensors.reset(self, self.params, self.h_gauge, self.F)

    def prepare(self):
        self.params = self.parameter_values()
        self._profile = stand.coating_profile(self.params)
        self.make_delay(self.params["gauge_distance"])
        self._warned = False

    def _publish(self, guess):
        (self.F, self.k_F, self.x_F, self.h, self.h_gap, self.eps, self.rho_c, self.S, self.H,
         self.w_c, self.q, self.ecc) = stand.roll(self.x, self.s_strip, self.params,
                                                  self._profile, guess)

    def step(self, current_time, step_size):
        speed = self.v_strip
        if speed < 0.0:
            if not self._warned:
                self.log_warning(f"v_strip = {speed!r} < 0 taken as 0 (the strip stops)")
                self._warned = True
            speed = 0.0
        self.s_strip += speed * step_size
        self._publish(self.F)
        end = current_time + step_size
        if self.h == self.h and self.s_strip == self.s_strip:  # not NaN: else rolled back
            self.delay.push(self.s_strip, end, self.h)
            self.h_gauge = self.delay.read(self.s_strip)
            self.tau_gauge = self.delay.delay(self.s_strip, end)
            mill_sensors.measure(self, self.params, self.h_gauge, self.F, step_size)
