"""Export a :class:`~orchestrator.master.system.System` as an SSP 1.0 archive (``.ssp``).

The archive holds ``SystemStructure.ssd`` at its root and, in ``resources/``, every component's
FMU and one parameter file ``<instance>.ssv`` per component, referenced from the component's
``ParameterBindings``. Each component lists its Real inputs and outputs as connectors with
causality and unit; the units are defined in ``Units`` with the FMU's base-unit exponents. The
``DefaultExperiment`` carries the Open Simulation Platform's fixed-step annotation, which
libcosim reads for its step size (other tools ignore it, as SSP allows).

What the hosts apply, and so what the archive carries (measured in tests/test_interop_*.py):

* start values: libcosim applies a component's first ``ParameterBinding`` at load; ecos applies
  a parameter set only when it is named (``init(parameter_set=...)``, ``--parameterSet``), and
  with a plain ``init`` nothing of the SSD. So each embedded FMU that gets start values other
  than its own carries them as its own start values (``resources/start_values.json``, applied
  by :class:`fmu_common.slave.GuardedSlave` at instantiation, and the same values as ``start``
  in its ``modelDescription.xml``); the ``.ssv`` files hold them too, all under one set name,
  :data:`PARAMETER_SET`, so ``--parameterSet initial`` gives the same run;
* timed events (SSP 1.0 has none): written for each host in the form it runs -- an OSP
  scenario file next to the archive (``<name>-scenario.json``, for libcosim's scenario
  manager), and ecos' scenario inside the SSD (a ``DefaultExperiment``
  annotation of type ``com.github.ecos-platform.scenario``, which ecos loads with the
  archive). Each event is put on the communication step it acts at in the project's master
  (the first step starting at or after its time), with an ``end`` at the stop time so that
  libcosim does not drop the overrides one step after the last event.

The documents use the SSP 1.0 namespaces with the prefixes of the standard's examples (``ssd``,
``ssc``, ``ssv``): libcosim reads the XML by those literal prefixes. They validate against the
SSP 1.0 schemas (fmpy ships them: :func:`validate`).
"""
from __future__ import annotations

import io
import json
import logging
import math
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

from orchestrator.master.fmi import CosimError, read_description
from orchestrator.master.system import System, split_name

NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
      "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
      "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
      "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
      "ecos": "http://github.com/Ecos-platform/libecos/resources/schema/ScenarioConfig"}
log = logging.getLogger(__name__)
#: the one name of every component's parameter set (ecos applies a set by name, to all)
PARAMETER_SET = "initial"
#: the FMU layer's file of packed start values (fmu_common.slave.GuardedSlave)
START_VALUES_FILE = "start_values.json"
BASE_UNITS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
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
        p = ET.SubElement(params, _q("ssv:Parameter"), name=var_name)
        if var.type == "Real":
            typed = ET.SubElement(p, _q("ssv:Real"), value=_number(value))
            if var.unit:
                typed.set("unit", var.unit)
                used[var.unit] = unit_defs.get(var.unit)
        elif var.type == "Integer":
            ET.SubElement(p, _q("ssv:Integer"), value=str(int(value)))
        elif var.type == "Boolean":
            ET.SubElement(p, _q("ssv:Boolean"), value="true" if value else "false")
        else:
            ET.SubElement(p, _q("ssv:String"), value=str(value))
    if used:
        root.append(_units_element("ssv:Units", used))
    return root


def _start_values(description, start_values: dict) -> dict:
    """Every parameter's value (its start unless overridden), then the other start values."""
    values = {}
    for var in description.modelVariables:
        if var.causality == "parameter" and var.start is not None:
            values[var.name] = float(var.start) if var.type == "Real" else var.start
    values.update(start_values)
    return values


def event_steps(events, step_size: float) -> list[tuple[float, str, str, float]]:
    """``[(time, instance, variable, value)]``: each event at the start of the step it acts
    at in the project's master (the first step starting at or after its time)."""
    out = []
    for event in events:
        time, qualified, value = (event.time, event.variable, event.value) \
            if hasattr(event, "variable") else event
        k = max(0, math.ceil(float(time) / step_size - 1e-6))
        out.append((k * step_size, *split_name(qualified), float(value)))
    return sorted(out, key=lambda e: e[0])


def osp_scenario(events, step_size: float, stop_time: float, name: str = "") -> dict:
    """The OSP scenario (libcosim's JSON) of ``events``, with ``end`` at ``stop_time``."""
    return {"description": f"{name}: timed inputs exported by agc-cosim",
            "events": [{"time": t, "model": inst, "variable": var, "action": "override",
                        "value": value} for t, inst, var, value in event_steps(events, step_size)],
            "end": float(stop_time)}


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
    for var in xml.iter("ScalarVariable"):
        if var.get("name") in values:
            for typed in var:
                if typed.tag in ("Real", "Integer", "Boolean", "String", "Enumeration"):
                    typed.set("start", _number(values[var.get("name")]))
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


def system_structure(system: System, name: str = "AgcLoop", stop_time: float = 3.0,
                     step_size: float = 1e-3, inputs: dict | None = None, events=()):
    """``(SystemStructure.ssd element, {resource path: bytes})`` of ``system``."""
    if not (math.isfinite(step_size) and step_size > 0):
        raise CosimError(f"step size {step_size!r} must be a positive finite number")
    root = ET.Element(_q("ssd:SystemStructureDescription"), version="1.0", name=name,
                      generationTool="agc-cosim")
    sys_el = ET.SubElement(root, _q("ssd:System"), name=name,
                           description="Closed loop wired by agc-cosim")
    elements = ET.SubElement(sys_el, _q("ssd:Elements"))
    resources, all_units, descriptions = {}, {}, {}
    extra = {}
    for qualified, value in (inputs or {}).items():
        instance, variable = split_name(qualified)
        extra.setdefault(instance, {})[variable] = value
    for comp in system.components.values():
        if not comp.path.is_file():
            raise CosimError(f"{comp.name}: FMU {comp.path} not found")
        md = read_description(comp.path, comp.name)
        descriptions[comp.name] = md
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
        connectors = ET.SubElement(el, _q("ssd:Connectors"))
        for var in md.modelVariables:
            if var.causality in ("input", "output") and var.type == "Real":
                c = ET.SubElement(connectors, _q("ssd:Connector"), name=var.name,
                                  kind=var.causality)
                if var.description:
                    c.set("description", var.description)
                real = ET.SubElement(c, _q("ssc:Real"))
                if var.unit:
                    real.set("unit", var.unit)
                    all_units[var.unit] = unit_defs.get(var.unit)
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
    if all_units:
        root.append(_units_element("ssd:Units", all_units))
    experiment = ET.SubElement(root, _q("ssd:DefaultExperiment"), startTime="0.0",
                               stopTime=_number(stop_time))
    annotations = ET.SubElement(experiment, _q("ssd:Annotations"))
    osp = ET.SubElement(annotations, _q("ssc:Annotation"), type="com.opensimulationplatform")
    algorithm = ET.SubElement(osp, _q("osp:Algorithm"))
    ET.SubElement(algorithm, _q("osp:FixedStepAlgorithm"), baseStepSize=_number(step_size))
    if events:
        scenario = ET.SubElement(annotations, _q("ssc:Annotation"),
                                 type="com.github.ecos-platform.scenario")
        scenario.append(ecos_scenario(events, step_size, name))
    return root, resources


def _to_bytes(element: ET.Element) -> bytes:
    ET.indent(element)
    text = ET.tostring(element, encoding="unicode")
    return ('<?xml version="1.0" encoding="UTF-8"?>\n' + text + "\n").encode("utf-8")


def scenario_path(path) -> Path:
    """Where :func:`export_ssp` writes the OSP scenario of the archive ``path``."""
    path = Path(path)
    return path.with_name(f"{path.stem}-scenario.json")


def export_ssp(system: System, path, name: str = "AgcLoop", stop_time: float = 3.0,
               step_size: float = 1e-3, inputs: dict | None = None, events=()) -> Path:
    """Write ``system`` as the SSP archive ``path``; the path.

    ``inputs`` ({"controller.x_ref": value}) adds start values of inputs; ``events`` (scenario
    :class:`~orchestrator.experiment.scenario.Event` or ``(time, "instance.input", value)``) are written
    for the hosts as the module says, the OSP file at :func:`scenario_path`.
    """
    path = Path(path)
    if path.is_dir():
        raise CosimError(f"{path} is a folder; name the .ssp file to write")
    root, resources = system_structure(system, name, stop_time, step_size, inputs, events)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as archive:
            archive.writestr("SystemStructure.ssd", _to_bytes(root))
            for name_, data in resources.items():
                archive.writestr(name_, data)
        if events:
            scenario_path(path).write_text(json.dumps(
                osp_scenario(events, step_size, stop_time, name), indent=2) + "\n")
    except OSError as error:
        raise CosimError(f"cannot write {path}: {error.strerror or error}") from error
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
