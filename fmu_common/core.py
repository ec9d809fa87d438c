# cython: annotation_typing=False
# (compiled core: the annotations document; Cython would otherwise check them, e.g. reject
# the ABCMeta of a slave class passed as `cls: type`)
"""The version-neutral slave core of every agc-cosim FMU: what FMI 2 and FMI 3 share.

A model lists its variables as :class:`~fmu_common.variables.Var` rows (``PARAMETERS``,
``INPUTS``, ``OUTPUTS``, ``LOCALS``) and implements :meth:`SlaveCore.initialize` and
:meth:`SlaveCore.step` with its physics. This class owns everything FMI that does not depend on
the version, and imports neither binding (pythonfmu, pythonfmu3):

* the state machine (instantiated -> initialization -> step -> terminated) and its guards: a
  call out of order, a step size that is not a positive finite number, a
  ``currentCommunicationPoint`` that is not where the last step ended, setting an output, a local
  or (after initialisation) a fixed parameter are refused with a logged error;
* input and parameter checks: a non-finite or out-of-range input is refused (the last good value
  is kept) and the next ``doStep`` returns Discard naming it; impossible parameters are
  reported at ``ExitInitializationMode`` (the earliest call that sees them all), every output
  is then NaN and every later ``doStep`` is refused;
* a step whose result is not finite is rolled back and refused, so state is never corrupted;
* a step shorter than :data:`MIN_STEP` (a host's rounding remainder) is not passed to the model:
  the time moves, every variable holds, and the interval is added to the next step;
* no Python exception ever reaches the binary (it would become Fatal and the host's next call
  can crash): each callback logs the error and returns what means "not OK";
* every variable, the time and the mode in the FMU state, so a restore is exact.

The three calls a master makes at every step (``doStep``, ``fmi2GetReal``, ``fmi2SetReal``) and
the state they read are :mod:`fmu_common.calls`, compiled functions bound as this class's
methods; the state's names here (``_mode``, ``_time``, ``_carry``, ...) are properties over it.

A model's variables are instance attributes, in the instance dict, or C fields of a record its
slave class derives from (an extension type: ``fmu_controller.reference_model.LawVariables``,
``fmu_plant.sensors.MeasuredPlant`` in the compiled core), which its step reads and writes as C
doubles; :attr:`SlaveCore._record` names those, and every reader here takes them as attributes.

An FMI version is a thin adapter on top (:mod:`fmu_common.slave` for FMI 2,
:mod:`fmu_common.fmi3` for FMI 3): it derives from this class and from its binding's slave class,
turns a ``Var`` row into the binding's variable (:meth:`_make_variable`), names the calls in
messages (:attr:`CALLS`), maps log statuses and writes its version's modelDescription extras.
Variables are registered in one order (parameters, inputs, outputs, locals), so names and value
references are the same in both versions. :func:`model_of` turns a slave class declared over one
adapter back into its version-neutral model, for the other adapter.
"""
from __future__ import annotations

import math
import operator
import sys
import traceback
import types
from typing import NamedTuple, Optional

from fmu_common.calls import (  # noqa: F401 - MIN_STEP: named here by the docs and tests
    MIN_STEP, MODES, STEP, CallState, do_step, get_real, set_real)
from fmu_common.model_core import describe as describe_core
from fmu_common.variables import domain_error

_INF = math.inf
#: the variable groups in registration order (value references follow it)
KINDS = ("parameter", "input", "output", "local")


#: resources folder -> what describe_core said at the FMU's first instance in this process: a
#: master may take the FMU's modules out of sys.modules between instantiations
#: (orchestrator/master/isolation.py), and fmi2Reset creates the slave again outside of that
_CORE_INFO: dict = {}


def _core_info(resources) -> str:
    if resources not in _CORE_INFO:
        _CORE_INFO[resources] = describe_core(resources)
    return _CORE_INFO[resources]


class Experiment(NamedTuple):
    """A ``DefaultExperiment``: read by attribute, as both bindings' writers do."""

    start_time: Optional[float] = None
    stop_time: Optional[float] = None
    step_size: Optional[float] = None
    tolerance: Optional[float] = None


class SlaveCore:
    """State machine, checks, rollback and FMU state of an agc-cosim FMU (any FMI version)."""

    PARAMETERS: tuple = ()
    INPUTS: tuple = ()
    OUTPUTS: tuple = ()
    LOCALS: tuple = ()
    #: Inputs may not exceed these magnitudes ({name: limit}); a larger value is refused.
    INPUT_LIMITS: dict = {}
    default_experiment = Experiment(start_time=0.0, stop_time=3.0, step_size=1e-3)
    author = "agc-cosim developers"
    license = "MIT"
    version = "0.1.0"
    #: neutral call name -> the adapter's FMI name, used in messages
    CALLS = {name: name for name in (
        "SetupExperiment", "EnterInitializationMode", "ExitInitializationMode", "Terminate",
        "DoStep", "GetReal", "SetReal", "GetFMUstate", "SetFMUstate", "SetFMUstate or Reset")}

    def __init__(self, **kwargs):
        super().__init__(**kwargs)  # the binding's slave class
        #: what the per-step calls read, as C fields (fmu_common.calls); the names below
        #: (_mode, _time, ...) are properties over it
        self._calls = CallState(self.__dict__, [], [])
        self._startup_warning = ""
        self._startup_info = _core_info(getattr(self, "resources", None))
        self._mode = "instantiated"
        self._time = 0.0
        self._carry = 0.0
        self._failure = ""
        self._pending = ""
        self._by_name = {}          # name -> (Var, binding variable)
        self._kind_by_name = {}
        #: the variables held as C fields of a record the class derives from (a model's own
        #: record, e.g. fmu_controller.reference_model.LawVariables when compiled): not in the
        #: instance dict, read and written as attributes (inputs, outputs, locals; never a
        #: parameter: the check below refuses one)
        self._record = tuple(spec.name for spec in self.INPUTS + self.OUTPUTS + self.LOCALS
                             if record_field(type(self), spec.name))
        for kind, specs in zip(KINDS, (self.PARAMETERS, self.INPUTS, self.OUTPUTS, self.LOCALS)):
            for spec in specs:
                if spec.name in self.__dict__ or (hasattr(type(self), spec.name)
                                                  and spec.name not in self._record):
                    # (a class attribute too: the hot paths read variables from __dict__,
                    # but for the fields of a record)
                    raise ValueError(f"variable name {spec.name!r} clashes with an attribute")
                setattr(self, spec.name, float(spec.start))
                var = self._make_variable(spec, kind)
                self.register_variable(var)
                self._by_name[spec.name] = (spec, var)
                self._kind_by_name[spec.name] = kind
        # Hot paths of get/set: names by value reference, and the inputs with their bounds by
        # value reference (finite, so that a comparison refuses inf as well as NaN; both signs
        # stored, so that a set compares without negating a float) and whether a record holds
        # them.
        self._names_by_vr = [var.name for var in self.vars.values()]
        inputs = [None] * len(self._names_by_vr)
        for s in self.INPUTS:
            limit = min(self.INPUT_LIMITS.get(s.name, math.inf), sys.float_info.max)
            inputs[self._by_name[s.name][1].value_reference] = (s.name, -limit, limit,
                                                                  s.name in self._record)
        self._calls.names, self._calls.inputs = self._names_by_vr, inputs
        # What a step can change (outputs and locals: inputs and fixed parameters it cannot),
        # read in one C-level call for the rollback snapshot and the finiteness check: from the
        # instance dict (every other variable a plain instance attribute: checked above), or as
        # attributes of the instance when some are fields of a record (a dict does not hold them).
        self._dynamic = tuple(s.name for s in self.OUTPUTS + self.LOCALS)
        getter = operator.attrgetter if self._record else operator.itemgetter
        self._dynamic_of = getter(*self._dynamic) if len(self._dynamic) > 1 \
            else (lambda values: (getter(self._dynamic[0])(values),))
        #: the dynamic variables as the last doStep left them (its finiteness check read them),
        #: which is the next step's rollback snapshot as long as nothing else wrote them: only
        #: doStep sets it, in step mode, and the two ways into step mode (ExitInitializationMode,
        #: SetFMUstate) drop it
        self._saved = None
        self._apply_packed_start_values()

    #: start values an SSP export packs into its copy of the FMU (orchestrator/archives/ssp.py)
    START_VALUES_FILE = "start_values.json"

    def _apply_packed_start_values(self) -> None:
        """Take ``resources/start_values.json`` ({name: value} of parameters and inputs), when
        the FMU carries one, as this instance's start values: a host that applies no SSP
        parameter set (ecos with a plain ``init``) then runs the exported experiment. Values
        go through the same checks as any other: a bad one is reported at initialisation."""
        resources = getattr(self, "resources", None)
        if not resources:
            return
        try:
            import json
            import os

            path = os.path.join(resources, self.START_VALUES_FILE)
            if not os.path.isfile(path):
                return
            with open(path, encoding="utf-8") as handle:
                values = json.load(handle)
            settable = {s.name for s in self.PARAMETERS + self.INPUTS}
            for name, value in values.items():
                if name in settable:
                    setattr(self, name, float(value))
                else:
                    self._failure = f"{self.START_VALUES_FILE}: {name!r} is not settable"
        except Exception:  # never let an exception reach the binary
            self._failure = f"{self.START_VALUES_FILE}: {traceback.format_exc(limit=1)}"

    @property
    def time(self) -> float:
        """Where the model stands in time: the end of the last step, or the start time (0 when
        the binding does not pass it: pythonfmu3's fmi3EnterInitializationMode)."""
        return self._time if self._time is not None else 0.0

    # ---- the core's state, over the fields the per-step calls read (fmu_common.calls) -------
    @property
    def _mode(self) -> str:
        """instantiated, initialization, step or terminated"""
        return MODES[self._calls.mode]

    @_mode.setter
    def _mode(self, value: str) -> None:
        self._calls.mode = MODES.index(value)
        self._update_ready()

    @property
    def _time(self):
        """The end of the last step (None: not told, FMI 3: the first doStep sets it)."""
        calls = self._calls
        return calls.time if calls.time_known else None

    @_time.setter
    def _time(self, value) -> None:
        calls = self._calls
        calls.time_known = value is not None
        calls.time = 0.0 if value is None else value

    @property
    def _carry(self) -> float:
        """Steps below MIN_STEP not yet taken by the model (s)."""
        return self._calls.carry

    @_carry.setter
    def _carry(self, value: float) -> None:
        self._calls.carry = value

    @property
    def _checks_own_results(self) -> bool:
        """True (set by the model's ``initialize``) when its step checks its own results
        (:meth:`step`)."""
        return self._calls.checks

    @_checks_own_results.setter
    def _checks_own_results(self, value: bool) -> None:
        self._calls.checks = bool(value)
        self._saved = None  # a snapshot of before the change is no rollback point after it

    def _message(name):  # noqa: N805 - a property factory of the class body
        def get(self):
            return self.__dict__.get(name, "")

        def set_(self, value):
            self.__dict__[name] = value
            self._update_ready()

        return property(get, set_)

    #: once set, every doStep is refused with this message
    _failure = _message("_failure_message")
    #: a refused input: the next doStep is refused once
    _pending = _message("_pending_message")
    #: a warning from __init__, told at the first call: the binaries deliver messages queued in
    #: __init__ only at the next call (pythonfmu 0.7.0 crashes freeing one still queued)
    _startup_warning = _message("_startup_warning_message")
    #: which model core this FMU runs (compiled or Python), logged at the first call too
    _startup_info = _message("_startup_info_message")
    del _message

    def _update_ready(self) -> None:
        """Whether doStep may skip its guards: in step mode with nothing to tell or refuse."""
        d, calls = self.__dict__, self._calls
        calls.ready = calls.mode == STEP and not (
            d.get("_failure_message") or d.get("_pending_message")
            or d.get("_startup_warning_message") or d.get("_startup_info_message"))

    # ---- what an adapter implements ---------------------------------------------------
    def _make_variable(self, spec, kind: str):
        """The binding's variable object for the ``Var`` row ``spec`` of group ``kind``."""
        raise NotImplementedError

    def log_error(self, message: str) -> None:
        raise NotImplementedError

    def log_warning(self, message: str) -> None:
        raise NotImplementedError

    # ---- what a model implements ------------------------------------------------------
    def initialize(self) -> None:
        """Set the initial state and outputs from the (validated) parameters."""

    def parameter_values(self) -> dict:
        """``{name: value}`` of every parameter, the ``params`` mapping the physics takes."""
        return {spec.name: getattr(self, spec.name) for spec in self.PARAMETERS}

    def validate(self) -> list[str]:
        """Messages for impossible parameter values; the default checks each domain."""
        return [m for m in (domain_error(s.name, getattr(self, s.name), s.domain, s.limit)
                            for s in self.PARAMETERS) if m]

    def step(self, current_time: float, step_size: float) -> str | None:
        """Advance the model from ``current_time`` by ``step_size`` (inputs held); or return why
        it cannot (a message), and the step is refused with the state kept.

        By default the core keeps the outputs and locals as the last step left them, checks
        every one after the step and rolls a non-finite result back (:meth:`do_step`). A model
        whose step is all-or-nothing sets ``self._checks_own_results = True`` in
        :meth:`initialize`: its step computes everything before it writes anything, writes only
        when every value it sets is finite (else it returns which one was not: ``"produced v =
        nan"``), and leaves its variables as they were when it raises; the core then skips its
        snapshot and check, which read every dynamic variable at every step."""
        raise NotImplementedError

    def after_restore(self) -> None:
        """Recompute what is derived from restored variables (parameter caches, ...)."""

    # ---- state machine ------------------------------------------------------------------
    def _guard(self, call: str, allowed: tuple) -> bool:
        if self._startup_warning:
            self.log_warning(self._startup_warning)
            self._startup_warning = ""
        if self._startup_info:
            self.log(self._startup_info)
            self._startup_info = ""
        if self._mode in allowed:
            return True
        self.log_error(f"{self.CALLS[call]} is not allowed in mode '{self._mode}' (allowed in: "
                       f"{', '.join(allowed)}); call ignored")
        return False

    def setup_experiment(self, start_time=0.0, stop_time=None, tolerance=None):
        try:
            if not self._guard("SetupExperiment", ("instantiated",)):
                return
            if not math.isfinite(start_time):
                self._failure = f"startTime = {start_time!r} is not finite"
                self.log_error(self._failure)
                return
            self._time = float(start_time)
        except Exception:  # never let an exception reach the binary
            self.log_error(f"{self.CALLS['SetupExperiment']} failed:\n" + traceback.format_exc())

    def enter_initialization_mode(self):
        try:
            if self._guard("EnterInitializationMode", ("instantiated",)):
                self._mode = "initialization"
        except Exception:
            self.log_error(f"{self.CALLS['EnterInitializationMode']} failed:\n"
                           + traceback.format_exc())

    def exit_initialization_mode(self):
        try:
            if not self._guard("ExitInitializationMode", ("initialization",)):
                return
            self._mode = "step"
            self._saved = None
            errors = self.validate()
            if errors:
                self._failure = "impossible parameter: " + "; ".join(errors)
                self.log_error(self._failure)
                self._no_outputs()
                return
            self.initialize()
        except Exception:
            self._failure = "initialisation failed:\n" + traceback.format_exc()
            self.log_error(self._failure)

    def terminate(self):
        try:
            if self._guard("Terminate", ("step",)):
                self._mode = "terminated"
        except Exception:
            self.log_error(f"{self.CALLS['Terminate']} failed:\n" + traceback.format_exc())

    #: doStep (fmu_common.calls.do_step): the hot path of every FMU, a compiled function
    #: bound as this method
    do_step = do_step

    def _checked_step(self, current_time, step_size, carried):
        """The step of a model that does not check its own results: the dynamic variables as
        the last step left them are the snapshot, every one is checked after the step, and a
        result that is not finite is rolled back (called by ``calls.advance``)."""
        saved = self._saved
        if saved is None:
            saved = self._dynamic_of(self if self._record else self.__dict__)
        self._saved = None  # until this step has ended, one way or the other
        try:
            refusal = self.step(current_time - carried, step_size + carried)
        except Exception:
            self._restore_dynamic(saved)
            raise
        if refusal:  # the model could not take this step (its reason): keep the state
            self._restore_dynamic(saved)
            self.log_error(f"doStep at t = {current_time!r} refused: {refusal}; state kept")
            return False
        after = self._dynamic_of(self if self._record else self.__dict__)
        if not -_INF < sum(after) < _INF:  # a NaN or inf anywhere: the sum is not finite
            bad = [(n, v) for n, v in zip(self._dynamic, after) if not math.isfinite(v)]
            if bad:
                self._restore_dynamic(saved)
                name, value = bad[0]
                self.log_error(f"doStep at t = {current_time!r} produced {name} = "
                               f"{value!r}; step rolled back and refused")
                return False
        self._saved = after
        calls = self._calls
        calls.time, calls.time_known, calls.carry = current_time + step_size, True, 0.0
        return True

    def _restore_dynamic(self, saved):
        """Put the dynamic variables back to ``saved``, which is again the next snapshot."""
        if self._record:
            for name, value in zip(self._dynamic, saved):
                setattr(self, name, value)
        else:
            self.__dict__.update(zip(self._dynamic, saved))
        self._saved = saved
    # ---- variable access ------------------------------------------------------------------
    #: fmi2GetReal (fmu_common.calls.get_real)
    get_real = get_real

    def _initial_outputs(self) -> None:
        """Outputs read in initialization mode follow the current parameters and inputs.

        FMI lets a host read the initial unknowns (every output here) in initialization mode;
        libcosim and ecos pass what they read there to the connected inputs and start stepping
        on it. ``initialize`` only sets the initial state from parameters and inputs (it is
        idempotent), so running it at each such read gives every host the same start; with
        impossible parameters the outputs stay as they are (the error comes at exit).
        """
        try:
            if not self.validate():
                self.initialize()
        except Exception:  # reported at ExitInitializationMode, which runs the same code
            pass

    def _no_outputs(self) -> None:
        """Impossible parameters at ExitInitializationMode: every output is NaN, not a plausible
        number. pythonfmu cannot return an error status from ExitInitializationMode (an
        exception there becomes Fatal and frees the instance), and its binary drops every log
        message, errors included, when the host turned logging off; a host that reads the
        outputs then sees NaN instead of the zeros of an FMU that never ran, and each doStep
        returns Discard with the reason. (Read in initialization mode, while a host may still be
        setting parameters, the outputs are left as they are: FMUs initialised before this one
        must not refuse its outputs for what is this one's fault.)"""
        for spec in self.OUTPUTS:
            setattr(self, spec.name, math.nan)

    #: fmi2SetReal (fmu_common.calls.set_real): an input within its limits is stored at once;
    #: anything else is checked in _set_one
    set_real = set_real

    def _set_one(self, name, value):
        spec, _ = self._by_name[name]
        kind = self._kind_by_name[name]
        call = self.CALLS["SetReal"]
        if kind in ("output", "local"):
            self.log_error(f"{call} on {kind} {name!r} refused: only inputs and parameters can "
                           "be set")
            return
        if self._mode == "terminated":
            self.log_error(f"{call} on {name!r} refused after {self.CALLS['Terminate']}")
            return
        if kind == "parameter":
            if self._mode == "step":
                self.log_error(f"{call} on fixed parameter {name!r} refused after "
                               f"initialisation (set it before "
                               f"{self.CALLS['ExitInitializationMode']})")
                return
            message = domain_error(name, value, spec.domain, spec.limit)
            if message:  # stored, so that initialisation fails instead of running a default
                self.log_error(f"impossible parameter: {message}")
            setattr(self, name, value)
            return
        limit = self.INPUT_LIMITS.get(name, math.inf)
        if not (math.isfinite(value) and abs(value) <= limit):
            self._pending = (f"input {name} = {value!r} refused (must be finite and "
                             f"|{name}| <= {limit:g} {spec.unit}); kept {getattr(self, name)!r}")
            self.log_error(self._pending)
            return
        setattr(self, name, value)

    # ---- FMU state ------------------------------------------------------------------------
    def _snapshot(self):
        return {name: getattr(self, name) for name in self._by_name}

    def _get_fmu_state(self):
        try:
            state = self._snapshot()
            state.update(_mode=self._mode, _time=self._time, _failure=self._failure,
                         _pending=self._pending, _carry=self._carry)
            return state
        except Exception:
            self.log_error(f"{self.CALLS['GetFMUstate']} failed:\n" + traceback.format_exc())
            return {}

    def _set_fmu_state(self, state):
        try:
            if not state:
                self.log_error(f"{self.CALLS['SetFMUstate']}: empty state refused")
                return
            self._saved = None
            for name, value in state.items():
                setattr(self, name, value)
            self.after_restore()
        except Exception:
            self.log_error(f"{self.CALLS['SetFMUstate']} failed:\n" + traceback.format_exc())


def xml_bounds(spec, input_limit):
    """``(min, max)`` for the XML: an input's limit, else the parameter's domain and limit."""
    if input_limit is not None:
        return -input_limit, input_limit
    if spec.domain in ("positive", "nonnegative"):
        return 0.0, spec.limit
    if spec.domain == "nonpositive":
        return -spec.limit, 0.0
    return -spec.limit, spec.limit


def record_field(cls: type, name: str) -> bool:
    """True when ``name`` is a C field of an extension type ``cls`` derives from (a data
    descriptor of a compiled record, such as ``cdef public double``): a variable held there,
    not in the instance dict."""
    return isinstance(getattr(cls, name, None), (types.GetSetDescriptorType,
                                                 types.MemberDescriptorType))


def is_adapter(cls) -> bool:
    """True for a class that binds :class:`SlaveCore` to one FMI version (its own flag)."""
    return cls.__dict__.get("FMI_ADAPTER", False)


def model_of(cls: type) -> type:
    """The version-neutral model of the slave class ``cls``: the classes of ``cls.__mro__``
    between ``cls`` and its FMI adapter, rebuilt on :class:`SlaveCore` alone.

    A model declared as ``class AgcPlant(GuardedSlave)`` (FMI 2) becomes ``AgcPlantModel``, which
    an FMI 3 script combines with its adapter: ``class AgcPlant(AgcPlantModel, Fmi3Slave)``.
    Class bodies are copied as they are (same functions and globals); only the ``__class__``
    cell of methods using zero-argument ``super()`` is pointed at the rebuilt class, so that
    ``super()`` follows the new hierarchy. Mixins that are not slave classes are kept.
    """
    rebuilt: dict = {}

    def rebuild(klass):
        if klass in rebuilt:
            return rebuilt[klass]
        if klass is SlaveCore or is_adapter(klass) or not issubclass(klass, SlaveCore):
            return SlaveCore if issubclass(klass, SlaveCore) else klass
        bases = []
        for base in klass.__bases__:
            new = rebuild(base)
            if new not in bases:
                bases.append(new)
        cell = types.CellType()
        namespace = {key: _rebind(value, cell) for key, value in klass.__dict__.items()
                     if key not in ("__dict__", "__weakref__")}
        name = klass.__name__ if klass is not cls else f"{klass.__name__}Model"
        namespace["__qualname__"] = name
        new = type(name, tuple(bases), namespace)
        cell.cell_contents = new
        rebuilt[klass] = new
        return new

    if not issubclass(cls, SlaveCore):
        raise TypeError(f"{cls.__name__} is not an agc-cosim slave class (no SlaveCore base)")
    return rebuild(cls)


def _rebind(value, cell):
    """``value`` with its ``__class__`` closure cell replaced by ``cell`` (functions, static
    and class methods, properties); anything else unchanged."""
    if isinstance(value, (staticmethod, classmethod)):
        return type(value)(_rebind(value.__func__, cell))
    if isinstance(value, property):
        return property(*(_rebind(f, cell) if f else None
                          for f in (value.fget, value.fset, value.fdel)), value.__doc__)
    if not isinstance(value, types.FunctionType) or "__class__" not in value.__code__.co_freevars:
        return value
    closure = list(value.__closure__)
    closure[value.__code__.co_freevars.index("__class__")] = cell
    func = types.FunctionType(value.__code__, value.__globals__, value.__name__,
                              value.__defaults__, tuple(closure))
    func.__kwdefaults__ = value.__kwdefaults__
    func.__dict__.update(value.__dict__)
    func.__qualname__, func.__doc__ = value.__qualname__, value.__doc__
    func.__annotations__ = value.__annotations__
    return func
