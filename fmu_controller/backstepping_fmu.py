"""BacksteppingController.fmu: traditional backstepping (:mod:`fmu_controller.backstepping`).

Registration only: the law is in :mod:`fmu_controller.backstepping`, the ports and FMI handling
in :mod:`fmu_controller.controller_slave`. Ports, units and parameters follow ``INTERFACE.md``.
"""
from fmu_controller import backstepping
from fmu_controller.controller_slave import ControllerSlave as Fmi2Slave  # "(Fmi2Slave):"


class BacksteppingController(Fmi2Slave):
    """Traditional backstepping with fixed nominal parameters for the AGC cylinder."""

    description = ("Traditional backstepping position control of the pump-controlled AGC "
                   "cylinder (baseline of Qiu et al., Actuators 2025, 14, 618, Section 3): fixed "
                   "nominal parameters, no friction or dead-zone compensation")
    LAW = backstepping
