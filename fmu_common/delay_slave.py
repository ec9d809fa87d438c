"""A :class:`~fmu_common.slave.GuardedSlave` that carries a transport delay in its FMU state.

The delay line (:class:`fmu_common.delay.MaterialDelay`) is not a scalar FMI variable; its three
lists go into the state dictionary beside the variables (``fmi2GetFMUstate``; JSON keeps floats
bit for bit in ``fmi2SerializeFMUstate``), copied both ways so a stored state never changes.
"""
from __future__ import annotations

from fmu_common.delay import MaterialDelay
from fmu_common.slave import GuardedSlave

_KEY = "_delay_buffer"


class DelaySlave(GuardedSlave):
    """Base of the FMUs with a gauge delay: ``self.delay`` is set up by :meth:`make_delay`."""

    def make_delay(self, distance: float) -> MaterialDelay:
        self.delay = MaterialDelay(distance)
        return self.delay

    def running(self) -> bool:
        return self._mode in ("step", "terminated") and not self._failure

    def _get_fmu_state(self):
        state = super()._get_fmu_state()
        if state and self.running():
            state[_KEY] = self.delay.to_state()
        return state

    def after_restore(self):
        buffer = self.__dict__.pop(_KEY, None)
        if self.running():
            self.prepare()
            if buffer is not None:
                self.delay.from_state(buffer)

    def prepare(self) -> None:
        """Derive what the step needs from the parameters (caches, the delay line)."""
