"""The FMI layer every agc-cosim FMU bundles: the version-neutral slave core and its adapters."""

# a compiled module that cannot load here runs from its .py (fmu_common.model_core)
from fmu_common.model_core import fall_back_to_source

fall_back_to_source(__name__)
