"""Export a :class:`~orchestrator.system.System` as an SSP 1.0 archive (``.ssp``).

The archive holds ``SystemStructure.ssd`` at its root and, in ``resources/``, every component's
FMU and one parameter file ``<instance>.ssv`` per component, referenced from the component's
``ParameterBindings``. Each component lists its Real inputs and outputs as connectors with
causality and unit; the units are defined in ``Units`` with the FMU's base-unit exponents. The
``DefaultExperiment`` carries the Open Simulation Platform's fixed-step annotation, which
libcosim reads for its step size (other tools ignore it, as SSP allows).

The documents use the SSP 1.0 namespaces with the prefixes of the standard's examples (``ssd``,
``ssc``, ``ssv``): libcosim reads the XML by those literal prefixes. They validate against the
SSP 1.0 schemas (fmpy ships them: :func:`validate`).
"""
from __future__ import annotations

import math
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

from fmpy import read_model_description

from orchestrator.fmi import CosimError
from orchestrator.system import System, split_name

NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
      "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
      "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
      "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations"}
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


def system_structure(system: System, name: str = "AgcLoop", stop_time: float = 3.0,
                     step_size: float = 1e-3, inputs: dict | None = None):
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
        md = read_model_description(str(comp.path))
        descriptions[comp.name] = md
        unit_defs = {u.name: u for u in md.unitDefinitions}
        variables = {v.name: v for v in md.modelVariables}
        fmu_res = f"resources/{comp.path.name}"
        if fmu_res in resources and resources[fmu_res] != comp.path.read_bytes():
            raise CosimError(f"two different FMUs named {comp.path.name}")
        resources[fmu_res] = comp.path.read_bytes()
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
        values = _start_values(md, {**comp.start_values, **extra.get(comp.name, {})})
        for var_name in values:
            if var_name not in variables:
                raise CosimError(f"{comp.name} has no variable {var_name!r}")
        ssv_res = f"resources/{comp.name}.ssv"
        ssv = parameter_set(f"{comp.name}-parameters", values, variables, unit_defs)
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
    return root, resources


def _to_bytes(element: ET.Element) -> bytes:
    ET.indent(element)
    text = ET.tostring(element, encoding="unicode")
    return ('<?xml version="1.0" encoding="UTF-8"?>\n' + text + "\n").encode("utf-8")


def export_ssp(system: System, path, name: str = "AgcLoop", stop_time: float = 3.0,
               step_size: float = 1e-3, inputs: dict | None = None) -> Path:
    """Write ``system`` as the SSP archive ``path``; the path.

    ``inputs`` ({"controller.x_ref": value}) adds start values of inputs to the parameter files.
    """
    root, resources = system_structure(system, name, stop_time, step_size, inputs)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as archive:
        archive.writestr("SystemStructure.ssd", _to_bytes(root))
        for name_, data in resources.items():
            archive.writestr(name_, data)
    return path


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
