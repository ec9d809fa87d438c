"""Outputs that are right during initialization mode, for hosts that read them there.

FMI 2.0 lets a host call ``fmi2GetReal`` in initialization mode for the initial unknowns
(every output here: ``InitialUnknowns``). :class:`~fmu_common.slave.GuardedSlave` computes its
outputs at ``fmi2ExitInitializationMode`` only, so before that they read as their declared
start values (0). The project's master reads them after each exit (in reverse coupling order);
libcosim passes the values it reads *during* initialization to the connected inputs and starts
stepping on them. This base class computes the outputs from the current parameters and inputs
whenever they are read in initialization mode (every ``initialize`` here is idempotent: it only
sets the initial state from parameters and inputs), so both hosts start from the same point.
"""
from __future__ import annotations

from fmu_common.slave import GuardedSlave


class InitialOutputsSlave(GuardedSlave):
    """A GuardedSlave whose outputs are computed when read in initialization mode."""

    def get_real(self, vrs):
        if self._mode == "initialization":
            try:
                if not self.validate():
                    self.initialize()
            except Exception:  # noqa: BLE001 - reported at fmi2ExitInitializationMode
                pass
        return super().get_real(vrs)
