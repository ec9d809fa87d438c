"""The per-step calls of the slave core (:mod:`fmu_common.core`) on the state they read.

A master calls ``doStep``, ``fmi2GetReal`` and ``fmi2SetReal`` of every FMU at every step.
Their checks read the core's mode, clock and input bounds; as attributes of the slave (a plain
Python object) each read is a dictionary lookup and each number a boxed float. Here they are
the fields of one :class:`CallState` per slave, C fields when compiled (``calls.pxd``), and the
calls are functions here, bound as the core's methods (``SlaveCore.do_step = do_step``: a
compiled function, where a method would add a call): one attribute read per call
(``slave._calls``), then C. The core keeps its names (``_mode``, ``_time``, ...) as
properties over these fields, so that everything else reads as before. Standard library only;
the ``.py`` is the source and the fallback, with the same results.
"""
from __future__ import annotations

import math
import traceback

_INF = math.inf

#: the core's modes, by the number :attr:`CallState.mode` holds
MODES = ("instantiated", "initialization", "step", "terminated")
INITIALIZATION, STEP, TERMINATED = 1, 2, 3
#: The shortest communication step a model takes [s]. A shorter one only moves the FMU's clock
#: and is added to the next step (:func:`advance`): 1e-9 s is six orders of magnitude below
#: the 1 ms the models are made for and three below the plant's fastest motion (the bristles
#: relax in microseconds), so no output changes by more than rounding, and no law sees a sample
#: interval so short that its arithmetic (a difference quotient, a mean flow over the step)
#: would be mostly rounding error.
MIN_STEP = 1e-9


class CallState:
    """What the per-step calls read: the mode (an index of :data:`MODES`), whether ``doStep``
    may take its fast path (``ready``: in step mode, nothing to tell, refuse or report), the
    end of the last step (``time``; ``time_known`` false before FMI 3's first step), the
    carried remainder of steps below :data:`MIN_STEP`, whether the model checks its own
    results (``checks``), the instance's variables (``values``, its ``__dict__``; not those
    held as C fields of a model's record: ``SlaveCore._record``), their names by value
    reference (``names``) and the inputs by value reference (``inputs``: ``(name, low, high,
    in_record)`` or None)."""

    def __init__(self, values, names, inputs):
        self.mode = 0
        self.ready = False
        self.time_known = True
        self.checks = False
        self.time = 0.0
        self.carry = 0.0
        self.values = values
        self.names = names
        self.inputs = inputs


def do_step(slave, current_time, step_size):
    """``doStep`` (``SlaveCore.do_step``, bound as its method): the guards only when the mode
    or a message asks for them (``calls.ready`` false), the step size and the communication
    point, then :func:`advance`. Never raises: an exception is logged and the step refused."""
    try:
        calls = slave._calls
        if not calls.ready:
            if not slave._guard("DoStep", ("step",)):
                return False
            if slave._failure:
                slave.log_error(f"doStep refused: {slave._failure}")
                return False
            if slave._pending:
                message, slave._pending = slave._pending, ""
                slave.log_error(f"doStep at t = {current_time!r} refused: {message}")
                return False
        # a positive finite number (NaN fails every comparison)
        if not (isinstance(step_size, (int, float)) and 0.0 < step_size < _INF):
            slave.log_error(f"communicationStepSize = {step_size!r} must be a positive finite "
                            "number; step refused")
            return False
        if not (isinstance(current_time, (int, float)) and -_INF < current_time < _INF):
            return _wrong_point(slave, current_time)
        return advance(slave, calls, current_time, step_size)
    except Exception:  # never let an exception reach the binary
        slave.log_error(f"doStep at t = {current_time!r} failed:\n" + traceback.format_exc())
        return False


def advance(slave, calls, current_time, step_size):
    """``doStep``'s work once the mode and the step size are checked: the communication point
    against the clock (hosts round times, libcosim to nanoseconds: a tolerance), a step below
    :data:`MIN_STEP` carried, and the model's own step where it checks its own results; else
    the core's checked step (``slave._checked_step``). True when the step was taken."""
    tolerance = 1e-9 + 1e-6 * step_size
    if calls.time_known and abs(current_time - calls.time) > tolerance:
        return _wrong_point(slave, current_time)
    # A step far below anything a model here resolves (a host's rounding remainder:
    # OMSimulator's time + h sums end a 3 s run with a step of 2.2e-13 s) is no step of the
    # model: the clock moves, every variable holds, and the interval is added to the next
    # step, which starts where the model's last step ended.
    carried = calls.carry
    if step_size + carried < MIN_STEP:
        calls.carry = carried + step_size
        calls.time, calls.time_known = current_time + step_size, True
        return True
    if not calls.checks:
        return slave._checked_step(current_time, step_size, carried)
    # The model checks its own results (SlaveCore.step): it writes nothing unless every
    # variable it sets is finite, and a refusal or an exception leaves them all as they were,
    # so there is nothing to snapshot, check or roll back here.
    refusal = slave.step(current_time - carried, step_size + carried)
    if refusal:
        slave.log_error(f"doStep at t = {current_time!r} refused: {refusal}; state kept")
        return False
    calls.time, calls.time_known = current_time + step_size, True
    calls.carry = 0.0
    return True


def _wrong_point(slave, current_time):
    """Refuse a step whose ``currentCommunicationPoint`` is not where the last one ended
    (or is not a finite number): logged, False."""
    slave.log_error(f"currentCommunicationPoint = {current_time!r} but the last step ended at "
                    f"t = {slave._time!r}; step refused (use "
                    f"{slave.CALLS['SetFMUstate or Reset']} to go back)")
    return False


def get_real(slave, vrs):
    """``fmi2GetReal`` (``SlaveCore.get_real``): the values of the value references ``vrs``;
    in initialization mode the outputs follow the current parameters and inputs first
    (``slave._initial_outputs``). Never raises: NaN for each on an exception, logged."""
    try:
        calls = slave._calls
        if calls.mode == INITIALIZATION:
            slave._initial_outputs()
        names, values = calls.names, calls.values
        result = []
        for vr in vrs:
            name = names[vr]
            value = values.get(name)
            if value is None:  # not in the instance dict: a record's C field, FMI 3's time
                value = getattr(slave, name)
            result.append(value)
        return result
    except Exception:  # never let an exception reach the binary
        slave.log_error(f"{slave.CALLS['GetReal']} of {list(vrs)!r} failed:\n"
                        + traceback.format_exc())
        return [math.nan] * len(vrs)


def set_real(slave, vrs, values):
    """``fmi2SetReal`` (``SlaveCore.set_real``): an input within its bounds is stored at once
    (one lookup, two comparisons, one store: into the instance dict, or the C field of the
    model's record that holds it); anything else goes to ``slave._set_one``, which
    checks it (and refuses every value after Terminate). Never raises: logged."""
    try:
        calls = slave._calls
        inputs = calls.inputs if calls.mode != TERMINATED else ()
        store = calls.values
        names = calls.names
        count = len(inputs)
        for vr, value in zip(vrs, values):
            if 0 <= vr < count:
                entry = inputs[vr]
                if entry is not None:
                    name, low, high, field = entry
                    number = value  # a C double when compiled (a non-number raises: logged)
                    if low <= number <= high:
                        if field:   # a C field of the model's record (SlaveCore._record)
                            setattr(slave, name, number)
                        else:
                            store[name] = value
                        continue
            slave._set_one(names[vr], value)
    except Exception:  # never let an exception reach the binary
        slave.log_error(f"{slave.CALLS['SetReal']} failed:\n" + traceback.format_exc())
