"""The one registry of the project's FMUs: each model identifier, its script and what it bundles.

Build, tests, SSP export and docs all loop over :data:`FMUS`; a test fails when a model is
missing from it. Each FMU is one script (a registration-only slave class) plus the packages it
imports, bundled into ``resources/``. The script names are unique across FMUs because all FMUs
loaded in one process share one embedded interpreter, and with it ``sys.modules``.
"""
from __future__ import annotations

from pathlib import Path

#: the project's top folder (the packages the FMUs bundle sit in it)
ROOT = Path(__file__).resolve().parents[2]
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
    # the mill around the cylinder
    "RollStand": ("fmu_plant/roll_stand_fmu.py", ("fmu_common", "fmu_plant")),
    "ForceController": ("fmu_controller/force_fmu.py", ("fmu_common", "fmu_controller")),
    "GaugeController": ("fmu_controller/gauge_fmu.py", ("fmu_common", "fmu_controller")),
}
#: ``--fmi`` choices: FMI 2.0 into ``out/``, FMI 3.0 into ``out/fmi3/`` (:mod:`.fmi3`)
FMI_VERSIONS = {"2": ("2",), "3": ("3",), "both": ("2", "3")}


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
