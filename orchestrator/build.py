"""Build the project's FMUs with pythonfmu: ``agc-cosim build [--out DIR]``.

Each FMU is one script (a registration-only slave class) plus the packages it imports, bundled
into ``resources/``. The script names are unique across FMUs because all FMUs loaded in one
process share one embedded interpreter, and with it ``sys.modules``.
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


def build_fmu(name: str, out: Path | str = "dist") -> Path:
    """Build the FMU ``name`` (a key of :data:`FMUS`) into the folder ``out``; its path."""
    from pythonfmu import FmuBuilder

    if name not in FMUS:
        raise KeyError(f"unknown FMU {name!r}; known: {', '.join(FMUS)}")
    script, packages = FMUS[name]
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    project_files = [ROOT / p for p in packages]
    if str(ROOT) not in sys.path:  # the builder imports the script to write its XML
        sys.path.insert(0, str(ROOT))
    with contextlib.redirect_stdout(io.StringIO()):
        path = FmuBuilder.build_FMU(ROOT / script, dest=out / f"{name}.fmu",
                                    project_files=project_files, **OPTIONS)
    log.info("built %s", path)
    return Path(path)


def sources(name: str) -> list[Path]:
    """The files the FMU ``name`` is built from: its script and its bundled packages' modules."""
    script, packages = FMUS[name]
    return [ROOT / script] + [f for p in packages for f in sorted((ROOT / p).glob("*.py"))]


def is_stale(name: str, out: Path | str) -> bool:
    """True when ``out/name.fmu`` is missing or older than any of its :func:`sources`."""
    fmu = Path(out) / f"{name}.fmu"
    if not fmu.is_file():
        return True
    built = fmu.stat().st_mtime
    return any(source.stat().st_mtime > built for source in sources(name))


#: ``--fmi`` choices: FMI 2.0 into ``out/``, FMI 3.0 into ``out/fmi3/`` (orchestrator.build_fmi3)
FMI_VERSIONS = {"2": ("2",), "3": ("3",), "both": ("2", "3")}


def build_all(out: Path | str = "dist", names=None, fmi: str = "2") -> list[Path]:
    """Build every FMU of :data:`FMUS` (or those in ``names``) into ``out`` as FMI ``fmi``
    (a key of :data:`FMI_VERSIONS`)."""
    from orchestrator.build_fmi3 import build_fmu3

    if fmi not in FMI_VERSIONS:
        raise ValueError(f"FMI version {fmi!r} is not one of {', '.join(FMI_VERSIONS)}")
    builders = {"2": build_fmu, "3": build_fmu3}
    return [builders[version](name, out) for version in FMI_VERSIONS[fmi]
            for name in (names or FMUS)]
