"""The files a user writes: scenarios, coils, electrodes, mills. Found by name or path, read as
JSON, checked against a JSON Schema with one clear line per mistake.

Every kind of file is found the same way (:func:`find`): a name shipped in
``orchestrator/data/<folder>/<name>.json``, or the path of the user's own ``.json`` file, which
works wherever a name does. Its content is checked with :mod:`jsonschema` against the schema of
its kind (the schemas are built in Python from the models' own parameter tables, so the ranges
a file may give are the ranges the FMU accepts); each problem becomes one line naming where it
is, as the user wrote it::

    coil my-coil: mill.M = -5000000000.0 must be > 0
    coil my-coil: unknown key 'sped' (did you mean speed?); known: kind, ...

(:func:`problems`), and :func:`check` raises one :class:`~orchestrator.master.fmi.CosimError`
with every line. Checks a schema cannot express (a timeline out of order, ``eps_min >= eps_0``)
are the loaders' own, in the same form.
"""
from __future__ import annotations

import functools
import json
from pathlib import Path

from orchestrator.master.fmi import CosimError, close_matches

DATA = Path(__file__).resolve().parents[1] / "data"


def shipped(folder: str) -> list[str]:
    """The names of the files shipped in ``orchestrator/data/<folder>``, sorted."""
    return sorted(p.stem for p in (DATA / folder).glob("*.json"))


def find(name_or_path, folder: str, what: str) -> Path:
    """The file of ``name_or_path``: a user's ``.json`` file, else a shipped name of ``folder``.

    A CosimError (with the close names and the known ones) when it is neither.
    """
    text = str(name_or_path)
    path = Path(text).expanduser()
    if path.suffix == ".json":
        if not path.is_file():
            raise CosimError(f"{what} file {text}: no such file")
        return path
    candidate = DATA / folder / f"{text}.json"
    if candidate.is_file():
        return candidate
    known = shipped(folder)
    raise CosimError(f"unknown {what} {text!r}{close_matches(text, known)}; known: "
                     f"{', '.join(known) or 'none'} (or the path of a .json file)")


def read_json(path: Path, what: str):
    """The parsed JSON of ``path``; one line for a file that cannot be read or parsed."""
    try:
        return json.loads(Path(path).read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise CosimError(f"{what} file {path}: invalid JSON ({error})") from None
    except OSError as error:
        raise CosimError(f"{what} file {path}: cannot read it ({error.strerror or error})") from None


# ---- JSON Schema pieces --------------------------------------------------------------------
def number(domain: str = "any", limit: float = 1e12, description: str = "") -> dict:
    """The schema of a finite number in the domain of a :class:`fmu_common.variables.Var`."""
    schema: dict = {"type": "number", "finite": True, "minimum": -limit, "maximum": limit}
    if domain == "positive":
        schema["exclusiveMinimum"] = 0.0
    elif domain == "nonnegative":
        schema["minimum"] = 0.0
    elif domain == "nonpositive":
        schema["maximum"] = 0.0
    if description:
        schema["description"] = description
    return schema


def parameters(specs, names=None) -> dict:
    """``{name: number schema}`` of the :class:`~fmu_common.variables.Var` rows ``specs``
    (only those in ``names``, when given)."""
    return {s.name: number(s.domain, s.limit, f"{s.description} [{s.unit}]") for s in specs
            if names is None or s.name in names}


def strict(properties: dict, required=(), description: str = "") -> dict:
    """An object schema with exactly these ``properties`` (an unknown key is a mistake)."""
    schema = {"type": "object", "properties": dict(properties), "additionalProperties": False,
              "required": list(required)}
    if description:
        schema["description"] = description
    return schema


def timeline(value_schema: dict, description: str = "") -> dict:
    """``[[time, value], ...]``: a non-empty list of pairs (the order is checked by the loader)."""
    return {"type": "array", "minItems": 1, "description": description,
            "items": {"type": "array", "minItems": 2, "maxItems": 2,
                      "prefixItems": [number("nonnegative", 1e9), value_schema]}}


# ---- the problems, one line each -----------------------------------------------------------
def location(path) -> str:
    """``mill.M``, ``speed[1][0]``: where a value is, as the user wrote it."""
    out = ""
    for part in path:
        if isinstance(part, int):
            out += f"[{part}]"
            continue
        text = part if part.isidentifier() or part.replace("-", "_").isidentifier() \
            else repr(part)
        out += f".{text}" if out else text
    return out


def _bound(error) -> str:
    ops = {"minimum": ">=", "exclusiveMinimum": ">", "maximum": "<=", "exclusiveMaximum": "<"}
    return f"must be {ops[error.validator]} {error.validator_value:g}"


def _kind_of(value) -> str:
    return {dict: "an object", list: "a list", str: "a string", bool: "true or false",
            type(None): "null"}.get(type(value), "a number")


def _line(error) -> str:
    """One readable line for a :class:`jsonschema.ValidationError`."""
    where = location(error.absolute_path)
    at = f"{where}: " if where else ""
    v, value = error.validator, error.instance
    if v in ("oneOf", "anyOf") and error.context:
        # the branch for the value's own JSON type: its errors, not "must be a string"
        inner = [e for e in error.context if e.relative_path or e.validator != "type"]
        return "; ".join(dict.fromkeys(_line(e) for e in inner or error.context))
    if v == "additionalProperties":
        known = list(error.schema.get("properties", {}))
        unknown = sorted(set(value) - set(known))
        return "; ".join(f"{at}unknown key {key!r}{close_matches(key, known)}; known: "
                         f"{', '.join(known)}" for key in unknown)
    if v == "required":
        missing = [k for k in error.validator_value if k not in value]
        return f"{at}{', '.join(missing)} missing"
    if v in ("minimum", "exclusiveMinimum", "maximum", "exclusiveMaximum"):
        return f"{where} = {value!r} {_bound(error)}"
    if v == "type":
        wanted = error.validator_value
        wanted = " or ".join(wanted) if isinstance(wanted, list) else wanted
        return f"{where or 'the top level'} must be {_article(wanted)}, not {_kind_of(value)}"
    if v in ("enum", "const"):
        options = error.validator_value if v == "enum" else [error.validator_value]
        return (f"{where} = {value!r} is not one of {', '.join(map(str, options))}"
                f"{close_matches(str(value), map(str, options))}")
    if v == "finite":
        return f"{where} = {value!r} is not finite"
    if v == "pattern":
        return f"{at}{value!r} is not {error.schema.get('description', 'allowed here')}"
    if v in ("minItems", "maxItems"):
        n = error.validator_value
        return f"{where} must hold {'at least' if v == 'minItems' else 'at most'} {n} item" \
               f"{'s' if n != 1 else ''}"
    return f"{at}{error.message}"


def _article(kind: str) -> str:
    return {"object": "an object", "array": "a list", "number": "a number",
            "string": "a string", "boolean": "true or false"}.get(kind, kind)


@functools.lru_cache(maxsize=None)
def _validator():
    """JSON Schema 2020-12 with one keyword more, ``finite``: JSON's parser here reads ``NaN``
    and ``Infinity``, which every comparison of a plain schema lets through."""
    import math

    from jsonschema import Draft202012Validator, ValidationError, validators

    def finite(validator, wanted, instance, schema):
        if wanted and isinstance(instance, float) and not math.isfinite(instance):
            yield ValidationError(f"{instance!r} is not finite")

    return validators.extend(Draft202012Validator, {"finite": finite})


def problems(data, schema: dict) -> list[str]:
    """Every mistake of ``data`` against ``schema``, one line each, in the order of the file."""
    errors = sorted(_validator()(schema).iter_errors(data),
                    key=lambda e: [str(p) for p in e.absolute_path])
    lines = []
    for error in errors:
        line = _line(error)
        if line not in lines:
            lines.append(line)
    return lines


def fail(where: str, lines) -> None:
    """Raise one CosimError with ``where: line`` for each of ``lines`` (nothing when empty)."""
    lines = list(lines)
    if lines:
        raise CosimError("\n".join(f"{where}: {line}" for line in lines))


def check(data, schema: dict, where: str) -> None:
    """Raise the :func:`problems` of ``data`` as one CosimError, each line led by ``where``."""
    fail(where, problems(data, schema))


def ordered_times(points, where: str, strictly: bool = True) -> list[str]:
    """The lines for a timeline ``[[t, value], ...]`` whose times do not increase."""
    out = []
    for k in range(1, len(points)):
        t0, t1 = points[k - 1][0], points[k][0]
        if t1 < t0 or (strictly and t1 == t0):
            out.append(f"{where}[{k}] at t = {t1:g} s comes after t = {t0:g} s: times must "
                       "increase")
    return out
