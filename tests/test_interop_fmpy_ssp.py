"""fmpy's SSP runner (``fmpy.ssp.simulation.simulate_ssp``, fmpy 0.3.32) as a host of every
archive the project exports: the loop with each controller and sensor set, the roll stand in
each mode, FMI 2.0 and FMI 3.0 (the archives of tests/ssp_cases.py).

Each archive runs as a user runs it, ``simulate_ssp(path, stop_time=..., step_size=...)``, in a
subprocess (orchestrator.archives.hosts.run_fmpy_ssp), and ends where the project's Jacobi
master ends (fmpy's runner is a Jacobi master: every component steps from the values of the
previous exchange). What fmpy does its own way, and how each comparison takes it:

* it labels each row with the time its step *started*: the values at the stop time are the row
  of the step that ends there; it sums ``time += step``, so it may take one step past the end;
* it starts every connector at 0 and passes nothing in initialization mode: the first step's
  inputs are 0, not the initial outputs. The loop's initial outputs are 0 (the piston at rest at
  x = 0; the encoder's first reading rounds to 0), so the loop ends bit for bit where the master
  ends. The stand's are not (300 kN on the piston): its first step loses the load, and 0.5 s
  later the load pressure is still 1.5 % and the piston 0.7 um away from the master's (1.5 s
  later: 0.09 % and 0.4 nm); with the initial outputs passed to that first step
  (``initial_exchange``) it ends where the master does, to 1e-9;
* it loads FMI 1.0 and 2.0 FMUs only (every other version as FMI 2.0: an FMI 3.0 archive fails
  with "Cannot find shared library .../binaries/linux64/..."); with each FMU loaded by its own
  version (``fmi3_loading``) its algorithm runs the FMI 3.0 archives, which end where the
  master ends;
* it runs no timed events: the loop's set-point step at t = 0 is a start value in the archive
  (orchestrator.archives.ssp), the stand's speed ramp and target change come later (after
  these runs end) and are not run by fmpy (the export warns).
"""
from __future__ import annotations

import pytest

from orchestrator import build
from orchestrator.archives import hosts, ssp
from orchestrator.mill import stand as mill
from ssp_cases import LOOP_NAMES, MODES, STAND_NAMES, fmus, loop_case, stand_case

pytest.importorskip("fmpy.ssp.simulation")

LOOP_STOP = 1.0
STAND_STOP = 0.5


def same(theirs: dict, ours: dict, names, rel=1e-9):
    for name in names:
        print(f"{name}: fmpy {theirs[name]!r}, project master {ours[name]!r}, "
              f"difference {theirs[name] - ours[name]:.3g}")
        assert theirs[name] == pytest.approx(ours[name], rel=rel, abs=1e-15), name


def clean(log):
    """The FMUs' messages but their first-call note of the model core they run."""
    return [line for line in log if "model core:" not in line]


@pytest.mark.parametrize("sensors", ["ideal", "realistic"])
@pytest.mark.parametrize("controller", tuple(build.CONTROLLERS))
@pytest.mark.parametrize("version", ["2", "3"])
def test_each_loop_archive_ends_where_the_jacobi_master_ends(fmu_dir, fmu3_dir, tmp_path,
                                                             version, controller, sensors):
    folder = fmus(version, fmu_dir, fmu3_dir, (build.PLANT, build.CONTROLLERS[controller]))
    archive, step, ours = loop_case(folder, controller, sensors, tmp_path, LOOP_STOP)
    assert not ssp.scenario_path(archive).exists()   # the step at t = 0 is a start value
    theirs = hosts.run_fmpy_ssp(archive, LOOP_STOP, step, LOOP_NAMES,
                                fmi3_loading=version == "3")
    assert theirs["time"] == pytest.approx(LOOP_STOP, abs=1e-9)
    assert not clean(theirs["log"]), theirs["log"]
    same(theirs, ours, LOOP_NAMES)
    assert ours["controller.x_d"] > 0.4e-3   # the set-point step reached the host


@pytest.fixture(scope="module")
def stand_archives(fmu_dir, fmu3_dir, tmp_path_factory):
    """``(archive, step, the master's final values)`` per (FMI version, mode)."""
    out = {}
    for version in ("2", "3"):
        folder = fmus(version, fmu_dir, fmu3_dir, mill.stand_fmus())
        for mode in MODES:
            out[version, mode] = stand_case(folder, mode, tmp_path_factory.mktemp("stand"),
                                            STAND_STOP)
    return out


@pytest.mark.parametrize("mode", MODES)
def test_the_stand_archive_differs_only_by_fmpy_s_zero_first_step(stand_archives, mode):
    archive, step, ours = stand_archives["2", mode]
    as_shipped = hosts.run_fmpy_ssp(archive, STAND_STOP, step, STAND_NAMES)
    assert not clean(as_shipped["log"]), as_shipped["log"]
    for name in STAND_NAMES:   # the first step without the load, not yet forgotten
        print(f"{name}: fmpy as shipped {as_shipped[name]!r}, master {ours[name]!r}")
        assert as_shipped[name] == pytest.approx(ours[name], rel=5e-2)
    assert as_shipped["plant.x"] == pytest.approx(ours["plant.x"], abs=2e-6)
    exchanged = hosts.run_fmpy_ssp(archive, STAND_STOP, step, STAND_NAMES,
                                   initial_exchange=True)
    same(exchanged, ours, STAND_NAMES)


@pytest.mark.parametrize("mode", MODES)
def test_the_fmi3_stand_archive_runs_like_the_fmi2_one(stand_archives, mode):
    archive, step, ours = stand_archives["3", mode]
    theirs = hosts.run_fmpy_ssp(archive, STAND_STOP, step, STAND_NAMES, fmi3_loading=True,
                                initial_exchange=True)
    assert not clean(theirs["log"]), theirs["log"]
    same(theirs, ours, STAND_NAMES)
    assert ours == stand_archives["2", mode][2]   # and the master runs both versions alike


def test_fmpy_as_shipped_loads_no_fmi3_fmu(stand_archives):
    """fmpy 0.3.32's runner instantiates every FMU that is not FMI 1.0 as FMI 2.0: the FMI 3.0
    archive is valid (fmpy's own reader validates it) but does not load."""
    from fmpy.ssp.ssd import read_ssd

    archive, step, _ = stand_archives["3", "monitor"]
    assert ssp.validate(archive) == []
    assert {c.name for c in read_ssd(str(archive)).system.elements} == \
        {"plant", "controller", "stand", "gauge"}
    with pytest.raises(Exception, match="binaries/linux64"):
        hosts.run_fmpy_ssp(archive, STAND_STOP, step, ["plant.x"])
