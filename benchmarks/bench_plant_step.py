"""What one plant step costs, nominal and under large rolling loads, against an older plant.

For each case (inputs held from the given start, 1 ms communication steps) prints the median
over ``--repeats`` runs of the mean time per step and the slowest single step, for

(a) ``physics.advance`` called directly (the floor), and
(b) ``AgcPlant.fmu`` stepped through fmpy (``fmi2SetReal`` of the inputs + ``fmi2DoStep``),

for this tree and for a baseline revision (``--baseline REV``, default ``HEAD~1``; its
``fmu_common`` and ``fmu_plant`` are taken with ``git archive`` into a temporary folder, loaded
and built from there), the runs of both interleaved in this one process, and the ratios
this/baseline. The baseline is run only on the cases it survives (``--baseline-cases``): the
plant before its bounded step control hung at 7e5 N and overflowed at 1 MN.

Run: ``.venv/bin/python benchmarks/bench_plant_step.py [--baseline REV] [--repeats 5]``.
"""
from __future__ import annotations

import argparse
import contextlib
import importlib.util
import io
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

from fmpy.fmi1 import FMICallException

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

#: name -> (start state, inputs (v, F_load, k_load, x_load), seconds)
CASES = {
    "nominal 1 V from rest": ((0.0, 0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), 0.5),
    "nominal 1 V, 50 kN": ((0.0, 0.0, 0.0, 0.0), (1.0, 5e4, 0.0, 0.0), 0.5),
    "100 kN from rest": ((0.0, 0.0, 0.0, 0.0), (0.0, 1e5, 0.0, 0.0), 0.3),
    "1 MN from rest": ((0.0, 0.0, 0.0, 0.0), (0.0, 1e6, 0.0, 0.0), 0.3),
    "3.6 MN from rest": ((0.0, 0.0, 0.0, 0.0), (0.0, 3.6e6, 0.0, 0.0), 0.3),
    "3.6 MN moving": ((1.98e-3, 3.96e-3, 2.34e4, 5.04e-6), (5.0, 3.6e6, 0.0, 0.0), 0.3),
    "100 MN from rest": ((0.0, 0.0, 0.0, 0.0), (0.0, 1e8, 0.0, 0.0), 0.1),
    "k_load 3e9 N/m, 200 kN": ((0.0, 0.0, 0.0, 0.0), (1.0, 2e5, 3e9, 1e-4), 0.3),
    # the work bound: the first step is refused (Discard) after MAX_SUBSTEPS substeps
    "1 GN from rest (refused)": ((0.0, 0.0, 0.0, 0.0), (0.0, 1e9, 0.0, 0.0), 0.001),
}
#: the cases the plant before its bounded step control survived (7e5 N from rest hung it, 1 MN overflowed)
BASELINE_CASES = ("nominal 1 V from rest", "nominal 1 V, 50 kN", "100 kN from rest",
                  "k_load 3e9 N/m, 200 kN")


def load_tree(rev: str, into: Path) -> Path:
    """``fmu_common`` and ``fmu_plant`` of ``rev`` extracted into ``into``; that folder."""
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev, "fmu_common", "fmu_plant"],
                             capture_output=True, check=True).stdout
    with tarfile.open(fileobj=io.BytesIO(archive)) as tar:
        tar.extractall(into)
    return into


def physics_of(tree: Path, name: str):
    """The module ``fmu_plant/physics.py`` of ``tree``, imported under ``name``."""
    saved = {k: sys.modules.pop(k) for k in list(sys.modules) if k.startswith("fmu_")}
    sys.path.insert(0, str(tree))
    try:
        spec = importlib.util.spec_from_file_location(name, tree / "fmu_plant" / "physics.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
    finally:
        sys.path.remove(str(tree))
        for k in [k for k in sys.modules if k.startswith("fmu_")]:
            del sys.modules[k]
        sys.modules.update(saved)
    return module


def build_plant(tree: Path, out: Path) -> Path:
    from pythonfmu import FmuBuilder

    with contextlib.redirect_stdout(io.StringIO()):
        return Path(FmuBuilder.build_FMU(
            tree / "fmu_plant" / "agc_plant_fmu.py", dest=out / "AgcPlant.fmu",
            project_files=[tree / "fmu_common", tree / "fmu_plant"],
            canGetAndSetFMUstate=True, canSerializeFMUstate=True,
            canHandleVariableCommunicationStepSize=True, needsExecutionTool=True))


class PhysicsRun:
    def __init__(self, physics, case):
        self.physics, (self.x0, self.u, seconds) = physics, case
        self.steps = round(seconds / 1e-3)
        self.params = dict(physics.DEFAULTS)

    def __call__(self):
        x, advance, worst = self.x0, self.physics.advance, 0.0
        clock = time.perf_counter
        start = clock()
        for _ in range(self.steps):
            t = clock()
            try:
                x = advance(x, self.u, 1e-3, self.params)
            except getattr(self.physics, "StepRefused", ()):
                pass
            worst = max(worst, clock() - t)
        return (clock() - start) / self.steps, worst


class FmuRun:
    """The plant FMU through fmpy, state restored to the case's start before each run."""

    def __init__(self, path, case, unzipdir):
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave

        md = read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path), unzipdir=unzipdir),
                             modelIdentifier="AgcPlant", instanceName="bench")
        self.fmu.instantiate()
        self.fmu.setupExperiment(startTime=0.0)
        x0, u, seconds = case
        names = ("x_start", "xdot_start", "p_L_start", "z_start")
        self.fmu.setReal([self.vr[n] for n in names], list(x0))
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()
        inputs = [n for n in ("v", "F_load", "k_load", "x_load") if n in self.vr]
        self.input_vrs, self.u = [self.vr[n] for n in inputs], list(u[:len(inputs)])
        self.steps = round(seconds / 1e-3)
        self.start_state = self.fmu.getFMUstate()

    def __call__(self):
        fmu, vrs, u = self.fmu, self.input_vrs, self.u
        fmu.setFMUstate(self.start_state)
        clock, worst, t_now = time.perf_counter, 0.0, 0.0
        start = clock()
        for _ in range(self.steps):
            t = clock()
            fmu.setReal(vrs, u)
            try:
                fmu.doStep(currentCommunicationPoint=t_now, communicationStepSize=1e-3)
                t_now += 1e-3
            except FMICallException:     # a refused step (Discard): the time stays
                pass
            worst = max(worst, clock() - t)
        return (clock() - start) / self.steps, worst


def medians(runs: dict, repeats: int) -> dict:
    """``{key: (median mean-per-step, median worst step)}``, the runs interleaved."""
    samples = {key: [] for key in runs}
    for _ in range(repeats):
        for key, run in runs.items():
            samples[key].append(run())
    return {key: (statistics.median(s[0] for s in v), statistics.median(s[1] for s in v))
            for key, v in samples.items()}


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--baseline", default="HEAD~1", help="git revision to compare with")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        trees = {"this": ROOT, "baseline": load_tree(args.baseline, tmp / "baseline")}
        modules = {k: physics_of(tree, f"physics_{k}") for k, tree in trees.items()}
        fmus = {k: build_plant(tree, tmp / f"fmu_{k}") for k, tree in trees.items()}
        print(f"plant step, 1 ms, this tree against {args.baseline}: median of {args.repeats} "
              "interleaved runs of the mean per step [us] and the slowest step [ms]")
        print(f"{'case':26s} {'layer':8s} {'this us':>9s} {'worst ms':>9s} {'base us':>9s} "
              f"{'worst ms':>9s} {'ratio':>6s}")
        for n, (name, case) in enumerate(CASES.items()):
            runs = {}
            for tree in ("this", "baseline") if name in BASELINE_CASES else ("this",):
                runs[("physics", tree)] = PhysicsRun(modules[tree], case)
                runs[("fmu", tree)] = FmuRun(fmus[tree], case, tmp / f"unzip_{n}_{tree}")
            result = medians(runs, args.repeats)
            for layer in ("physics", "fmu"):
                mean, worst = result[(layer, "this")]
                line = f"{name:26s} {layer:8s} {mean * 1e6:9.1f} {worst * 1e3:9.2f}"
                if (layer, "baseline") in result:
                    b_mean, b_worst = result[(layer, "baseline")]
                    line += f" {b_mean * 1e6:9.1f} {b_worst * 1e3:9.2f} {mean / b_mean:6.2f}"
                else:
                    line += f" {'(baseline hangs or overflows)':>32s}"
                print(line)


if __name__ == "__main__":
    main()
