"""The pump-controlled AGC cylinder: plant physics (:mod:`fmu_plant.physics`) and its FMU."""
