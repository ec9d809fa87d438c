"""AgcPlant.fmu: the pump-controlled AGC cylinder as an FMI 2.0 Co-Simulation slave.

Registration only: the equations are in :mod:`fmu_plant.physics`, the FMI state machine and
checks in :mod:`fmu_common.slave`, the measurement model in :mod:`fmu_plant.sensors` (its
parameters default to ideal sensors: then ``x_m``, ``xdot_m``, ``p_L_m`` equal ``x``, ``xdot``,
``p_L``). Ports, units and parameters follow ``INTERFACE.md``. Sensors are measured outputs of
the plant, not an FMU of their own: an FMU between plant and controller would add one more sample
of delay in every Jacobi master, and one more FMU pair of overhead.
"""
from fmu_common.variables import Var
from fmu_plant import physics, sensors
# the binary looks for "(Fmi2Slave):"; the slave is also the record of the plant's variables
from fmu_plant.plant_slave import PlantSlave as Fmi2Slave


class AgcPlant(Fmi2Slave):
    """Pump-controlled hydraulic AGC cylinder with asymmetric dead zone and LuGre friction."""

    description = ("Pump-controlled hydraulic AGC cylinder of an electrode rolling mill: dead "
                   "zone, servo pump, compressible oil column with leakage, LuGre friction "
                   "(Qiu et al., Actuators 2025, 14, 618)")
    PARAMETERS = physics.PARAMETERS + sensors.PARAMETERS
    LOCALS = sensors.STATES
    INPUTS = (
        Var("v", "V", 0.0, "Drive command voltage, the dead-zone input v(t)"),
        Var("F_load", "N", 0.0, "External load force on the piston, opposing extension "
                                "(rolling force)"),
        Var("k_load", "N/m", 0.0, "Stiffness dF/dx of the load about x_load: the plant applies "
                                  "F_load + k_load*(x - x_load) inside its step (0: F_load)"),
        Var("x_load", "m", 0.0, "Piston position at which F_load was evaluated (with k_load)"),
    )
    INPUT_LIMITS = {"v": 1e3, "F_load": 1e9, "k_load": 1e12, "x_load": 10.0}
    OUTPUTS = (
        Var("x", "m", 0.0, "Piston displacement x_c (state x1)"),
        Var("xdot", "m/s", 0.0, "Piston velocity (state x2)"),
        Var("p_L", "Pa", 0.0, "Load pressure; x3 = p_L*A_c/m_c"),
        Var("F_f", "N", 0.0, "LuGre friction force"),
        Var("z", "m", 0.0, "LuGre mean bristle deflection"),
        Var("u", "V", 0.0, "Dead-zone output u(t) = DZ(v)"),
        Var("q_L", "m3/s", 0.0, "Pump load flow D_p*K_m*u"),
    ) + sensors.OUTPUTS

    def validate(self):
        values = self.parameter_values()
        return physics.validate_parameters(values) or sensors.validate(values)

    def initialize(self):
        self.after_restore()
        self._publish((self.x_start, self.xdot_start, self.p_L_start, self.z_start))
        sensors.reset(self, self.params, self.x, self.xdot, self.p_L)

    def after_restore(self):
        values = self.parameter_values()
        self.params = physics.Plant(values)  # the typed parameters: its step reads no dict
        self._sensors = sensors.Sensors(values)
        # this class's step (below) is all or nothing (SlaveCore.step); a subclass's own step
        # is checked by the core
        self._checks_own_results = type(self).step is AgcPlant.step

    # All or nothing: the physics' results (checked finite) are held in the Plant, the sensors
    # sample the new state (written only when finite), then the state is written; a refusal at
    # either leaves every variable as it was. A compiled function bound as the method.
    step = sensors.measured_step

    def _publish(self, state):
        # the order of physics.OUTPUT_NAMES
        (self.x, self.xdot, self.p_L, self.z, self.F_f, self.u,
         self.q_L) = physics.output_values(state, (self.v, self.F_load), self.params)
