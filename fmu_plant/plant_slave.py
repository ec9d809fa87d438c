"""The plant FMU's slave base: :class:`fmu_common.slave.GuardedSlave` on the record of the plant's
variables.

``AgcPlant.fmu``'s script derives from :class:`PlantSlave` (imported as ``Fmi2Slave``: the
binary looks for ``class AgcPlant(Fmi2Slave):``). Its inputs, state, outputs and sensor
variables are then the C fields of :class:`fmu_plant.sensors.MeasuredPlant` (compiled core),
which the physics' step and the sensors' sample read and write as C doubles; its parameters
stay in the instance dictionary. A module of its own, never compiled
(``orchestrator.build.compile_core.SLAVE_MODULES``): the FMI 3.0 build rebuilds slave classes
from their source (:func:`fmu_common.core.model_of`).
"""
from fmu_common.slave import GuardedSlave
from fmu_plant.sensors import MeasuredPlant


class PlantSlave(GuardedSlave, MeasuredPlant):
    """A slave whose plant and sensor variables are the fields of :class:`MeasuredPlant`."""
