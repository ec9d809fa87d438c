"""Each Python FMU on its own bundled modules, whatever this process imported before it.

An FMU built with pythonfmu runs in the interpreter of the process that loads it, and Python
knows one module per name: once ``fmu_plant`` is in ``sys.modules`` (imported by the master
itself, from the source tree, to validate ``--set`` values; or by another FMU), every FMU that
imports ``fmu_plant`` gets that copy, not the one in its own ``resources/``. The FMU then runs
code it was not built from: the source tree's pure-Python modules instead of its compiled core
(``agc-cosim run`` and every sweep worker did), or another build's. The import happens only
while pythonfmu's binary instantiates the slave (it imports the script, and the script imports
its packages); afterwards the slave's classes and functions hold their own modules.

:func:`own_modules` is put around that: the names the FMU bundles (the top-level packages and
modules of its ``resources/``) are taken out of ``sys.modules``, its ``resources/`` goes first on
``sys.path``, and after the call the FMU's modules are kept aside for its next instance and
everything is put back as it was. pythonfmu's fmi2Reset creates the slave again from the class
already found (no import); the master wraps reset too, for a binding that would import. Hosts
other than this master (fmpy's ``simulate_fmu``, libcosim in-process) do not do this: load the
FMUs there before importing anything of this project in the same process.

Two kinds of names are left shared, as before: the standard library's, and a package this
process has loaded with compiled extensions of its own (numpy, or an FMU's compiled core loaded
by another host): most such extensions cannot be loaded twice in one process.

Threads: the swap holds a lock against other instantiations through this module, not against
imports in other threads of the process; a thread that imports one of the FMU's names while the
FMU is being instantiated gets the FMU's copy. The master instantiates from its own thread.
"""
from __future__ import annotations

import contextlib
import importlib.machinery
import os
import sys
import threading

#: resources folder -> {module name: module} of the FMU unzipped there, kept between instances
_OWN: dict = {}
_LOCK = threading.RLock()


def bundled_names(resources: str) -> set:
    """The top-level module and package names an FMU bundles in ``resources``."""
    names = set()
    try:
        entries = os.listdir(resources)
    except OSError:
        return names
    for entry in entries:
        path = os.path.join(resources, entry)
        if os.path.isdir(path):
            if os.path.isfile(os.path.join(path, "__init__.py")):
                names.add(entry)
        elif entry.endswith((".py", ".so", ".pyd")) and not entry.startswith("."):
            names.add(entry.split(".", 1)[0])
    return names


def _top(name: str) -> str:
    return name.partition(".")[0]


def _shared(names: set) -> set:
    """Of ``names``, those to leave shared: the standard library's, and those this process has
    loaded with an extension module among them (see the module docstring)."""
    suffixes = tuple(importlib.machinery.EXTENSION_SUFFIXES)
    shared = names & set(sys.stdlib_module_names)
    for name, module in list(sys.modules.items()):
        top = _top(name)
        if top in names and top not in shared and \
                (getattr(module, "__file__", None) or "").endswith(suffixes):
            shared.add(top)
    return shared


@contextlib.contextmanager
def own_modules(unzipdir):
    """While the FMU unzipped in ``unzipdir`` is instantiated: its bundled names resolve to its
    own ``resources/`` (or to the modules it imported there before); then ``sys.modules`` and
    ``sys.path`` are as they were. An FMU without Python in ``resources/`` is left alone."""
    resources = os.path.join(os.fspath(unzipdir), "resources")
    with _LOCK:
        names = bundled_names(resources)
        names -= _shared(names)
        if not names:
            yield
            return
        host = {n: sys.modules.pop(n) for n in list(sys.modules) if _top(n) in names}
        sys.modules.update(_OWN.get(resources, {}))
        before = set(sys.path)
        sys.path.insert(0, resources)
        try:
            yield
        finally:
            own = {n: sys.modules.pop(n) for n in list(sys.modules) if _top(n) in names}
            _OWN.setdefault(resources, {}).update(own)
            sys.modules.update(host)
            # this FMU's folder, as inserted here and by the binding; nothing another thread did
            mine = os.path.normpath(resources)
            sys.path[:] = [p for p in sys.path if p in before or os.path.normpath(p) != mine]


def modules_of(unzipdir) -> dict:
    """``{name: module}`` that the FMU unzipped in ``unzipdir`` imported from its own
    ``resources/`` (after its first instance), e.g. to run its modules without FMI."""
    return dict(_OWN.get(os.path.join(os.fspath(unzipdir), "resources"), {}))
