"""Which model core an FMU runs: its compiled modules, or their pure-Python source.

The builder (``orchestrator.compile_core``) may put next to a model module ``m.py`` its
compiled form ``m.cpython-311-x86_64-linux-gnu.so``; Python imports the extension when its ABI
tag is this interpreter's, else the ``.py``. :func:`describe` tells which of the two each model
module of this FMU is, from the modules actually loaded, beside what the build recorded in
``resources/model_core.json``; the FMU logs it at its first call. Standard library only.
"""
from __future__ import annotations

import importlib.machinery
import json
import os
import sys

MANIFEST = "model_core.json"


def loaded(modules) -> dict:
    """``{name: "compiled" | "python" | "not loaded"}`` for the module names ``modules``."""
    suffixes = tuple(importlib.machinery.EXTENSION_SUFFIXES)
    result = {}
    for name in modules:
        module = sys.modules.get(name)
        path = getattr(module, "__file__", None) or ""
        result[name] = ("not loaded" if module is None else
                        "compiled" if path.endswith(suffixes) else "python")
    return result


def manifest(resources) -> dict:
    """The build's record in ``resources`` (``{}`` when there is none: an FMU built without
    it, or no resources folder)."""
    try:
        with open(os.path.join(resources, MANIFEST), encoding="utf-8") as file:
            return json.load(file)
    except (OSError, TypeError, ValueError):
        return {}


def describe(resources) -> str:
    """One line: which core this FMU runs, its compiled and its pure-Python modules, and why a
    module runs as Python (the build left it so, or it was built for another Python version or
    platform than this one)."""
    record = manifest(resources)
    compiled, fallback = record.get("compiled", {}), record.get("fallback", {})
    state = loaded(sorted(set(compiled) | set(fallback)))
    running = [m for m, s in state.items() if s == "compiled"]
    why: dict = {}
    for name in (m for m, s in state.items() if s == "python"):
        reason = fallback.get(name) or (
            f"built for {record.get('python')} on {record.get('platform')}, "
            f"this is {sys.implementation.cache_tag}")
        why.setdefault(reason, []).append(name)
    if not state:
        return "model core: pure Python (this FMU was built without a compiled core)"
    parts = []
    if running:
        parts.append(f"compiled (Cython {record.get('cython')}, {record.get('python')}): "
                     + ", ".join(running))
    parts += [f"pure Python ({reason}): {', '.join(names)}" for reason, names in why.items()]
    return "model core: " + "; ".join(parts)
