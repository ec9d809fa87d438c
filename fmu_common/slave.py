"""The FMI 2.0 adapter of the slave core, over pythonfmu 0.7.0: :class:`GuardedSlave`.

A model subclasses :class:`GuardedSlave`, lists its variables as :class:`~fmu_common.variables.Var`
rows (``PARAMETERS``, ``INPUTS``, ``OUTPUTS``, ``LOCALS``) and implements ``initialize`` and
``step`` with its physics; the state machine, checks, rollback and FMU state are the
version-neutral :class:`~fmu_common.core.SlaveCore`. This adapter only adds what is FMI 2:

* each ``Var`` row as a pythonfmu ``Real`` (parameters fixed, the rest continuous), the call
  names of FMI 2 in messages and its log statuses;
* the modelDescription pythonfmu does not write: ``UnitDefinitions``, ``unit``/``min``/``max`` on
  every Real, ``Outputs`` with ``dependencies=""`` and ``InitialUnknowns`` with what each output
  depends on in initialization mode (:mod:`fmu_common.initial_unknowns`), as ScalarVariable
  indices;
* the workarounds for the pythonfmu 0.7.0 binary (:mod:`fmu_common.pythonfmu_workarounds`).

The binary finds the slave class by the text ``class Name(Fmi2Slave):`` in the FMU's script, so
scripts import this class as ``Fmi2Slave``. The same model is built as FMI 3.0 by
``orchestrator/build/fmi3.py`` (:func:`fmu_common.core.model_of`, :mod:`fmu_common.fmi3`).
"""
from __future__ import annotations

import sys
import traceback
from xml.etree.ElementTree import SubElement

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real
from pythonfmu.enums import Fmi2Status

from fmu_common.core import SlaveCore, xml_bounds
from fmu_common.initial_unknowns import initial_dependencies
from fmu_common.units import unit_definitions
from fmu_common.pythonfmu_workarounds import pin_interpreter_state, restore_script_globals

_CAUSALITY = {"parameter": (Fmi2Causality.parameter, Fmi2Variability.fixed),
              "input": (Fmi2Causality.input, Fmi2Variability.continuous),
              "output": (Fmi2Causality.output, Fmi2Variability.continuous),
              "local": (Fmi2Causality.local, Fmi2Variability.continuous)}


class GuardedSlave(SlaveCore, Fmi2Slave):
    """Base of every agc-cosim FMU in FMI 2.0: the slave core over pythonfmu's ``Fmi2Slave``."""

    FMI_ADAPTER = True
    CALLS = {name: f"fmi2{name}" for name in SlaveCore.CALLS}
    CALLS["SetFMUstate or Reset"] = "fmi2SetFMUstate or fmi2Reset"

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

    def _make_variable(self, spec, kind):
        causality, variability = _CAUSALITY[kind]
        return Real(spec.name, causality=causality, variability=variability,
                    description=spec.description)

    def log_error(self, message: str) -> None:
        self.log(message, Fmi2Status.error)

    def log_warning(self, message: str) -> None:
        self.log(message, Fmi2Status.warning)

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
            low, high = xml_bounds(spec, self.INPUT_LIMITS.get(spec.name))
            if low is not None:
                real.set("min", f"{low:.16g}")
            if high is not None:
                real.set("max", f"{high:.16g}")
        structure = root.find("ModelStructure")
        outputs = structure.find("Outputs")
        if outputs is not None:
            # knowns by ScalarVariable index (1-based, in the order of ModelVariables)
            index = {scalar.get("name"): i for i, scalar in enumerate(variables, start=1)}
            depends = initial_dependencies(self)
            initial = SubElement(structure, "InitialUnknowns")
            for unknown in outputs:
                unknown.set("dependencies", "")  # no direct feedthrough: outputs change in doStep
                name = variables[int(unknown.get("index")) - 1].get("name")
                SubElement(initial, "Unknown", index=unknown.get("index"),
                           dependencies=" ".join(str(i) for i in
                                                 sorted(index[k] for k in depends[name])))
        return root
