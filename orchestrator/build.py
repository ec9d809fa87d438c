"""Build the project's FMUs with pythonfmu: ``agc-cosim build [--out DIR]``.

Each FMU is one script (a registration-only slave class) plus the packages it imports, bundled
into ``resources/``. The script names are unique across FMUs because all FMUs loaded in one
process share one embedded interpreter, and with it ``sys.modules``. The packages are bundled
as :mod:`orchestrator.compile_core` stages them: their ``.py`` files and, where a C compiler is
found, the compiled model core beside them.
"""
from __future__ import annotations

import contextlib
import io
import logging
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PLANT = "AgcPlant"
CONTROLLERS = {
    "adaptive": "AdaptiveBacksteppingController",
    "backstepping": "BacksteppingController",
    "pid": "PidController",
}
#: model identifier -> (script, bundled packages)
FMUS = {
    PLANT: ("fmu_plant/agc_plant_fmu.py", ("fmu_common", "fmu_plant")),
    "AdaptiveBacksteppingController": ("fmu_controller/adaptive_backstepping_fmu.py",
                                       ("fmu_common", "fmu_controller")),
    "BacksteppingController": ("fmu_controller/backstepping_fmu.py",
                               ("fmu_common", "fmu_controller")),
    "PidController": ("fmu_controller/pid_fmu.py", ("fmu_common", "fmu_controller")),
    # the mill around the cylinder (issue 14)
    "RollStand": ("fmu_plant/roll_stand_fmu.py", ("fmu_common", "fmu_plant")),
    "ForceController": ("fmu_controller/force_fmu.py", ("fmu_common", "fmu_controller")),
    "GaugeController": ("fmu_controller/gauge_fmu.py", ("fmu_common", "fmu_controller")),
}
#: FMI capability flags written into <CoSimulation>
OPTIONS = dict(canGetAndSetFMUstate=True, canSerializeFMUstate=True,
               canHandleVariableCommunicationStepSize=True, needsExecutionTool=True)

log = logging.getLogger(__name__)


def build_fmu(name: str, out: Path | str = "dist", core=None) -> Path:
    """Build the FMU ``name`` (a key of :data:`FMUS`) into the folder ``out``; its path.

    ``core`` is the :class:`orchestrator.compile_core.Core` of this build (what it compiles is
    shared by the FMUs built with it); by default one for this FMU alone, compiled if it can be.
    """
    from pythonfmu import FmuBuilder

    from orchestrator.compile_core import Core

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


def sources(name: str) -> list[Path]:
    """The files the FMU ``name`` is built from: its script and its bundled packages' modules
    (and their ``.pxd`` type declarations, which the compiled core is built with)."""
    script, packages = FMUS[name]
    return [ROOT / script] + [f for p in packages for pattern in ("*.py", "*.pxd")
                              for f in sorted((ROOT / p).glob(pattern))]


def is_stale(name: str, out: Path | str) -> bool:
    """True when ``out/name.fmu`` is missing or older than any of its :func:`sources`."""
    fmu = Path(out) / f"{name}.fmu"
    if not fmu.is_file():
        return True
    built = fmu.stat().st_mtime
    return any(source.stat().st_mtime > built for source in sources(name))


#: ``--fmi`` choices: FMI 2.0 into ``out/``, FMI 3.0 into ``out/fmi3/`` (orchestrator.build_fmi3)
FMI_VERSIONS = {"2": ("2",), "3": ("3",), "both": ("2", "3")}


def build_all(out: Path | str = "dist", names=None, fmi: str = "2", core=None) -> list[Path]:
    """Build every FMU of :data:`FMUS` (or those in ``names``) into ``out`` as FMI ``fmi`` (a
    key of :data:`FMI_VERSIONS`), with one ``core`` (:func:`build_fmu`; by default compiled if
    it can be): both FMI versions bundle the same model core."""
    from orchestrator.build_fmi3 import build_fmu3
    from orchestrator.compile_core import Core

    if fmi not in FMI_VERSIONS:
        raise ValueError(f"FMI version {fmi!r} is not one of {', '.join(FMI_VERSIONS)}")
    builders = {"2": build_fmu, "3": build_fmu3}
    with contextlib.ExitStack() as stack:
        core = core or stack.enter_context(Core())
        return [builders[version](name, out, core) for version in FMI_VERSIONS[fmi]
                for name in (names or FMUS)]
