"""The whole roll stand as one SSP: exported, schema-valid, run by libcosim and by ecos (if
``ecospy`` is installed; a non-Python host, libpython preloaded) with a plain init, and compared
with the project master's Jacobi run (the coupling of both hosts' fixed-step algorithms) within
1e-9 relative. Both hosts pass on the outputs they read in initialization mode, so this holds
because every FMU computes its outputs when they are read there (fmu_common.core).

The coil here has no timed events (one speed, one target): it runs at its initial speed and
thickness target. ecos applies parameter sets by name across components, so its copy names
every component's set "initial" (orchestrator.archives.ssp names them per component).
"""
from dataclasses import replace

import pytest

from conftest import require_fmu
from orchestrator.mill import coil, stand as mill
from orchestrator.archives import ssp

libcosim = pytest.importorskip("libcosimpy.CosimExecution")
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level  # noqa: E402
from libcosimpy.CosimObserver import CosimObserver  # noqa: E402
from fmpy import read_model_description  # noqa: E402

log_output_level(CosimLogLevel.ERROR)
_FULL = coil.load("coil-30")
COIL = replace(_FULL, stop_time=1.5, target=_FULL.target[:1], speed=_FULL.speed[:1])
NS = 1_000_000_000
COMPARED = (("plant", "x"), ("plant", "p_L"), ("stand", "F"), ("stand", "h"),
            ("stand", "h_gauge"), ("gauge", "x_ref"), ("controller", "v"))


@pytest.fixture(scope="module")
def archive(fmu_dir, tmp_path_factory):
    for name in mill.stand_fmus("monitor"):
        require_fmu(fmu_dir, name)
    path = tmp_path_factory.mktemp("stand_ssp") / "stand.ssp"
    system, starts, events = mill.export_setup(fmu_dir, COIL, "monitor")
    assert events == []
    return ssp.export_ssp(system, path, name="RollStand_monitor", stop_time=COIL.stop_time,
                          step_size=COIL.step_size, inputs=starts)


def test_the_stand_ssp_validates_and_holds_four_components(archive):
    assert ssp.validate(archive) == []
    import zipfile

    with zipfile.ZipFile(archive) as z:
        names = z.namelist()
    # each FMU that gets start values is packed as <instance>-<FMU>.fmu carrying them
    for fmu in ("AgcPlant", "AdaptiveBacksteppingController", "RollStand", "GaugeController"):
        assert [n for n in names if n.startswith("resources/") and n.endswith(f"{fmu}.fmu")]


def run_in_libcosim(archive, fmu_dir):
    execution = libcosim.CosimExecution.from_ssp_file(str(archive))
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    index = {info.name.decode(): info.index for info in execution.slave_infos()}
    assert sorted(index) == ["controller", "gauge", "plant", "stand"]
    assert execution.simulate_until(int(round(COIL.stop_time * NS)))
    paths = {c.name: c.path for c in mill.stand_system(fmu_dir, COIL, "monitor").components.values()}
    theirs = {}
    for instance, name in COMPARED:
        vr = {v.name: v.valueReference for v in read_model_description(str(paths[instance])).modelVariables}
        theirs[(instance, name)] = observer.last_real_values(index[instance], [vr[name]])[0]
    return theirs


def test_libcosim_runs_the_stand_and_rolls_the_target(archive, fmu_dir):
    theirs = run_in_libcosim(archive, fmu_dir)
    assert abs(theirs[("stand", "h")] - COIL.h_target) < 2e-6
    assert abs(theirs[("plant", "x")] - mill.setup(COIL)["x"]) < 20e-6


@pytest.fixture(scope="module")
def master_jacobi(fmu_dir):
    """The same stand through the project's master, Jacobi, from the SSP's start values."""
    system = mill.stand_system(fmu_dir, COIL, "monitor")
    inputs, _, _ = mill.run_inputs(COIL, "monitor", stepped_speed=True)
    starts = {**mill.consistent_starts(system, COIL, "monitor"), **inputs}
    for qualified, value in starts.items():
        if qualified not in inputs:
            system.set_start(qualified, value)
    ours = system.run(COIL.stop_time, COIL.step_size, inputs=inputs, coupling="jacobi",
                      order=mill.order_of(system), progress=False)
    return {f"{i}.{n}": float(ours[f"{i}.{n}"][-1]) for i, n in COMPARED}


def same(theirs, ours):
    for name, value in theirs.items():
        print(f"{name}: host {value!r}, project master {ours[name]!r}")
        assert value == pytest.approx(ours[name], rel=1e-9, abs=1e-15), name


def test_libcosim_runs_it_like_the_project_master(archive, fmu_dir, master_jacobi):
    theirs = run_in_libcosim(archive, fmu_dir)
    same({f"{i}.{n}": v for (i, n), v in theirs.items()}, master_jacobi)


ECOS_RUN = r'''
import json, re, sys, zipfile
from ecospy import EcosSimulation
src, dst, stop = sys.argv[1], sys.argv[2], float(sys.argv[3])
with zipfile.ZipFile(src) as a, zipfile.ZipFile(dst, "w") as b:
    for n in a.namelist():
        data = a.read(n)
        if n.endswith(".ssv"):  # ecos applies parameter sets by name: one name for all
            data = re.sub(rb'(<ssv:ParameterSet[^>]*name=")[^"]*"', rb'\1initial"', data)
        b.writestr(n, data)
sim = EcosSimulation(step_size=1e-3, ssp_path=dst)
sim.init(parameter_set="initial")
sim.step_until(stop)
print(json.dumps({f"{i}.{n}": sim.get_real(f"{i}::{n}") for i, n in json.loads(sys.argv[4])}))
sim.terminate()
'''


@pytest.fixture(scope="module")
def ecos_run(archive, tmp_path_factory):
    """The stand SSP in ecos (a non-Python host: libpython preloaded), final values."""
    pytest.importorskip("ecospy", reason="ecos check: pip install ecospy")
    import json
    import os
    import subprocess
    import sys
    import sysconfig
    from pathlib import Path

    libpython = Path(sysconfig.get_config_var("LIBDIR")) / sysconfig.get_config_var("INSTSONAME")
    env = {"PATH": f"{Path(sys.executable).parent}{os.pathsep}/usr/bin{os.pathsep}/bin",
           "LD_PRELOAD": str(libpython)}
    renamed = tmp_path_factory.mktemp("ecos") / "stand-ecos.ssp"
    done = subprocess.run([sys.executable, "-c", ECOS_RUN, str(archive), str(renamed),
                           str(COIL.stop_time), json.dumps(COMPARED)],
                          capture_output=True, text=True, env=env, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_ecos_runs_the_stand_and_rolls_the_target(ecos_run):
    assert abs(ecos_run["stand.h"] - COIL.h_target) < 2e-6
    assert abs(ecos_run["plant.x"] - mill.setup(COIL)["x"]) < 20e-6


def test_ecos_runs_it_like_the_project_master(ecos_run, master_jacobi):
    same(ecos_run, master_jacobi)
