"""Build one of the project's FMUs as FMI 2.0 Co-Simulation with pythonfmu.

The packages are bundled as :mod:`orchestrator.build.compile_core` stages them: their ``.py``
files and, where a C compiler is found, the compiled model core beside them.
"""
from __future__ import annotations

import contextlib
import io
import logging
import sys
from pathlib import Path

from orchestrator.build.registry import FMUS, ROOT

#: FMI capability flags written into <CoSimulation>
OPTIONS = dict(canGetAndSetFMUstate=True, canSerializeFMUstate=True,
               canHandleVariableCommunicationStepSize=True, needsExecutionTool=True)

log = logging.getLogger(__name__)


def build_fmu(name: str, out: Path | str = "dist", core=None) -> Path:
    """Build the FMU ``name`` (a key of :data:`FMUS`) into the folder ``out``; its path.

    ``core`` is the :class:`orchestrator.build.compile_core.Core` of this build (what it compiles is
    shared by the FMUs built with it); by default one for this FMU alone, compiled if it can be.
    """
    from pythonfmu import FmuBuilder

    from orchestrator.build.compile_core import Core

    if name not in FMUS:
        raise KeyError(f"unknown FMU {name!r}; known: {', '.join(FMUS)}")
    script, packages = FMUS[name]
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if str(ROOT) not in sys.path:  # the builder imports the script to write its XML
        sys.path.insert(0, str(ROOT))
    with contextlib.ExitStack() as stack:
        if core is None:
            core = stack.enter_context(Core())
        # the packages as copied (with their compiled modules) into a temporary folder
        project_files = core.project_files(name, [ROOT / p for p in packages],
                                           [ROOT / s for s, _ in FMUS.values()])
        with contextlib.redirect_stdout(io.StringIO()):
            path = FmuBuilder.build_FMU(ROOT / script, dest=out / f"{name}.fmu",
                                        project_files=project_files, **OPTIONS)
        log.info("built %s: %s", path, core.summary(name))
        for warning in core.warnings(name):  # a module that could not be compiled or loaded
            log.warning("%s.fmu: %s", name, warning)
    return Path(path)
