"""The FMI slave shared by the three controller FMUs: a law module wrapped in :class:`GuardedSlave`.

A controller FMU script only names its law::

    from fmu_controller import pid
    from fmu_controller.controller_slave import ControllerSlave as Fmi2Slave

    class PidController(Fmi2Slave):
        LAW = pid

The law module (``pid``, ``backstepping``, ``adaptive``) provides ``PARAMETERS``, ``STATES``,
``OUTPUTS``, ``GAIN_SETS``, optionally ``EXTRA_INPUTS`` (inputs beyond the contract's four,
read from the slave by the law) and their ``EXTRA_INPUT_LIMITS``, ``validate(p)``, ``reset(s, p, x_ref, x, xdot, p_L)`` and
``update(s, p, x_ref, x, xdot, p_L, dt)``; its states and outputs live as attributes of the slave
itself, registered as FMI locals and outputs, so ``getFMUstate`` captures every one of them and
a non-finite result is rolled back by :class:`GuardedSlave` (the last good ``v`` stays).

The ports are those of INTERFACE.md (:mod:`fmu_controller.common`); outputs change in
``doStep`` only (no direct feedthrough). The variable lists are built from ``LAW`` when the slave
is instantiated.
"""
from __future__ import annotations

from fmu_common.slave import GuardedSlave
from fmu_controller import common


class ControllerSlave(GuardedSlave):
    """Base of the controller FMUs: set ``LAW`` to the law module in the subclass."""

    LAW = None
    INPUTS = common.INPUTS
    INPUT_LIMITS = common.INPUT_LIMITS

    def __init__(self, **kwargs):
        law = self.LAW
        if law is None:
            raise TypeError(f"{type(self).__name__} must set LAW to a law module")
        # Instance attributes, read by GuardedSlave.__init__ to register the variables. Not an
        # __init_subclass__: GuardedSlave's one must see the script's class statement as its
        # caller (pythonfmu workaround, fmu_common.pythonfmu_workarounds).
        self.PARAMETERS = tuple(law.PARAMETERS)
        self.INPUTS = (common.inputs(getattr(law, "INPUT_NOTES", None))
                       + tuple(getattr(law, "EXTRA_INPUTS", ())))
        self.INPUT_LIMITS = {**common.INPUT_LIMITS, **getattr(law, "EXTRA_INPUT_LIMITS", {})}
        self.OUTPUTS = common.OUTPUTS + tuple(law.OUTPUTS)
        self.LOCALS = tuple(law.STATES)
        super().__init__(**kwargs)

    def validate(self) -> list[str]:
        errors = super().validate()  # domains (and magnitudes) of every parameter
        return errors or list(self.LAW.validate(self.parameter_values()))

    def initialize(self) -> None:
        self.params = self._law_parameters()
        self.LAW.reset(self, self.params, self.x_ref, self.x, self.xdot, self.p_L)

    def after_restore(self) -> None:
        self.params = self._law_parameters()

    def _law_parameters(self):
        """The law's parameter mapping: in its own form (``LAW.Parameters``) where it has one."""
        return getattr(self.LAW, "Parameters", dict)(self.parameter_values())

    def step(self, current_time, step_size):
        self.LAW.update(self, self.params, self.x_ref, self.x, self.xdot, self.p_L, step_size)
