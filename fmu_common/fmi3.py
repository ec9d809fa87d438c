"""The FMI 3.0 adapter of the slave core, over pythonfmu3: :class:`Fmi3Slave`.

An FMI 3.0 script is generated at build time (``orchestrator/build/fmi3.py``) from the FMU's
FMI 2 script, with the model made version-neutral by :func:`fmu_common.core.model_of`::

    from fmu_common.core import model_of
    from fmu_common.fmi3 import Fmi3Slave
    from fmu_plant.agc_plant_fmu import AgcPlant as _Fmi2AgcPlant

    AgcPlantModel = model_of(_Fmi2AgcPlant)

    class AgcPlant(AgcPlantModel, Fmi3Slave):
        ...

The pythonfmu3 binary finds the class by the text ``Fmi3Slave`` in its own ``class`` line, so
the adapter keeps that name. What is FMI 3 here, and nothing else:

* each ``Var`` row as a pythonfmu3 ``Float64`` with its unit (parameters fixed, the rest
  continuous); the call names of FMI 3 in messages and its log statuses; ``get_float64`` and
  ``set_float64`` are the core's Real access;
* ``fmi3EnterInitializationMode`` carries the start time, but pythonfmu3 0.3.4 does not pass it
  on (it never calls ``setup_experiment``): the first ``doStep`` sets the time instead, and every
  later one is checked against the end of the last;
* the pythonfmu3 0.3.4 binary destroys its interpreter state twice at exit, as pythonfmu 0.7.0
  does: a C host with two of its libraries aborts ("free(): corrupted unsorted chunks"); the
  same pin (:func:`fmu_common.pythonfmu_workarounds.pin_interpreter_state`) keeps it alive;
* pythonfmu3's base ``__init__`` resets ``author``, ``description``, ``license``, ``version`` and
  ``default_experiment`` to None: the class values are put back;
* the independent variable ``time`` that FMI 3 requires, registered after the model's own;
* the modelDescription extras: ``UnitDefinitions`` (the same writer as FMI 2), ``min``/``max``
  on parameters and inputs, ``dependencies=""`` on every ``Output``, and on the
  ``InitialUnknown`` rows pythonfmu3 writes what each output depends on in initialization mode
  (:mod:`fmu_common.initial_unknowns`). FMI 3.0 names both by value reference (the
  ``valueReference`` of an ``InitialUnknown``, and each entry of ``dependencies``: "list of
  value references of the unknown ... with respect to the knowns", section 2.4.8), where
  FMI 2.0 uses 1-based ScalarVariable indices.

The FMU state is the core's (every variable, the time and the mode); pythonfmu3 serialises it
as JSON, which keeps every float bit for bit.
"""
from __future__ import annotations

import traceback

from pythonfmu3 import Fmi3Causality, Fmi3Status, Fmi3Variability, Float64
from pythonfmu3 import Fmi3Slave as _Fmi3SlaveBinding

from fmu_common.core import SlaveCore, xml_bounds
from fmu_common.initial_unknowns import initial_dependencies
from fmu_common.pythonfmu_workarounds import pin_interpreter_state
from fmu_common.units import unit_definitions

_CAUSALITY = {"parameter": (Fmi3Causality.parameter, Fmi3Variability.fixed),
              "input": (Fmi3Causality.input, Fmi3Variability.continuous),
              "output": (Fmi3Causality.output, Fmi3Variability.continuous),
              "local": (Fmi3Causality.local, Fmi3Variability.continuous)}
#: FMI 3 renames the Real calls and capitalises State
_NAMES = {"GetReal": "fmi3GetFloat64", "SetReal": "fmi3SetFloat64",
          "GetFMUstate": "fmi3GetFMUState", "SetFMUstate": "fmi3SetFMUState",
          "SetupExperiment": "fmi3EnterInitializationMode (start time)",
          "SetFMUstate or Reset": "fmi3SetFMUState or fmi3Reset"}
#: model attributes pythonfmu3's base __init__ sets to None on the instance
_DESCRIPTIVE = ("author", "description", "license", "version", "copyright",
                "default_experiment")


class Fmi3Slave(SlaveCore, _Fmi3SlaveBinding):
    """Base of every agc-cosim FMU in FMI 3.0: the slave core over pythonfmu3's ``Fmi3Slave``."""

    FMI_ADAPTER = True
    CALLS = {name: _NAMES.get(name, f"fmi3{name}") for name in SlaveCore.CALLS}

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for attribute in _DESCRIPTIVE:
            setattr(self, attribute, getattr(type(self), attribute, None))
        self._time = None  # pythonfmu3 does not pass fmi3EnterInitializationMode's startTime
        try:  # pythonfmu3 0.3.4 frees its interpreter state twice at exit, as pythonfmu 0.7.0
            problem = pin_interpreter_state(self.resources, instances_share_it=True)
        except Exception:  # never let an exception reach the binary
            problem = traceback.format_exc()
        self._startup_warning = (f"pythonfmu3 exit-crash workaround not applied ({problem}): "
                                 "this process may crash at exit") if problem else ""
        # FMI 3 requires one independent variable; registered last, so that the model's value
        # references are those of FMI 2.
        self.register_variable(Float64("time", causality=Fmi3Causality.independent,
                                       variability=Fmi3Variability.continuous, unit="s",
                                       description="Simulation time",
                                       getter=lambda: self.time))
        self._names_by_vr.append("time")

    def _make_variable(self, spec, kind):
        causality, variability = _CAUSALITY[kind]
        return Float64(spec.name, causality=causality, variability=variability,
                       description=spec.description, unit=spec.unit)

    def log_error(self, message: str) -> None:
        self.log(message, Fmi3Status.error)

    def log_warning(self, message: str) -> None:
        self.log(message, Fmi3Status.warning)

    # the core's compiled calls themselves (fmu_common.calls), not a method around them
    get_float64 = SlaveCore.get_real
    set_float64 = SlaveCore.set_real

    # ---- model description ----------------------------------------------------------------
    def to_xml(self, model_options=None):
        root = super().to_xml(model_options or {})
        specs = {name: spec for name, (spec, _) in self._by_name.items()}
        cosim = root.find("CoSimulation")
        position = list(root).index(cosim) + 1
        units = {s.unit for s in specs.values()} | {"s"}  # "s": the time
        root.insert(position, unit_definitions(sorted(units)))
        for variable in root.find("ModelVariables"):
            spec = specs.get(variable.get("name"))
            if spec is None or variable.get("causality") not in ("parameter", "input"):
                continue  # outputs and locals are results, not constrained
            low, high = xml_bounds(spec, self.INPUT_LIMITS.get(spec.name))
            variable.set("min", f"{low:.16g}")
            variable.set("max", f"{high:.16g}")
        structure = root.find("ModelStructure")
        for output in structure.iter("Output"):
            output.set("dependencies", "")  # no direct feedthrough: outputs change in doStep
        # FMI 3: an InitialUnknown and its dependencies are value references, not indices
        reference = {name: var.value_reference for name, (_, var) in self._by_name.items()}
        name_of = {str(vr): name for name, vr in reference.items()}
        depends = initial_dependencies(self)
        for unknown in structure.iter("InitialUnknown"):
            known = depends[name_of[unknown.get("valueReference")]]
            unknown.set("dependencies", " ".join(str(vr) for vr in
                                                 sorted(reference[k] for k in known)))
        return root
