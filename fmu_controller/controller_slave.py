"""The FMI slave shared by the three controller FMUs: a law module wrapped in :class:`GuardedSlave`.

A controller FMU script only names its law::

    from fmu_controller import pid
    from fmu_controller.controller_slave import ControllerSlave as Fmi2Slave

    class PidController(Fmi2Slave):
        LAW = pid

The law module (``pid``, ``backstepping``, ``adaptive``) provides ``PARAMETERS``, ``STATES``,
``OUTPUTS``, ``GAIN_SETS``, optionally ``EXTRA_INPUTS`` (inputs beyond the contract's four,
read from the slave by the law) and their ``EXTRA_INPUT_LIMITS``, ``validate(p)``,
``reset(s, p, x_ref, x, xdot, p_L)`` and ``update(s, p, x_ref, x, xdot, p_L, dt)``; its
states and outputs live as attributes of the slave itself, registered as FMI locals and
outputs, so ``getFMUstate`` captures every one of them and a non-finite result is refused with
the last good ``v`` kept: rolled back by :class:`GuardedSlave`, or, for a law whose
``checks_own_results(p)`` is true, never written (its ``update`` is all or nothing and returns
why it refused: :meth:`fmu_common.core.SlaveCore.step`).

The adaptive controller's script derives from :class:`AdaptiveSlave`, whose law variables are
the C fields of its law's record (:class:`fmu_controller.reference_model.LawVariables`).

The ports are those of INTERFACE.md (:mod:`fmu_controller.common`); outputs change in
``doStep`` only (no direct feedthrough). The variable lists are built from ``LAW`` when the slave
is instantiated.
"""
from __future__ import annotations

from fmu_common.slave import GuardedSlave
from fmu_controller import common
from fmu_controller.reference_model import LawVariables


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
        self.after_restore()
        self.LAW.reset(self, self.params, self.x_ref, self.x, self.xdot, self.p_L)

    def after_restore(self) -> None:
        self.params = self._law_parameters()
        # what the step calls: the law's update, or the function it comes to with these
        # parameters where the law says (update_for: one call less per step)
        update_for = getattr(self.LAW, "update_for", None)
        self._update = update_for(self.params) if update_for else self.LAW.update
        # a law whose update is all or nothing says so (SlaveCore.step); the others, and a
        # subclass's own step, are checked by the core. From the parameters, so also after a
        # restored FMU state of other parameters (state_feedback decides it).
        checks = getattr(self.LAW, "checks_own_results", None)
        self._checks_own_results = bool(type(self).step is ControllerSlave.step and checks
                                        and checks(self.params))

    def _law_parameters(self):
        """The law's parameter mapping: in its own form (``LAW.Parameters``) where it has one."""
        return getattr(self.LAW, "Parameters", dict)(self.parameter_values())

    #: the law's update on this slave (a compiled function bound as the method)
    step = common.slave_step


class AdaptiveSlave(ControllerSlave, LawVariables):
    """The adaptive controller's slave: a :class:`ControllerSlave` that is also the record of
    its law's variables (:class:`fmu_controller.reference_model.LawVariables`, C doubles when
    compiled), so that a sample of the default path copies them in and out in C instead of
    reading and writing 26 attributes of the instance dictionary, and reads its extra inputs
    ``F_load`` and ``k_load`` there too. Its other variables (the contract's inputs, which the
    step reads as objects, and the full-state path's estimates) stay in the dictionary. To the
    FMI calls, the FMU state and every other reader they are attributes like any other."""
