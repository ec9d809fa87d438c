"""PidController.fmu: the position PID baseline (:mod:`fmu_controller.pid`).

Registration only: the law is in :mod:`fmu_controller.pid`, the ports and FMI handling in
:mod:`fmu_controller.controller_slave`. Ports, units and parameters follow ``INTERFACE.md``.
"""
from fmu_controller import pid
from fmu_controller.controller_slave import ControllerSlave as Fmi2Slave  # "(Fmi2Slave):"


class PidController(Fmi2Slave):
    """Position PID with conditional-integration anti-windup for the AGC cylinder."""

    description = ("Position PID of the pump-controlled AGC cylinder (baseline of Qiu et al., "
                   "Actuators 2025, 14, 618): derivative on the measured velocity, "
                   "conditional-integration anti-windup, 4th-order reference prefilter")
    LAW = pid
