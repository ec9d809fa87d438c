"""Parameter files: the plant's values in SSP's parameter-value format (``.ssv``) or in JSON.

A parameter file gives values to the plant's parameters (the names of
:data:`fmu_plant.physics.PARAMETERS` and :data:`fmu_plant.sensors.PARAMETERS`), as a host reads
them: SSP 1.0's ``ssv:ParameterSet``, the standard file an SSP tool binds to a component, or a
JSON file of the same values with what a fit knows about them::

    <ssv:ParameterSet version="1.0" name="my-cylinder" ...>
      <ssv:Parameters>
        <ssv:Parameter name="F_c" description="fitted: 2631 N +- 0.21 % (95 %)">
          <ssv:Real value="2631.2" unit="N"/></ssv:Parameter> ...
      </ssv:Parameters>
      <ssv:Units> <ssc:Unit name="N"><ssc:BaseUnit kg="1" m="1" s="-2"/></ssc:Unit> ...

    {"kind": "parameters", "component": "plant", "description": "...",
     "parameters": {"F_c": {"value": 2631.2, "unit": "N", "std": 2.8, "interval": [...], ...},
                    "b_r": 0.27}}

A value in JSON is a number or an object with ``value`` (and what a fit adds: ``std``,
``interval``, ``start``, ``bounds``, ``status``); the ``fit`` object is free-form.

Reading (:func:`read`) checks everything a user can get wrong and says each mistake in one line:
an unknown name (with the close matches), a unit other than the plant's, a value outside the
plant's domain or rejected by the plant's own validation (``F_s < F_c``), a file that is not an
``.ssv`` or ``.json``. :func:`with_parameters` applies a file to the ``--set`` values of a
command: values for the plant and, on request, the same names for the controller's nominal
model of the plant (the names its law module has); ``--set`` wins over the file.

:func:`parameter_set` builds the ``ssv:ParameterSet`` element from plain values and units; the
SSP archive writer can build its per-component ``.ssv`` with it (its units and types come from
the FMU's model description, which this module does not need).
"""
from __future__ import annotations

import datetime
import json
import math
from pathlib import Path
from xml.etree import ElementTree as ET

from orchestrator.experiment import files
from orchestrator.master.fmi import CosimError, close_matches

SSV = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
SSC = "http://ssp-standard.org/SSP1/SystemStructureCommon"
ET.register_namespace("ssv", SSV)
ET.register_namespace("ssc", SSC)
BASE_UNIT_NAMES = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
#: the keys a parameter's JSON object may have
ENTRY_KEYS = ("value", "unit", "std", "interval", "start", "bounds", "status", "note")


def plant_specs() -> dict:
    """``{name: Var}`` of every plant parameter (physics and sensors)."""
    from fmu_plant import physics, sensors

    return {s.name: s for s in physics.PARAMETERS + sensors.PARAMETERS}


# ---- writing -------------------------------------------------------------------------------
def _number(value: float) -> str:
    return repr(float(value))


def parameter_set(name: str, values: dict, units: dict | None = None,
                  descriptions: dict | None = None, generation_tool: str = "agc-cosim"):
    """The ``ssv:ParameterSet`` element of ``values`` ({name: float}), each a Real with its unit
    from ``units`` ({name: unit}) and a ``description`` from ``descriptions``; every unit used
    is defined in ``ssv:Units`` with its SI base-unit exponents (:mod:`fmu_common.units`)."""
    from fmu_common.units import BASE_UNITS

    stamp = datetime.datetime.now(datetime.timezone.utc).replace(microsecond=0)
    root = ET.Element(f"{{{SSV}}}ParameterSet", version="1.0", name=name,
                      generationTool=generation_tool,
                      generationDateAndTime=stamp.isoformat().replace("+00:00", "Z"))
    params = ET.SubElement(root, f"{{{SSV}}}Parameters")
    used = []
    for var_name, value in values.items():
        p = ET.SubElement(params, f"{{{SSV}}}Parameter", name=var_name)
        if descriptions and descriptions.get(var_name):
            p.set("description", descriptions[var_name])
        real = ET.SubElement(p, f"{{{SSV}}}Real", value=_number(value))
        unit = (units or {}).get(var_name)
        if unit:
            real.set("unit", unit)
            if unit not in used:
                used.append(unit)
    if used:
        node = ET.SubElement(root, f"{{{SSV}}}Units")
        for unit in used:
            u = ET.SubElement(node, f"{{{SSC}}}Unit", name=unit)
            base = ET.SubElement(u, f"{{{SSC}}}BaseUnit")
            for base_name, exponent in BASE_UNITS.get(unit, {}).items():
                base.set(base_name, str(exponent))
    return root


def write_ssv(path, values: dict, name: str = "parameters", descriptions: dict | None = None,
              units: dict | None = None) -> Path:
    """Write ``values`` of the plant as an ``.ssv`` file; the path. Units default to the
    plant's own."""
    specs = plant_specs()
    units = units or {k: specs[k].unit for k in values if k in specs}
    root = parameter_set(name, values, units, descriptions)
    ET.indent(root)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text('<?xml version="1.0" encoding="UTF-8"?>\n'
                    + ET.tostring(root, encoding="unicode") + "\n", encoding="utf-8")
    return path


def write_json(path, values: dict, description: str = "", entries: dict | None = None,
               fit: dict | None = None) -> Path:
    """Write ``values`` as a JSON parameter file; ``entries`` ({name: {std, interval, ...}})
    are added to each value's object, ``fit`` as the free-form ``fit`` object."""
    specs = plant_specs()
    parameters = {}
    for name, value in values.items():
        entry = {"value": float(value)}
        if name in specs:
            entry["unit"] = specs[name].unit
        entry.update((entries or {}).get(name, {}))
        parameters[name] = entry
    record = {"kind": "parameters", "component": "plant", "description": description,
              "parameters": parameters}
    if fit is not None:
        record["fit"] = fit
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(record, indent=1, default=_plain) + "\n", encoding="utf-8")
    return path


def _plain(value):
    """numpy scalars and arrays as JSON numbers and lists."""
    if hasattr(value, "tolist"):
        return value.tolist()
    raise TypeError(f"{type(value).__name__} is not JSON")


# ---- reading -------------------------------------------------------------------------------
def schema() -> dict:
    """The JSON Schema of a JSON parameter file (module docstring)."""
    number = files.number()
    entry = {"oneOf": [number, files.strict({
        "value": number, "unit": {"type": "string"}, "std": number,
        "interval": {"type": "array", "items": number, "minItems": 2, "maxItems": 2},
        "start": number,
        "bounds": {"type": "array", "items": {"type": ["number", "null"]}, "minItems": 2,
                   "maxItems": 2},
        "status": {"type": "string"}, "note": {"type": "string"}}, required=("value",))]}
    return files.strict({
        "kind": {"enum": ["parameters"]}, "component": {"enum": ["plant"]},
        "description": {"type": "string"},
        "parameters": {"type": "object", "additionalProperties": entry},
        "fit": {"type": "object"}}, required=("parameters",))


def _read_json(path: Path, where: str) -> tuple[dict, dict]:
    data = files.read_json(path, "parameter")
    files.check(data, schema(), where)
    values, units = {}, {}
    for name, entry in data["parameters"].items():
        if isinstance(entry, dict):
            values[name] = float(entry["value"])
            if "unit" in entry:
                units[name] = entry["unit"]
        else:
            values[name] = float(entry)
    return values, units


def _read_ssv(path: Path, where: str) -> tuple[dict, dict]:
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as error:
        raise CosimError(f"{where}: not valid XML ({error})") from None
    except OSError as error:
        raise CosimError(f"{where}: cannot read it ({error.strerror or error})") from None
    if root.tag != f"{{{SSV}}}ParameterSet":
        raise CosimError(f"{where}: the root element is {root.tag.split('}')[-1]!r}, not an "
                         "ssv:ParameterSet of SSP 1.0")
    values, units, problems = {}, {}, []
    for k, p in enumerate(root.iter(f"{{{SSV}}}Parameter")):
        name = p.get("name")
        typed = [c for c in p if c.tag.split("}")[-1] in ("Real", "Integer", "Boolean",
                                                           "String", "Enumeration", "Binary")]
        if not name or not typed:
            problems.append(f"Parameter {k} has no name or no value")
            continue
        kind = typed[0].tag.split("}")[-1]
        if kind not in ("Real", "Integer"):
            problems.append(f"{name}: a {kind} value; the plant's parameters are Real")
            continue
        try:
            value = float(typed[0].get("value"))
        except (TypeError, ValueError):
            problems.append(f"{name}: value {typed[0].get('value')!r} is not a number")
            continue
        if not math.isfinite(value):
            problems.append(f"{name} = {value!r} is not finite")
            continue
        values[name] = value
        if typed[0].get("unit"):
            units[name] = typed[0].get("unit")
    files.fail(where, problems)
    return values, units


def read(path) -> dict[str, float]:
    """The plant values of the parameter file ``path`` (``.ssv`` or ``.json``), checked: one
    CosimError line per unknown name, wrong unit or impossible value."""
    from fmu_plant import physics, sensors

    path = Path(path).expanduser()
    where = f"--parameters {path}"
    if not path.is_file():
        raise CosimError(f"{where}: no such file")
    if path.suffix == ".ssv":
        values, units = _read_ssv(path, where)
    elif path.suffix == ".json":
        values, units = _read_json(path, where)
    else:
        raise CosimError(f"{where}: expected an .ssv (SSP parameter values) or a .json file")
    specs = plant_specs()
    problems = []
    for name in values:
        if name not in specs:
            problems.append(f"{name} is not a parameter of the plant{close_matches(name, specs)}")
        elif name in units and units[name] != specs[name].unit:
            problems.append(f"{name} is given in {units[name]!r}; the plant's unit is "
                            f"{specs[name].unit!r}")
    files.fail(where, problems)
    merged = {**physics.DEFAULTS, **{s.name: s.start for s in sensors.PARAMETERS}, **values}
    files.fail(where, physics.validate_parameters(merged) + sensors.validate(merged))
    return values


def with_parameters(sets: dict, path, controller: str | None = None) -> dict:
    """``sets`` ({"plant": {...}, "controller": {...}}, from ``--set``) with the values of the
    parameter file ``path`` added beneath them (``--set`` wins); with ``controller`` (a key of
    :data:`orchestrator.experiment.loop.LAW_MODULES`) also the values the controller's law
    module has a nominal parameter for. ``path`` None: ``sets`` as they are."""
    if path is None:
        return sets
    values = read(path)
    out = {instance: dict(v) for instance, v in sets.items()}
    out["plant"] = {**values, **sets.get("plant", {})}
    if controller:
        names = controller_names(controller)
        nominal = {k: v for k, v in values.items() if k in names}
        out["controller"] = {**nominal, **sets.get("controller", {})}
    return out


def controller_names(controller: str) -> set:
    """The plant parameters that ``controller``'s law module has as nominal values."""
    import importlib

    from orchestrator.experiment.loop import LAW_MODULES

    module = importlib.import_module(LAW_MODULES[controller])
    return {s.name for s in module.PARAMETERS} & set(plant_specs())
