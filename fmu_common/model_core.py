"""Which model core an FMU runs: its compiled modules, or their pure-Python source.

The builder (``orchestrator.build.compile_core``) may put next to a model module ``m.py`` its
compiled form ``m.cpython-311-x86_64-linux-gnu.so``; Python imports the extension when its ABI
tag is this interpreter's, else the ``.py``. :func:`describe` tells which of the two each model
module of this FMU is, from the modules actually loaded, beside what the build recorded in
``resources/model_core.json``; the FMU logs it at its first call. Standard library only.

An extension with this interpreter's tag that still cannot load (built against a newer C library
than this machine's, say) is not an error either: :func:`fall_back_to_source`, called by each
model package's ``__init__``, imports the ``.py`` beside it instead and keeps the reason.
"""
from __future__ import annotations

import importlib.abc
import importlib.machinery
import json
import os
import sys

MANIFEST = "model_core.json"
#: module -> why its extension did not load (its .py runs instead)
NOT_LOADED: dict = {}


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
        reason = fallback.get(name) or NOT_LOADED.get(name) or (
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


def fall_back_to_source(package: str) -> None:
    """Import the ``.py`` of a module of ``package`` whose extension module fails to load."""
    for finder in sys.meta_path:
        if isinstance(finder, _SourceFallback):
            finder.packages.add(package)
            return
    sys.meta_path.insert(0, _SourceFallback({package}))


class _SourceFallback(importlib.abc.MetaPathFinder):
    """Finds modules of ``packages`` as usual; an extension module gets :class:`_Loader`."""

    def __init__(self, packages):
        self.packages = set(packages)

    def find_spec(self, name, path=None, target=None):
        if name.rpartition(".")[0] not in self.packages:
            return None
        spec = importlib.machinery.PathFinder.find_spec(name, path)
        if spec is None or not isinstance(spec.loader, importlib.machinery.ExtensionFileLoader):
            return spec
        source = os.path.join(os.path.dirname(spec.origin), name.rpartition(".")[2] + ".py")
        if os.path.isfile(source):
            spec.loader = _Loader(spec.loader, source)
        return spec


class _Loader(importlib.abc.Loader):
    """The extension's loader, or the source's when the extension does not load."""

    def __init__(self, extension, source):
        self.extension, self.source = extension, source

    def create_module(self, spec):
        try:
            return self.extension.create_module(spec)
        except ImportError as error:
            NOT_LOADED[spec.name] = f"its extension did not load: {error}".splitlines()[0]
            return None  # a plain module, filled from the source by exec_module

    def exec_module(self, module):
        name = module.__spec__.name
        if name not in NOT_LOADED:
            return self.extension.exec_module(module)
        module.__file__ = module.__spec__.origin = self.source
        module.__cached__ = None
        return importlib.machinery.SourceFileLoader(name, self.source).exec_module(module)
