"""AdaptiveBacksteppingController.fmu: the paper's controller (:mod:`fmu_controller.adaptive`).

Registration only: the law is in :mod:`fmu_controller.adaptive`, the ports and FMI handling in
:mod:`fmu_controller.controller_slave`. Ports, units and parameters follow ``INTERFACE.md``.
"""
from fmu_controller import adaptive
# "(Fmi2Slave):" for the binary; the slave is also the record of the law's variables
from fmu_controller.controller_slave import AdaptiveSlave as Fmi2Slave


class AdaptiveBacksteppingController(Fmi2Slave):
    """Adaptive backstepping with LuGre observer and dead-zone inverse for the AGC cylinder."""

    description = ("Adaptive backstepping position control of the pump-controlled AGC cylinder "
                   "with a LuGre bristle observer, friction and dead-zone adaptation and a smooth "
                   "dead-zone inverse (Qiu et al., Actuators 2025, 14, 618)")
    LAW = adaptive
