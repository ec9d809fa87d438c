"""A fresh process that runs the FMUs of one folder, for ``test_compile_core.py``.

All FMUs in one process share its interpreter and so ``sys.modules``: whichever copy of
``fmu_plant.physics`` is imported first (the test process's source tree, or an FMU's
``resources/``) is the one every FMU of that process runs. So each core is run in a process of
its own, where the FMUs are loaded before anything imports the project's packages:

    python tests/core_child.py report|report-all|libcosim FMU_DIR OUT.npz

loads the plant and the adaptive controller (their log kept), then runs the report's quick runs
(``report``: ``orchestrator.studies.report_cases.plan(quick=True)``), all of the report's runs
(``report-all``, minutes: not a test, a check to run by hand) or each controller's loop in
libcosim (``libcosim``), saves every recorded signal into ``OUT.npz`` and prints, as JSON, the
file each model module was loaded from and the FMUs' first log messages.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path[:0] = [str(HERE), str(HERE.parent)]

PLANT = "AgcPlant"
CONTROLLERS = ("PidController", "BacksteppingController", "AdaptiveBacksteppingController")


def preload(fmu_dir: Path, isolate: bool = True):
    """Instantiate, initialise and step the plant and one controller: their scripts import the
    model modules from their own ``resources/``. Their log messages and those modules. Without
    ``isolate`` the modules stay in ``sys.modules``, as in a plain host, so that libcosim's
    instances in this process (which it loads itself) share them."""
    from fmu_harness import Harness

    import atexit
    import shutil
    import tempfile

    from fmpy import extract

    from orchestrator.master.isolation import modules_of

    messages, modules = [], {}
    for name in (PLANT, "AdaptiveBacksteppingController"):
        # its own folder, kept after close: later imports of the package's other modules
        # (libcosim's PID and backstepping instances) resolve there, not to the source tree
        folder = extract(str(fmu_dir / f"{name}.fmu"), unzipdir=tempfile.mkdtemp())
        atexit.register(shutil.rmtree, folder, True)
        harness = Harness(fmu_dir / f"{name}.fmu", isolate=isolate, unzipdir=folder)
        harness.start()
        harness.step(1e-3)
        messages += [text for _, text in harness.messages]
        if isolate:  # else they are in sys.modules, read after the run
            modules.update(modules_of(harness.unzipdir))
        harness.close()
    return messages, modules


def report(fmu_dir: Path, quick: bool = True) -> dict:
    """``{"<run slug>|<signal>": values}`` of the report's (quick) runs."""
    from orchestrator.studies import report_cases as cases
    from orchestrator.studies.sampling import nominal_values

    nominal = nominal_values(fmu_dir / f"{PLANT}.fmu",
                             fmu_dir / "AdaptiveBacksteppingController.fmu")
    signals = {}
    for config, case in cases.plan(quick=quick, has_delay=True):
        out = cases.execute(config, case, fmu_dir, nominal)
        run = cases.slug(config.label, case.label, case.scenario)
        if "error" in out:
            raise SystemExit(f"{run}: {out['error']}")
        signals.update({f"{run}|{n}": column for n, column in zip(out["names"], out["data"].T)})
    return signals


def libcosim(fmu_dir: Path) -> dict:
    """The final plant state of each controller's loop in libcosim (Jacobi, 3 s at 1 ms)."""
    from test_interop_libcosim import JACOBI_START, PLANT_STATE, Loop

    signals = {}
    for name in CONTROLLERS:
        loop = Loop()
        plant, _ = loop.add_loop("", fmu_dir / f"{PLANT}.fmu", fmu_dir / f"{name}.fmu",
                                 controller_start=JACOBI_START.get(name, {}))
        loop.run()
        signals.update({f"{name}|plant.{k}": v for k, v in loop.values(plant, PLANT_STATE).items()})
    return signals


def main(mode: str, fmu_dir: str, out: str) -> None:
    import numpy as np

    fmu_dir = Path(fmu_dir)
    messages, loaded = preload(fmu_dir, isolate=mode != "libcosim")
    signals = (libcosim(fmu_dir) if mode == "libcosim" else
               report(fmu_dir, quick=mode == "report"))
    if mode == "libcosim":  # libcosim's instances import into this process's sys.modules
        loaded = dict(sys.modules)
    modules = {name: getattr(module, "__file__", None) for name, module in loaded.items()
               if name.startswith(("fmu_plant.", "fmu_controller."))}
    np.savez(out, **{k: np.asarray(v, float) for k, v in signals.items()})
    print(json.dumps({"modules": modules, "messages": messages}))


if __name__ == "__main__":
    main(*sys.argv[1:])
