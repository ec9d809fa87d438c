"""Export a :class:`~orchestrator.master.system.System` as an SSP 1.0 archive (``.ssp``).

The archive holds ``SystemStructure.ssd`` at its root and, in ``resources/``, every component's
FMU (FMI 2.0 or 3.0: SSP 1.0 allows any version) and one parameter file ``<instance>.ssv`` per
component, referenced from the component's ``ParameterBindings``. Each component lists as
connectors, with causality and unit, its outputs and its *connected* inputs (of type Real, or
Float64/Float32 in FMI 3, which SSP calls ``ssc:Real``); the units are defined in ``Units`` with
the FMU's base-unit exponents. The ``DefaultExperiment`` carries the Open Simulation Platform's
fixed-step annotation, which libcosim reads for its step size, and the System OpenModelica's,
which OMSimulator's importer requires (other tools ignore both, as SSP allows).

What the hosts apply, and so what the archive carries (measured in tests/test_interop_*.py and
by hand in OMSimulator, docs/openmodelica.md):

* start values: libcosim applies a component's first ``ParameterBinding`` at load; ecos applies
  a parameter set only when it is named (``init(parameter_set=...)``, ``--parameterSet``), and
  with a plain ``init`` nothing of the SSD. So each embedded FMU that gets start values other
  than its own carries them as its own start values (``resources/start_values.json``, applied
  by :class:`fmu_common.slave.GuardedSlave` at instantiation, and the same values as ``start``
  in its ``modelDescription.xml``); the ``.ssv`` files hold them too, all under one set name,
  :data:`PARAMETER_SET`, so ``--parameterSet initial`` gives the same run;
* an event at t = 0 (a scenario's set-point step) is the input's start value, in the FMU and
  the ``.ssv``, when nothing the FMU computes in initialization mode depends on that input (its
  ``InitialUnknowns`` say so): the controllers start at rest on the *measured* position, so
  ``x_ref(0+)`` as a start value is the same run, and every host runs it, OMSimulator and
  fmpy too, which run no events;
* later timed events (SSP 1.0 has none): written for each host in the form it runs -- an OSP
  scenario file next to the archive (``<name>-scenario.json``, for libcosim's scenario
  manager), and ecos' scenario inside the SSD (a ``DefaultExperiment``
  annotation of type ``com.github.ecos-platform.scenario``, which ecos loads with the
  archive). Each event is put on the communication step it acts at in the project's master
  (the first step starting at or after its time), with an ``end`` at the stop time so that
  libcosim does not drop the overrides one step after the last event. OMSimulator and fmpy's
  SSP runner run none of them: :func:`export_ssp` warns and names them
  (:data:`HOSTS_WITHOUT_EVENTS`);
* connectors: fmpy's SSP runner (``fmpy.ssp.simulation.simulate_ssp``, 0.3.32) sets every
  input connector before each step from what it is connected to, and for an input connector
  with no connection it raises ``UnboundLocalError`` (or, after a connected one, silently takes
  the previous input's source); a system input connector it sets to 0 at every step unless its
  caller drives it. So an unconnected input is no connector (it keeps its start value) and the
  System has no connectors. OMSimulator connects component connectors only;
* OMSimulator (3.0) reads the SSD with literal prefixes ``ssd:``, ``ssc:``, ``oms:``, needs its
  ``org.openmodelica`` annotation (``oms:FixedStepMaster``, description ``oms-ma``, the step)
  as the System's last child, names matching ``[a-zA-Z][a-zA-Z0-9_]*``, and parameter values
  of type ``ssv:Real``, ``ssv:Integer`` or ``ssv:Boolean``: an FMI 3 ``Float64`` is written as
  ``ssv:Real``.

The documents use the SSP 1.0 namespaces with the prefixes of the standard's examples (``ssd``,
``ssc``, ``ssv``): libcosim and OMSimulator read the XML by those literal prefixes. They
validate against the SSP 1.0 schemas (fmpy ships them: :func:`validate`).
"""
from __future__ import annotations

import io
import json
import logging
import math
import re
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

from orchestrator.archives.events import (  # noqa: F401 - part of this module's interface
    HOSTS_WITHOUT_EVENTS, event_steps, events_warning, osp_scenario, scenario_path,
    split_events)
from orchestrator.master.fmi import CosimError, is_real, read_description
from orchestrator.master.system import System, split_name

NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
      "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
      "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
      "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
      "ecos": "http://github.com/Ecos-platform/libecos/resources/schema/ScenarioConfig",
      "oms": "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd"}
log = logging.getLogger(__name__)
#: the one name of every component's parameter set (ecos applies a set by name, to all)
PARAMETER_SET = "initial"
#: the FMU layer's file of packed start values (fmu_common.slave.GuardedSlave)
START_VALUES_FILE = "start_values.json"
BASE_UNITS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
#: what OMSimulator accepts as a model, system or component name
NAME = re.compile(r"[a-zA-Z][a-zA-Z0-9_]*")
#: FMI variable types -> SSP connector/parameter type (FMI 3 has sized numbers)
SSP_TYPES = {"Real": "Real", "Float64": "Real", "Float32": "Real", "Integer": "Integer",
             "Int8": "Integer", "Int16": "Integer", "Int32": "Integer", "UInt8": "Integer",
             "UInt16": "Integer", "UInt32": "Integer", "Boolean": "Boolean"}
for _prefix, _uri in NS.items():
    ET.register_namespace(_prefix, _uri)


def _q(tag: str) -> str:
    prefix, name = tag.split(":")
    return f"{{{NS[prefix]}}}{name}"


def _number(value: float) -> str:
    return repr(float(value))


def _units_element(tag: str, units: dict) -> ET.Element:
    """``<ssd:Units>`` / ``<ssv:Units>`` with a ``ssc:Unit`` per ``{name: fmpy Unit or None}``."""
    element = ET.Element(_q(tag))
    for name, unit in sorted(units.items()):
        u = ET.SubElement(element, _q("ssc:Unit"), name=name)
        base = ET.SubElement(u, _q("ssc:BaseUnit"))
        bu = getattr(unit, "baseUnit", None)
        if bu is not None:
            for attr in BASE_UNITS:
                if getattr(bu, attr, 0):
                    base.set(attr, str(int(getattr(bu, attr))))
            if getattr(bu, "factor", 1.0) not in (None, 1.0):
                base.set("factor", _number(bu.factor))
            if getattr(bu, "offset", 0.0) not in (None, 0.0):
                base.set("offset", _number(bu.offset))
    return element


def parameter_set(name: str, values: dict, variables: dict, unit_defs: dict) -> ET.Element:
    """An ``ssv:ParameterSet`` of ``values`` ({variable: value}), typed from the FMU."""
    root = ET.Element(_q("ssv:ParameterSet"), version="1.0", name=name)
    params = ET.SubElement(root, _q("ssv:Parameters"))
    used = {}
    for var_name, value in values.items():
        var = variables[var_name]
        kind = SSP_TYPES.get(var.type)
        p = ET.SubElement(params, _q("ssv:Parameter"), name=var_name)
        if kind == "Real":
            typed = ET.SubElement(p, _q("ssv:Real"), value=_number(value))
            if var.unit:
                typed.set("unit", var.unit)
                used[var.unit] = unit_defs.get(var.unit)
        elif kind == "Integer":
            ET.SubElement(p, _q("ssv:Integer"), value=str(int(value)))
        elif kind == "Boolean":
            ET.SubElement(p, _q("ssv:Boolean"), value="true" if _true(value) else "false")
        else:  # (OMSimulator refuses it; the project's FMUs have none)
            ET.SubElement(p, _q("ssv:String"), value=str(value))
    if used:
        root.append(_units_element("ssv:Units", used))
    return root


def _true(value) -> bool:
    return value not in (False, 0, 0.0, "false", "0")


def _start_values(description, start_values: dict) -> dict:
    """Every parameter's value (its start unless overridden), then the other start values."""
    values = {}
    for var in description.modelVariables:
        if var.causality == "parameter" and var.start is not None:
            values[var.name] = float(var.start) if is_real(var) else var.start
    values.update(start_values)
    return values


def ecos_scenario(events, step_size: float, name: str = "") -> ET.Element:
    """ecos' ``<ecos:Scenario>`` of ``events``; ``eps`` a quarter step, since ecos fires an
    action when the time it has summed step by step is within ``eps`` of the action's."""
    root = ET.Element(_q("ecos:Scenario"), name=name or "scenario", eps=_number(step_size / 4))
    by_time: dict[float, list] = {}
    for t, inst, var, value in event_steps(events, step_size):
        by_time.setdefault(t, []).append((inst, var, value))
    for t, changes in by_time.items():
        action = ET.SubElement(root, _q("ecos:action"), t=_number(t))
        for inst, var, value in changes:
            variable = ET.SubElement(action, _q("ecos:variable"), id=f"{inst}::{var}")
            ET.SubElement(variable, _q("ecos:real"), value=_number(value))
    return root


def _packed_fmu(data: bytes, description, values: dict) -> bytes:
    """The FMU archive ``data`` with ``values`` ({name: value}) as its own start values: in
    ``resources/start_values.json`` and as ``start`` in its ``modelDescription.xml``.

    An FMU that does not read that file (not built on this project's FMU layer) is returned
    as it is, with a warning: a host that applies no parameter set runs its own defaults.
    """
    source = zipfile.ZipFile(io.BytesIO(data))
    names = source.namelist()
    # the project's FMU layer reads the file (fmu_common/core.py); any other FMU does not
    layer = [n for n in names if "fmu_common/" in n and n.endswith(".py")]
    if not any(START_VALUES_FILE.encode() in source.read(n) for n in layer):
        log.warning("%s cannot carry its own start values (%s): they are in the .ssv only, "
                    "which ecos applies only with --parameterSet %s", description.modelName,
                    ", ".join(values), PARAMETER_SET)
        return data
    xml = ET.fromstring(source.read("modelDescription.xml"))
    for var in xml.find("ModelVariables"):
        if var.get("name") not in values:
            continue
        start = _number(values[var.get("name")])
        if var.tag == "ScalarVariable":   # FMI 2: on the typed child
            for typed in var:
                if typed.tag in ("Real", "Integer", "Boolean", "String", "Enumeration"):
                    typed.set("start", start)
        else:                             # FMI 3: on the variable itself
            var.set("start", start)
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as target:
        for info in source.infolist():
            if info.filename == "modelDescription.xml":
                target.writestr(info, _to_bytes(xml))
            elif info.filename != f"resources/{START_VALUES_FILE}":
                target.writestr(info, source.read(info))
        target.writestr(f"resources/{START_VALUES_FILE}",
                        json.dumps({k: float(v) for k, v in values.items()}, indent=1))
    return out.getvalue()


def _check_name(kind: str, name: str) -> None:
    if not NAME.fullmatch(name):
        raise CosimError(f"{kind} name {name!r}: SSP hosts (OMSimulator) take only letters, "
                         "digits and '_', starting with a letter")


def oms_annotation(step_size: float) -> ET.Element:
    """OMSimulator's ``<ssd:Annotations>`` of the System: its fixed-step master at ``step_size``
    (its importer refuses a System without it: "[NewSystem] internal error")."""
    annotations = ET.Element(_q("ssd:Annotations"))
    annotation = ET.SubElement(annotations, _q("ssc:Annotation"), type="org.openmodelica")
    information = ET.SubElement(ET.SubElement(annotation, _q("oms:Annotations")),
                                _q("oms:SimulationInformation"))
    ET.SubElement(information, _q("oms:FixedStepMaster"), description="oms-ma",
                  stepSize=_number(step_size), relativeTolerance="0.0001")
    return annotations


def _connectors(element, description, connected: set, all_units: dict) -> None:
    """``<ssd:Connectors>`` of a component: its outputs and its connected inputs."""
    unit_defs = {u.name: u for u in description.unitDefinitions}
    connectors = ET.SubElement(element, _q("ssd:Connectors"))
    for var in description.modelVariables:
        kind = SSP_TYPES.get(var.type)
        if kind is None or var.causality not in ("input", "output") or \
                var.causality == "input" and var.name not in connected:
            continue
        c = ET.SubElement(connectors, _q("ssd:Connector"), name=var.name, kind=var.causality)
        if var.description:
            c.set("description", var.description)
        typed = ET.SubElement(c, _q(f"ssc:{kind}"))
        if kind == "Real" and var.unit:
            typed.set("unit", var.unit)
            all_units[var.unit] = unit_defs.get(var.unit)


def system_structure(system: System, name: str = "AgcLoop", stop_time: float = 3.0,
                     step_size: float = 1e-3, inputs: dict | None = None, events=()):
    """``(SystemStructure.ssd element, {resource path: bytes}, later events)`` of ``system``:
    ``events`` at t = 0 become start values where :func:`split_events` allows, the rest are
    written for ecos (and returned, for the OSP scenario file)."""
    if not (math.isfinite(step_size) and step_size > 0):
        raise CosimError(f"step size {step_size!r} must be a positive finite number")
    _check_name("system", name)
    descriptions = {}
    for comp in system.components.values():
        _check_name("component", comp.name)
        if not comp.path.is_file():
            raise CosimError(f"{comp.name}: FMU {comp.path} not found")
        descriptions[comp.name] = read_description(comp.path, comp.name)
    first, later = split_events(events, step_size, descriptions)
    extra = {}
    for qualified, value in {**(inputs or {}), **first}.items():
        instance, variable = split_name(qualified)
        extra.setdefault(instance, {})[variable] = value
    connected = {}
    for _, target in system.connections:
        instance, variable = split_name(target)
        connected.setdefault(instance, set()).add(variable)
    root = ET.Element(_q("ssd:SystemStructureDescription"), version="1.0", name=name,
                      generationTool="agc-cosim")
    sys_el = ET.SubElement(root, _q("ssd:System"), name=name,
                           description="Closed loop wired by agc-cosim")
    elements = ET.SubElement(sys_el, _q("ssd:Elements"))
    resources, all_units = {}, {}
    for comp in system.components.values():
        md = descriptions[comp.name]
        unit_defs = {u.name: u for u in md.unitDefinitions}
        variables = {v.name: v for v in md.modelVariables}
        own = {**comp.start_values, **extra.get(comp.name, {})}
        for var_name in own:
            if var_name not in variables:
                raise CosimError(f"{comp.name} has no variable {var_name!r}")
        data = comp.path.read_bytes()
        packed = _packed_fmu(data, md, own) if own else data
        # a copy carrying its instance's start values is that instance's own file
        fmu_res = f"resources/{comp.name}-{comp.path.name}" if packed is not data \
            else f"resources/{comp.path.name}"
        data = packed
        if fmu_res in resources and resources[fmu_res] != data:
            raise CosimError(f"two different FMUs named {comp.path.name}")
        resources[fmu_res] = data
        el = ET.SubElement(elements, _q("ssd:Component"), name=comp.name, source=fmu_res,
                           type="application/x-fmu-sharedlibrary")
        _connectors(el, md, connected.get(comp.name, set()), all_units)
        values = _start_values(md, own)
        ssv_res = f"resources/{comp.name}.ssv"
        ssv = parameter_set(PARAMETER_SET, values, variables, unit_defs)
        resources[ssv_res] = _to_bytes(ssv)
        bindings = ET.SubElement(el, _q("ssd:ParameterBindings"))
        ET.SubElement(bindings, _q("ssd:ParameterBinding"), source=ssv_res,
                      type="application/x-ssp-parameter-set")
    connections = ET.SubElement(sys_el, _q("ssd:Connections"))
    for source, target in system.connections:
        (s_inst, s_var), (t_inst, t_var) = split_name(source), split_name(target)
        for inst, var, kind in ((s_inst, s_var, "output"), (t_inst, t_var, "input")):
            v = next((v for v in descriptions[inst].modelVariables if v.name == var), None)
            if v is None or v.causality != kind:
                raise CosimError(f"connection {source} -> {target}: {inst}.{var} is not an "
                                 f"{kind} of its FMU")
        ET.SubElement(connections, _q("ssd:Connection"), startElement=s_inst,
                      startConnector=s_var, endElement=t_inst, endConnector=t_var)
    sys_el.append(oms_annotation(step_size))   # the System's last child (schema order)
    if all_units:
        root.append(_units_element("ssd:Units", all_units))
    experiment = ET.SubElement(root, _q("ssd:DefaultExperiment"), startTime="0.0",
                               stopTime=_number(stop_time))
    annotations = ET.SubElement(experiment, _q("ssd:Annotations"))
    osp = ET.SubElement(annotations, _q("ssc:Annotation"), type="com.opensimulationplatform")
    algorithm = ET.SubElement(osp, _q("osp:Algorithm"))
    ET.SubElement(algorithm, _q("osp:FixedStepAlgorithm"), baseStepSize=_number(step_size))
    if later:
        scenario = ET.SubElement(annotations, _q("ssc:Annotation"),
                                 type="com.github.ecos-platform.scenario")
        scenario.append(ecos_scenario(later, step_size, name))
    return root, resources, later


def _to_bytes(element: ET.Element) -> bytes:
    ET.indent(element)
    text = ET.tostring(element, encoding="unicode")
    return ('<?xml version="1.0" encoding="UTF-8"?>\n' + text + "\n").encode("utf-8")


def export_ssp(system: System, path, name: str = "AgcLoop", stop_time: float = 3.0,
               step_size: float = 1e-3, inputs: dict | None = None, events=()) -> Path:
    """Write ``system`` as the SSP archive ``path``; the path.

    ``inputs`` ({"controller.x_ref": value}) adds start values of inputs; ``events`` (scenario
    :class:`~orchestrator.experiment.scenario.Event` or ``(time, "instance.input", value)``)
    are written for the hosts as the module says: those at t = 0 as start values where they
    can be, the later ones in the SSD for ecos and in the OSP file at :func:`scenario_path`
    for libcosim, with a warning (logged) that OMSimulator and fmpy will not run them.
    """
    path = Path(path)
    if path.is_dir():
        raise CosimError(f"{path} is a folder; name the .ssp file to write")
    root, resources, later = system_structure(system, name, stop_time, step_size, inputs,
                                              events)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as archive:
            archive.writestr("SystemStructure.ssd", _to_bytes(root))
            for name_, data in resources.items():
                archive.writestr(name_, data)
        if later:
            scenario_path(path).write_text(json.dumps(
                osp_scenario(later, step_size, stop_time, name), indent=2) + "\n")
    except OSError as error:
        raise CosimError(f"cannot write {path}: {error.strerror or error}") from error
    warning = events_warning(later, path)
    if warning:
        log.warning(warning)
    return path


def coupling_warning(system: System, scenario, step_size: float, coupling: str,
                     stop_time: float | None = None) -> str | None:
    """A warning when the exported loop, run once in the project's master with the host's
    ``coupling``, oscillates (:func:`orchestrator.experiment.metrics.limit_cycle`): e.g. the traditional
    backstepping controller in a Jacobi master. Probed with ``scenario``, or the 0.5 mm
    step-up when there is none (a loop at rest shows nothing). A CosimError when the loop
    does not run at all."""
    from orchestrator.experiment import metrics, scenario as scenarios

    probe = scenario or scenarios.load("step-up")
    try:
        result = probe.run(system, step_size=step_size, stop_time=stop_time, coupling=coupling,
                           progress=False)
    except CosimError as error:  # it would fail in the host too: nothing worth writing
        raise CosimError(f"the loop fails in the project's {coupling} master, so it would in "
                         f"the host: {str(error).splitlines()[0]}") from error
    loads = probe.event_times("plant.F_load")
    m = metrics.from_result(result, t_load=loads[0] if loads else None)
    if not m["limit_cycle"]:
        return None
    return (f"this loop oscillates with {coupling} coupling (the project's master, "
            f"{probe.name}: limit cycle, peak abs e {m['peak_abs_e_m'] * 1e6:.4g} um); "
            "a host with that coupling will show the same")


def validate(path) -> list[str]:
    """Schema problems of the SSD and SSV files in the archive ``path`` (empty: valid)."""
    from lxml import etree

    schema_dir = Path(__import__("fmpy.ssp", fromlist=["x"]).__file__).parent / "schema"
    schemas = {".ssd": "SystemStructureDescription.xsd",
               ".ssv": "SystemStructureParameterValues.xsd"}
    problems = []
    with zipfile.ZipFile(path) as archive:
        for member in archive.namelist():
            suffix = Path(member).suffix
            if suffix not in schemas:
                continue
            schema = etree.XMLSchema(etree.parse(str(schema_dir / schemas[suffix])))
            document = etree.fromstring(archive.read(member))
            if not schema.validate(document):
                problems += [f"{member}:{e.line}: {e.message}" for e in schema.error_log]
    return problems
