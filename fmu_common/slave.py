"""The FMI layer shared by every agc-cosim FMU, over pythonfmu 0.7.0.

A model subclasses :class:`GuardedSlave`, lists its variables as :class:`~fmu_common.variables.Var`
rows (``PARAMETERS``, ``INPUTS``, ``OUTPUTS``, ``LOCALS``) and implements :meth:`initialize`
and :meth:`step` with its physics. This class owns everything FMI, which pythonfmu leaves out:

* the state machine (instantiated -> initialization -> step -> terminated) and its guards: a
  call out of order, a step size that is not a positive finite number, a
  ``currentCommunicationPoint`` that is not where the last step ended, ``setReal`` on an output,
  a local or (after initialisation) a fixed parameter are refused with a logged error;
* input and parameter checks: a non-finite or out-of-range input is refused (the last good value
  is kept) and the next ``doStep`` returns fmi2Discard naming it; impossible parameters are
  reported at ``exitInitializationMode`` and every later ``doStep`` is refused;
* a step whose result is not finite is rolled back and refused, so state is never corrupted;
* no Python exception ever reaches the binary (it would become fmi2Fatal and the host's next
  call can crash): each callback logs the error and returns what means "not OK";
* every variable, the time and the mode in ``getFMUstate``, so a restore is exact;
* the modelDescription pythonfmu does not write: ``UnitDefinitions``, ``unit``/``min``/``max`` on
  every Real, ``Outputs`` with ``dependencies=""`` and ``InitialUnknowns``.

The binary finds the slave class by the text ``class Name(Fmi2Slave):`` in the FMU's script, so
scripts import this class as ``Fmi2Slave``.
"""
from __future__ import annotations

import math
import operator
import sys
import traceback
from xml.etree.ElementTree import SubElement

from pythonfmu import DefaultExperiment, Fmi2Causality, Fmi2Slave, Fmi2Variability, Real
from pythonfmu.enums import Fmi2Status

from fmu_common.variables import Var, domain_error
from fmu_common.model_core import describe as describe_core
from fmu_common.units import unit_definitions
from fmu_common.pythonfmu_workarounds import pin_interpreter_state, restore_script_globals


class GuardedSlave(Fmi2Slave):
    """Base of every agc-cosim FMU: FMI state machine, checks and model description."""

    PARAMETERS: tuple = ()
    INPUTS: tuple = ()
    OUTPUTS: tuple = ()
    LOCALS: tuple = ()
    #: Inputs may not exceed these magnitudes ({name: limit}); a larger value is refused.
    INPUT_LIMITS: dict = {}
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=3.0, step_size=1e-3)
    author = "agc-cosim developers"
    license = "MIT"
    version = "0.1.0"

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        # pythonfmu 0.7.0 re-runs the script and drops a reference to its globals each time:
        # give it back, or a script without functions loses its module dict (see the module).
        try:
            restore_script_globals(sys._getframe(1))
        except Exception:  # no libpython symbols in this process: nothing to restore with
            pass

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        try:  # pythonfmu 0.7.0 frees its interpreter state twice at exit: keep it alive
            problem = pin_interpreter_state(self.resources)
        except Exception:  # never let an exception reach the binary
            problem = traceback.format_exc()
        # Not logged here: the binary delivers messages queued in __init__ only at the next call,
        # and its fmi2FreeInstance can crash on a message still queued. Told at the first call.
        self._startup_warning = (f"pythonfmu exit-crash workaround not applied ({problem}): "
                                 "this process may crash at exit") if problem else ""
        self._startup_info = describe_core(self.resources)  # which model core: compiled?
        self._mode = "instantiated"
        self._time = 0.0
        self._failure = ""          # once set, every doStep is refused with this message
        self._pending = ""          # a refused input: the next doStep is refused once
        self._by_name = {}
        groups = ((self.PARAMETERS, Fmi2Causality.parameter, Fmi2Variability.fixed, None),
                  (self.INPUTS, Fmi2Causality.input, Fmi2Variability.continuous, None),
                  (self.OUTPUTS, Fmi2Causality.output, Fmi2Variability.continuous, None),
                  (self.LOCALS, Fmi2Causality.local, Fmi2Variability.continuous, None))
        for specs, causality, variability, initial in groups:
            for spec in specs:
                if spec.name in self.__dict__:
                    raise ValueError(f"variable name {spec.name!r} clashes with an attribute")
                setattr(self, spec.name, float(spec.start))
                var = Real(spec.name, causality=causality, variability=variability,
                           description=spec.description, initial=initial)
                self.register_variable(var)
                self._by_name[spec.name] = (spec, var)
        # Hot paths of getReal/setReal: names by value reference, and the inputs with their
        # limits (finite, so that a comparison refuses inf as well as NaN).
        self._names_by_vr = [var.name for var in self.vars.values()]
        self._fast_inputs = {
            self._by_name[s.name][1].value_reference:
                (s.name, min(self.INPUT_LIMITS.get(s.name, math.inf), sys.float_info.max))
            for s in self.INPUTS}
        # What a step can change (outputs and locals: inputs and fixed parameters it cannot),
        # read in one C-level call for the rollback snapshot and the finiteness check.
        self._dynamic = tuple(s.name for s in self.OUTPUTS + self.LOCALS)
        self._read_dynamic = operator.attrgetter(*self._dynamic) if len(self._dynamic) > 1 \
            else (lambda obj: tuple(getattr(obj, n) for n in self._dynamic))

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

    def step(self, current_time: float, step_size: float) -> None:
        """Advance the model from ``current_time`` by ``step_size`` (inputs held)."""
        raise NotImplementedError

    # ---- logging ------------------------------------------------------------------------
    def log_error(self, message: str) -> None:
        self.log(message, Fmi2Status.error)

    def log_warning(self, message: str) -> None:
        self.log(message, Fmi2Status.warning)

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
        self.log_error(f"{call} is not allowed in mode '{self._mode}' (allowed in: "
                       f"{', '.join(allowed)}); call ignored")
        return False

    def setup_experiment(self, start_time=0.0, stop_time=None, tolerance=None):
        try:
            if not self._guard("fmi2SetupExperiment", ("instantiated",)):
                return
            if not math.isfinite(start_time):
                self._failure = f"startTime = {start_time!r} is not finite"
                self.log_error(self._failure)
                return
            self._time = float(start_time)
        except Exception:  # never let an exception reach the binary
            self.log_error("fmi2SetupExperiment failed:\n" + traceback.format_exc())

    def enter_initialization_mode(self):
        try:
            if self._guard("fmi2EnterInitializationMode", ("instantiated",)):
                self._mode = "initialization"
        except Exception:
            self.log_error("fmi2EnterInitializationMode failed:\n" + traceback.format_exc())

    def exit_initialization_mode(self):
        try:
            if not self._guard("fmi2ExitInitializationMode", ("initialization",)):
                return
            self._mode = "step"
            errors = self.validate()
            if errors:
                self._failure = "impossible parameter: " + "; ".join(errors)
                self.log_error(self._failure)
                return
            self.initialize()
        except Exception:
            self._failure = "initialisation failed:\n" + traceback.format_exc()
            self.log_error(self._failure)

    def terminate(self):
        try:
            if self._guard("fmi2Terminate", ("step",)):
                self._mode = "terminated"
        except Exception:
            self.log_error("fmi2Terminate failed:\n" + traceback.format_exc())

    def do_step(self, current_time, step_size):
        try:
            return self._do_step(current_time, step_size)
        except Exception:
            self.log_error(f"doStep at t = {current_time!r} failed:\n" + traceback.format_exc())
            return False

    def _do_step(self, current_time, step_size):
        if not self._guard("fmi2DoStep", ("step",)):
            return False
        if self._failure:
            self.log_error(f"doStep refused: {self._failure}")
            return False
        if self._pending:
            message, self._pending = self._pending, ""
            self.log_error(f"doStep at t = {current_time!r} refused: {message}")
            return False
        if not (isinstance(step_size, (int, float)) and math.isfinite(step_size) and step_size > 0):
            self.log_error(f"communicationStepSize = {step_size!r} must be a positive finite "
                           "number; step refused")
            return False
        # Hosts round times (libcosim to nanoseconds): compare with a tolerance.
        tolerance = 1e-9 + 1e-6 * step_size
        if not (math.isfinite(current_time) and abs(current_time - self._time) <= tolerance):
            self.log_error(f"currentCommunicationPoint = {current_time!r} but the last step "
                           f"ended at t = {self._time!r}; step refused (use fmi2SetFMUstate "
                           "or fmi2Reset to go back)")
            return False
        saved = self._read_dynamic(self)
        try:
            self.step(current_time, step_size)
        except Exception:
            self._restore_dynamic(saved)
            raise
        after = self._read_dynamic(self)
        if not math.isfinite(sum(after)):  # a NaN or inf anywhere makes the sum non-finite
            bad = [(n, v) for n, v in zip(self._dynamic, after) if not math.isfinite(v)]
            if bad:
                self._restore_dynamic(saved)
                name, value = bad[0]
                self.log_error(f"doStep at t = {current_time!r} produced {name} = {value!r}; "
                               "step rolled back and refused")
                return False
        self._time = current_time + step_size
        return True

    def _restore_dynamic(self, saved):
        for name, value in zip(self._dynamic, saved):
            setattr(self, name, value)

    # ---- variable access ------------------------------------------------------------------
    def get_real(self, vrs):
        try:
            names = self._names_by_vr
            return [getattr(self, names[vr]) for vr in vrs]
        except Exception:
            self.log_error(f"fmi2GetReal of {list(vrs)!r} failed:\n" + traceback.format_exc())
            return [math.nan] * len(vrs)

    def set_real(self, vrs, values):
        try:
            # an input within its limits: stored at once; anything else is checked in _set_one
            fast = self._fast_inputs if self._mode != "terminated" else {}
            for vr, value in zip(vrs, values):
                entry = fast.get(vr)
                if entry is not None and -entry[1] <= value <= entry[1]:
                    setattr(self, entry[0], value)
                else:
                    self._set_one(self.vars[vr], value)
        except Exception:
            self.log_error("fmi2SetReal failed:\n" + traceback.format_exc())

    def _set_one(self, var, value):
        spec, _ = self._by_name[var.name]
        causality = var.causality
        if causality in (Fmi2Causality.output, Fmi2Causality.local):
            self.log_error(f"fmi2SetReal on {causality.name} {var.name!r} refused: only inputs "
                           "and parameters can be set")
            return
        if self._mode == "terminated":
            self.log_error(f"fmi2SetReal on {var.name!r} refused after fmi2Terminate")
            return
        if causality == Fmi2Causality.parameter:
            if self._mode == "step":
                self.log_error(f"fmi2SetReal on fixed parameter {var.name!r} refused after "
                               "initialisation (set it before fmi2ExitInitializationMode)")
                return
            message = domain_error(var.name, value, spec.domain, spec.limit)
            if message:  # stored, so that initialisation fails instead of running a default
                self.log_error(f"impossible parameter: {message}")
            setattr(self, var.name, value)
            return
        limit = self.INPUT_LIMITS.get(var.name, math.inf)
        if not (math.isfinite(value) and abs(value) <= limit):
            self._pending = (f"input {var.name} = {value!r} refused (must be finite and "
                             f"|{var.name}| <= {limit:g} {spec.unit}); kept {getattr(self, var.name)!r}")
            self.log_error(self._pending)
            return
        setattr(self, var.name, value)

    # ---- FMU state ------------------------------------------------------------------------
    def _snapshot(self):
        return {name: getattr(self, name) for name in self._by_name}

    def _get_fmu_state(self):
        try:
            state = self._snapshot()
            state.update(_mode=self._mode, _time=self._time, _failure=self._failure,
                         _pending=self._pending)
            return state
        except Exception:
            self.log_error("fmi2GetFMUstate failed:\n" + traceback.format_exc())
            return {}

    def _set_fmu_state(self, state):
        try:
            if not state:
                self.log_error("fmi2SetFMUstate: empty state refused")
                return
            for name, value in state.items():
                setattr(self, name, value)
            self.after_restore()
        except Exception:
            self.log_error("fmi2SetFMUstate failed:\n" + traceback.format_exc())

    def after_restore(self) -> None:
        """Recompute what is derived from restored variables (parameter caches, ...)."""

    # ---- model description ----------------------------------------------------------------
    def to_xml(self, model_options=None):
        root = super().to_xml(model_options or {})
        specs = {name: spec for name, (spec, _) in self._by_name.items()}
        cosim = root.find("CoSimulation")
        position = list(root).index(cosim) + 1
        root.insert(position, unit_definitions(sorted({s.unit for s in specs.values()})))
        variables = root.find("ModelVariables")
        for scalar in variables:
            spec = specs[scalar.get("name")]
            real = scalar.find("Real")
            real.set("unit", spec.unit)
            if scalar.get("causality") not in ("parameter", "input"):
                continue  # outputs and locals are results, not constrained
            low, high = _bounds(spec, self.INPUT_LIMITS.get(spec.name))
            if low is not None:
                real.set("min", f"{low:.16g}")
            if high is not None:
                real.set("max", f"{high:.16g}")
        structure = root.find("ModelStructure")
        outputs = structure.find("Outputs")
        if outputs is not None:
            initial = SubElement(structure, "InitialUnknowns")
            for unknown in outputs:
                unknown.set("dependencies", "")  # no direct feedthrough: outputs change in doStep
                # At initialisation an output may depend on any parameter or input start value.
                SubElement(initial, "Unknown", index=unknown.get("index"))
        return root


def _bounds(spec: Var, input_limit):
    """``(min, max)`` for the XML: an input's limit, else the parameter's domain and limit."""
    if input_limit is not None:
        return -input_limit, input_limit
    if spec.domain in ("positive", "nonnegative"):
        return 0.0, spec.limit
    if spec.domain == "nonpositive":
        return -spec.limit, 0.0
    return -spec.limit, spec.limit
