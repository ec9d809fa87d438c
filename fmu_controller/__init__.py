"""Position controllers of the AGC cylinder and their FMUs: the paper's adaptive backstepping,
traditional backstepping and PID, all with the ports of INTERFACE.md."""

# a compiled module that cannot load here runs from its .py (fmu_common.model_core)
from fmu_common.model_core import fall_back_to_source

fall_back_to_source(__name__)
