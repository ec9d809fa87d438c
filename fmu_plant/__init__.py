"""The pump-controlled AGC cylinder: plant physics (:mod:`fmu_plant.physics`) and its FMU."""

# a compiled module that cannot load here runs from its .py (fmu_common.model_core)
from fmu_common.model_core import fall_back_to_source

fall_back_to_source(__name__)
