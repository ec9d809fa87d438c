"""The exported archives in OpenModelica's OMSimulator, its Python API and its program, run
unmodified with a plain initialisation (orchestrator.archives.omsimulator, docs/openmodelica.md).

OMSimulator is not installable from the package index here and not part of CI: this module runs
only where ``OMSIMULATOR_HOME`` names an OMSimulator install prefix (built from source), and is
skipped elsewhere. It prints what docs/openmodelica.md quotes: each archive's final values in
each way of running it against the project's Jacobi master (OMSimulator's fixed-step master is
a Jacobi master).

What OMSimulator does its own way: it sums ``time + h`` and ends 3 s at 1 ms with a step of
2.2e-13 s (the FMUs carry it into no step: fmu_common.core.MIN_STEP); the program writes its
result file with 12 significant digits; it reads an FMI 3.0 FMU's ``InitialUnknown`` rows by
the FMI 2.0 element name ``InitialUnknowns`` (src/OMSimulatorLib/Values.cpp, the FMI 3 parser),
finds none, takes every output as depending on every input and reports an algebraic loop
(``info: Alg. loop (size 4/10)``), which it then solves in one pass: the results are the same.
"""
from __future__ import annotations

import pytest

from conftest import require_fmu
from orchestrator import build
from orchestrator.archives import omsimulator
from orchestrator.mill import stand as mill
from ssp_cases import LOOP_NAMES, MODES, STAND_NAMES, fmus, loop_case, stand_case

pytestmark = pytest.mark.skipif(omsimulator.home() is None,
                                reason=f"set {omsimulator.VARIABLE} to an OMSimulator install "
                                       "prefix to run the archives in OMSimulator")
LOOP_STOP = 3.0   # the whole step-up: its last step is OMSimulator's 2.2e-13 s remainder
STAND_STOP = 1.5


def check(label, archive, step, ours, names, stop_time):
    version = label.split()[1]
    api = omsimulator.run_api(archive, stop_time, step, names)
    program = omsimulator.run_program(archive, stop_time, names)
    assert program["exit"] == 0
    for way, theirs, rel in (("API", api, 1e-9), ("program", program, 1e-9)):
        assert theirs["time"] == pytest.approx(stop_time, abs=1e-12)
        for name in names:
            print(f"{label} {name}: OMSimulator {way} {theirs[name]!r}, project master "
                  f"{ours[name]!r}, difference {theirs[name] - ours[name]:.3g}")
            assert theirs[name] == pytest.approx(ours[name], rel=rel, abs=1e-14), (way, name)
        problems = [line for line in theirs["log"] if "error" in line.lower()
                    or "warning" in line.lower()]
        assert not problems, (way, problems)
        loops = [line for line in theirs["log"] if "Alg. loop" in line]
        print(f"{label} {way}: {loops or 'no algebraic loop'}")
        if version == "2":
            assert not loops   # the InitialUnknowns' dependencies are read
    print(f"{label} program: exit {program['exit']}, {program['rows']} result rows")


@pytest.mark.parametrize("sensors", ["ideal", "realistic"])
@pytest.mark.parametrize("controller", tuple(build.CONTROLLERS))
@pytest.mark.parametrize("version", ["2", "3"])
def test_the_loop_runs_in_omsimulator_as_exported(fmu_dir, fmu3_dir, tmp_path, version,
                                                  controller, sensors):
    folder = fmus(version, fmu_dir, fmu3_dir, (build.PLANT, build.CONTROLLERS[controller]))
    archive, step, ours = loop_case(folder, controller, sensors, tmp_path, LOOP_STOP)
    check(f"FMI {version} loop {controller} {sensors}", archive, step, ours, LOOP_NAMES,
          LOOP_STOP)


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("version", ["2", "3"])
def test_the_stand_runs_in_omsimulator_as_exported(fmu_dir, fmu3_dir, tmp_path, version, mode):
    folder = fmus(version, fmu_dir, fmu3_dir, mill.stand_fmus())
    archive, step, ours = stand_case(folder, mode, tmp_path, STAND_STOP)
    check(f"FMI {version} stand {mode}", archive, step, ours, STAND_NAMES, STAND_STOP)


def test_the_api_steps_at_1_ms_whatever_the_archive_says(fmu_dir, tmp_path):
    """The program takes the step from the System's org.openmodelica annotation; the Python API
    does not: without setFixedStepSize a 0.5 ms archive runs at 1 ms (two rows a point)."""
    from orchestrator.archives import ssp
    from orchestrator.master.system import agc_system

    system = agc_system(require_fmu(fmu_dir, build.PLANT), require_fmu(fmu_dir, "PidController"))
    archive = ssp.export_ssp(system, tmp_path / "half.ssp", stop_time=0.1, step_size=5e-4,
                             inputs={"controller.x_ref": 5e-4})
    api = omsimulator.run_api(archive, 0.1, None, ["plant.x"], result=tmp_path / "api.csv")
    program = omsimulator.run_program(archive, 0.1, ["plant.x"])
    api_rows = len((tmp_path / "api.csv").read_text().splitlines()) - 1
    print(f"0.1 s of a 0.5 ms archive: API {api_rows} result rows, program {program['rows']}")
    assert api_rows == 2 * 100 + 2            # 1 ms: two rows a point, two at the start
    assert program["rows"] == 2 * 200 + 2     # 0.5 ms
    assert api["plant.x"] != program["plant.x"]
