"""agc-cosim, the console script: subcommands, outputs and one-line errors (exit code 2).

Runs with the real controllers go through a subprocess, as a user would run them; the others use
TestPController copied under the controllers' file names (fmpy reads the model identifier from
the model description, not from the file name).
"""
import json
import os
import shutil
import subprocess
import sys
import zipfile
from importlib.metadata import version
from pathlib import Path

import numpy as np
import pytest

from conftest import ROOT, require_fmu
from orchestrator import build, cli
from orchestrator.cli import registry
from orchestrator.cli.loop import ensure_fmus
from orchestrator.archives import ssp
from orchestrator.build import CONTROLLERS, PLANT
from orchestrator.master.results import read_csv


@pytest.fixture(scope="module")
def standin(fmu_dir, p_controller_fmu, tmp_path_factory):
    folder = tmp_path_factory.mktemp("standin")
    shutil.copy(require_fmu(fmu_dir, PLANT), folder)
    for name in CONTROLLERS.values():
        shutil.copy(p_controller_fmu, folder / f"{name}.fmu")
    return folder


def agc(capsys, *args):
    code = cli.main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


def assert_one_line_error(code, err, *fragments):
    assert code == 2
    assert err.startswith("agc-cosim: error: ") and "Traceback" not in err
    for fragment in fragments:
        assert fragment in err.splitlines()[0]


def test_scenarios_one_line_each(capsys):
    code, out, _ = agc(capsys, "scenarios")
    lines = out.splitlines()
    assert code == 0 and len(lines) >= 3
    assert {line.split()[0] for line in lines} >= {"step-up", "step-down", "load-step"}
    assert any("200 kN" in line for line in lines if line.startswith("load-step"))


def test_run_writes_csv_plot_and_metrics(capsys, standin, tmp_path):
    csv, png = tmp_path / "run.csv", tmp_path / "run.png"
    code, out, _ = agc(capsys, "run", "--scenario", "step-up", "--controller", "pid",
                       "--fmus", standin, "--stop-time", 0.3, "--set", "plant.F_c=3250",
                       "--set", "controller.Kp=1e4", "--output", csv, "--plot", png)
    assert code == 0
    assert out.splitlines()[0].startswith("| controller | peak abs e [um]")
    assert "| pid |" in out
    result = read_csv(csv)
    assert result.names[0] == "time" and result.time[-1] == pytest.approx(0.3)
    assert result["controller.v"][1] == pytest.approx(1e4 * 5e-4)   # --set reached the FMU
    assert png.read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize("args, fragments", [
    (["--scenario", "step-upp"], ["unknown scenario 'step-upp'", "did you mean step-up"]),
    (["--scenario", "step-up", "--step", "7e-4"], ["does not divide"]),
    (["--scenario", "step-up", "--step", "nan"], ["not finite"]),
    (["--scenario", "step-up", "--step=-1e-3"], ["must be > 0"]),
    (["--scenario", "step-up", "--set", "plant.F_cc=1"], ["no variable 'F_cc'", "F_c"]),
    (["--scenario", "step-up", "--set", "plnt.F_c=1"], ["no instance 'plnt'"]),
    (["--scenario", "step-up", "--set", "plant.F_c"], ["INSTANCE.NAME=VALUE"]),
    (["--scenario", "step-up", "--gains", "papr"], ["no such gain set", "paper"]),
])
def test_errors_are_one_line(capsys, standin, args, fragments):
    code, _, err = agc(capsys, "run", "--controller", "pid", "--fmus", standin, *args)
    assert_one_line_error(code, err, *fragments)


def test_missing_fmu_folder_and_fmu(capsys, tmp_path):
    code, _, err = agc(capsys, "run", "--scenario", "step-up", "--controller", "pid",
                       "--fmus", tmp_path / "nope")
    assert_one_line_error(code, err, "no such folder")
    code, _, err = agc(capsys, "run", "--scenario", "step-up", "--controller", "pid",
                       "--fmus", tmp_path)
    assert_one_line_error(code, err, "AgcPlant.fmu, PidController.fmu not found",
                          "agc-cosim build --out")


def test_failed_step_reports_component_time_and_log(capsys, standin):
    code, _, err = agc(capsys, "run", "--scenario", "step-up", "--controller", "pid",
                       "--fmus", standin, "--set", "controller.Kp=-1")
    assert_one_line_error(code, err, "controller: fmi2DoStep at t = 0 s")
    assert "negative gain Kp = -1.0" in err


def test_export_ssp_builds_dist_when_missing(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, out, err = agc(capsys, "export-ssp", "--controller", "pid", "--output", "loop.ssp",
                         "--scenario", "step-down", "--set", "plant.F_c=3250")
    assert code == 0, err
    assert "building them there" in err
    assert (tmp_path / "dist" / f"{PLANT}.fmu").is_file()
    assert (tmp_path / "dist" / "PidController.fmu").is_file()
    assert ssp.validate(tmp_path / "loop.ssp") == []
    with zipfile.ZipFile(tmp_path / "loop.ssp") as z:
        plant_ssv = z.read("resources/plant.ssv").decode()
        assert 'name="x_start"' in plant_ssv and 'name="F_c"' in plant_ssv
        assert "resources/controller-PidController.fmu" in z.namelist()


def test_build(capsys, tmp_path):
    code, out, _ = agc(capsys, "build", "--out", tmp_path)
    assert code == 0
    assert sorted(Path(line).name for line in out.split()) == sorted(
        f"{n}.fmu" for n in build.FMUS)  # the registry: plant, controllers, the stand's FMUs


def test_subcommands_can_be_added(capsys):
    @registry.command("hello", "say hello")
    def hello(args):
        print(f"hello {args.name}")
        return 3

    hello.configure(lambda p: p.add_argument("--name", default="mill"))
    try:
        assert "hello" in cli.make_parser().format_help()
        code, out, _ = agc(capsys, "hello", "--name", "AGC")
        assert (code, out) == (3, "hello AGC\n")
    finally:
        del registry.COMMANDS["hello"]


def test_compare_with_the_real_controllers(fmu_dir, tmp_path):
    """The acceptance run, as a user runs it: three controllers on one figure, and metrics."""
    for name in CONTROLLERS.values():
        require_fmu(fmu_dir, name)
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    done = subprocess.run([sys.executable, "-m", "orchestrator.cli", "compare", "--scenario",
                           "load-step", "--fmus", str(fmu_dir), "--stop-time", "3.0",
                           "--gains", "paper", "--output-dir", str(tmp_path)],
                          capture_output=True, text=True, env=env, timeout=300)
    assert done.returncode == 0, done.stderr
    table = json.loads((tmp_path / "metrics.json").read_text())
    assert set(table) == set(CONTROLLERS)
    for controller, m in table.items():
        result = read_csv(tmp_path / f"load-step-{controller}.csv")
        e = result["plant.x"] - result["controller.x_d"]
        assert m["peak_abs_e_m"] == pytest.approx(np.max(np.abs(e[result.time < 2.5])))
        assert m["peak_abs_v_V"] <= 10.0 + 1e-12      # the drive limit v_max
        assert m["load_peak_abs_e_m"] > 0.0            # the 200 kN step compresses the oil
    assert (tmp_path / "load-step.png").read_bytes()[:4] == b"\x89PNG"
    assert len((tmp_path / "metrics.md").read_text().splitlines()) == 2 + len(CONTROLLERS)


def test_bad_arguments_fail_before_anything_is_built(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, _, err = agc(capsys, "compare", "--scenario", "nope")
    assert_one_line_error(code, err, "unknown scenario 'nope'")
    code, _, err = agc(capsys, "export-ssp", "--controller", "pid", "--output", "x.ssp",
                       "--set", "pump.F_c=1")
    assert_one_line_error(code, err, "no instance 'pump'")
    assert not (tmp_path / "dist").exists()


def test_adaptive_defaults_hold_in_a_jacobi_master(capsys, fmu_dir, tmp_path):
    """Nothing is set for the coupling: the adaptive controller's defaults serve a Jacobi run."""
    require_fmu(fmu_dir, "AdaptiveBacksteppingController")
    out = tmp_path / "jacobi.csv"
    code, _, err = agc(capsys, "run", "--scenario", "step-up", "--controller", "adaptive",
                       "--coupling", "jacobi", "--fmus", fmu_dir, "--output", out)
    assert code == 0, err
    result = read_csv(out)
    assert abs(result["plant.x"][-1] - 0.5e-3) < 1e-6
    assert np.max(np.abs(result["plant.x"] - result["controller.x_d"])) < 2e-6


def test_export_ssp_is_the_same_for_either_coupling_and_takes_a_sensor_set(capsys, fmu_dir,
                                                                           tmp_path):
    """The controllers' defaults serve every master: nothing in the archive depends on the
    coupling; --sensors realistic writes the sensor set into the plant's parameter set."""
    parameter_sets = {}
    for coupling, sensors in (("jacobi", "ideal"), ("gauss-seidel", "ideal"),
                              ("jacobi", "realistic")):
        path = tmp_path / f"{coupling}-{sensors}.ssp"
        code, _, err = agc(capsys, "export-ssp", "--controller", "adaptive", "--fmus", fmu_dir,
                           "--output", path, "--coupling", coupling, "--sensors", sensors)
        assert code == 0, err
        with zipfile.ZipFile(path) as z:
            parameter_sets[coupling, sensors] = (z.read("resources/controller.ssv").decode(),
                                                 z.read("resources/plant.ssv").decode())
    assert parameter_sets["jacobi", "ideal"] == parameter_sets["gauss-seidel", "ideal"]
    assert 'name="x_quantum"' in parameter_sets["jacobi", "realistic"][1]
    code, _, err = agc(capsys, "export-ssp", "--controller", "adaptive", "--fmus", fmu_dir,
                       "--output", tmp_path / "x.ssp", "--sensors", "perfect")
    assert code == 2 and "no such sensor set" in err


def test_stale_fmus_in_dist_are_rebuilt_and_in_fmus_dir_are_reported(capsys, fmu_dir, tmp_path,
                                                                        monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "dist").mkdir()
    for name in (PLANT, "PidController"):
        shutil.copy(require_fmu(fmu_dir, name), tmp_path / "dist")
        os.utime(tmp_path / "dist" / f"{name}.fmu", (1.0, 1.0))     # built in 1970
    assert ensure_fmus(None, ["pid"]) == Path("dist")
    assert "older than the sources; building" in capsys.readouterr().err
    assert (tmp_path / "dist" / f"{PLANT}.fmu").stat().st_mtime > 1.0
    os.utime(tmp_path / "dist" / f"{PLANT}.fmu", (1.0, 1.0))
    assert ensure_fmus(tmp_path / "dist", ["pid"]) == tmp_path / "dist"
    assert f"warning: {PLANT}.fmu in" in capsys.readouterr().err
    assert (tmp_path / "dist" / f"{PLANT}.fmu").stat().st_mtime == 1.0


# ---- regressions: one line and exit 2, never a traceback or a silent run ----------------
def scenario_file(tmp_path, data, name="custom.json"):
    path = tmp_path / name
    path.write_text(json.dumps(data))
    return path


LOAD_AT_ZERO = {"description": "a load from the start", "stop_time": 0.1, "step_size": 0.001,
                "inputs": {"controller.x_ref": 0.0, "plant.F_load": 0.0},
                "events": [{"time": 0.0, "variable": "plant.F_load", "value": 1e5}]}


def test_a_load_event_at_t_0_is_scored(capsys, standin, tmp_path):
    """It raised IndexError in settle_time (nothing before the load)."""
    code, out, err = agc(capsys, "run", "--scenario", scenario_file(tmp_path, LOAD_AT_ZERO),
                         "--controller", "pid", "--fmus", standin)
    assert code == 0, err
    header, _, row = out.splitlines()[:3]
    cells = dict(zip(header.split("|"), row.split("|")))
    assert cells[" peak abs e [um] "].strip() == "n/a"
    assert float(cells[" load peak abs e [um] "]) > 0.0


@pytest.mark.parametrize("command", ["run", "export-ssp"])
@pytest.mark.parametrize("args, fragments", [
    (["--set", "plant.x=1"], ["plant.x", "is a continuous output", "cannot be set"]),
    (["--set", "plant.m_c=-1"], ["plant.m_c = -1 is outside its range [0, 1e+12]"]),
    (["--set", "plant.m_c=0"], ["m_c = 0.0 must be > 0"]),
    (["--set", "plant.F_s=1000"], ["F_s", "F_c"]),
    (["--set", "plant.m_c=nan"], ["not finite"]),
    (["--step", "0.0007"], ["does not divide"]),
    (["--step", "0"], ["must be > 0"]),
])
def test_run_and_export_ssp_refuse_the_same_arguments(capsys, standin, tmp_path, command,
                                                      args, fragments):
    """One validation for both: export-ssp wrote plant.x = 1 into the .ssv, m_c = -1 for the
    host to fail at, and a step that does not divide the run; run went on after the FMU only
    logged plant.x = 1."""
    output = ["--output", tmp_path / "x.ssp"] if command == "export-ssp" else []
    code, _, err = agc(capsys, command, "--scenario", "step-up", "--controller", "pid",
                       "--fmus", standin, *output, *args)
    assert_one_line_error(code, err, *fragments)
    assert not (tmp_path / "x.ssp").exists()


@pytest.mark.parametrize("command", ["run", "export-ssp"])
def test_the_controllers_ranges(capsys, fmu_dir, tmp_path, command):
    require_fmu(fmu_dir, "PidController")
    output = ["--output", tmp_path / "x.ssp"] if command == "export-ssp" else []
    code, _, err = agc(capsys, command, "--scenario", "step-up", "--controller", "pid",
                       "--fmus", fmu_dir, "--set", "controller.Kp=-1", *output)
    assert_one_line_error(code, err, "--set controller.Kp = -1 is outside its range [0, ")


def test_export_ssp_refuses_a_loop_that_does_not_run(capsys, standin, tmp_path):
    code, _, err = agc(capsys, "export-ssp", "--controller", "pid", "--fmus", standin,
                       "--set", "controller.Kp=-1", "--output", tmp_path / "x.ssp")
    assert_one_line_error(code, err, "fails in the project's jacobi master")
    assert not (tmp_path / "x.ssp").exists()


@pytest.mark.parametrize("data, fragments", [
    ([{"stop_time": 1.0}], ["the top level must be an object, not a list"]),
    ({"stop_time": 1.0, "events": [{"time": -1.0, "variable": "controller.x_ref",
                                    "value": 0.0}]}, ["events[0].time = -1.0 must be >= 0"]),
    ({"stop_time": 1.0, "events": [{"time": 1.5, "variable": "controller.x_ref",
                                    "value": 0.0}]}, ["t = 1.5 s lies outside"]),
    ({"stop_time": 1.0, "events": [{"time": 0.5, "variable": "controller.x_refs",
                                    "value": 0.0}]}, ["no variable 'x_refs'", "x_ref"]),
    ({"stop_time": 1.0, "events": [{"time": 0.5, "variable": "plant.x", "value": 0.0}]},
     ["plant.x is a output, not an input"]),
    ({"stop_time": 1.0, "start_values": {"plant": {"xdot": 1.0}}}, ["xdot", "cannot be set"]),
    ({"stop_time": 1.0, "start_values": {"pump": {"F_c": 1.0}}}, ["no component 'pump'"]),
])
@pytest.mark.parametrize("command", ["run", "export-ssp"])
def test_bad_scenario_files(capsys, standin, tmp_path, data, fragments, command):
    output = ["--output", tmp_path / "x.ssp"] if command == "export-ssp" else []
    code, _, err = agc(capsys, command, "--scenario", scenario_file(tmp_path, data),
                       "--controller", "pid", "--fmus", standin, *output)
    assert_one_line_error(code, err, *fragments)


def test_an_event_after_a_shorter_stop_time_is_refused(capsys, standin):
    code, _, err = agc(capsys, "run", "--scenario", "load-step", "--controller", "pid",
                       "--fmus", standin, "--stop-time", "1")
    assert_one_line_error(code, err, "plant.F_load at t = 2.5 s lies outside the run [0, 1] s")


def test_export_ssp_refuses_broken_fmus_and_a_folder(capsys, standin, tmp_path):
    broken = tmp_path / "broken"
    shutil.copytree(standin, broken)
    (broken / "PidController.fmu").write_bytes(
        (standin / "PidController.fmu").read_bytes()[:5000])                  # truncated
    code, _, err = agc(capsys, "export-ssp", "--controller", "pid", "--fmus", broken,
                       "--output", tmp_path / "x.ssp")
    assert_one_line_error(code, err, "cannot read", "BadZipFile")
    with zipfile.ZipFile(standin / f"{PLANT}.fmu") as source, \
            zipfile.ZipFile(broken / f"{PLANT}.fmu", "w") as target:     # broken XML
        for item in source.infolist():
            data = source.read(item)
            target.writestr(item, data[:-200] if item.filename == "modelDescription.xml" else data)
    shutil.copy(standin / "PidController.fmu", broken)
    code, _, err = agc(capsys, "export-ssp", "--controller", "pid", "--fmus", broken,
                       "--output", tmp_path / "x.ssp")
    assert_one_line_error(code, err, "cannot read", "AgcPlant.fmu")
    code, _, err = agc(capsys, "export-ssp", "--controller", "pid", "--fmus", standin,
                       "--output", tmp_path)
    assert_one_line_error(code, err, "is a folder")


def test_run_output_naming_a_folder(capsys, standin, tmp_path):
    code, _, err = agc(capsys, "run", "--scenario", "step-up", "--controller", "pid",
                       "--fmus", standin, "--stop-time", "0.01", "--output", tmp_path)
    assert_one_line_error(code, err, str(tmp_path), "Is a directory")


def test_export_ssp_writes_the_scenario_events(capsys, caplog, standin, tmp_path):
    """They were dropped without a word: the loop in the .ssp never left x = 0. (The stand-in
    controller declares no InitialUnknowns, so its x_ref step at t = 0 stays an event.)"""
    path = tmp_path / "up.ssp"
    code, out, err = agc(capsys, "export-ssp", "--controller", "pid", "--fmus", standin,
                         "--scenario", "load-step", "--output", path)
    assert code == 0, err
    osp = json.loads((tmp_path / "up-scenario.json").read_text())
    assert osp["end"] == 5.0
    assert [(e["time"], e["model"], e["variable"], e["action"], e["value"])
            for e in osp["events"]] == [(0.0, "controller", "x_ref", "override", 5e-4),
                                        (2.5, "plant", "F_load", "override", 2e5)]
    with zipfile.ZipFile(path) as z:
        ssd = z.read("SystemStructure.ssd").decode()
    assert 'type="com.github.ecos-platform.scenario"' in ssd
    assert 'id="plant::F_load"' in ssd and 'id="controller::x_ref"' in ssd
    assert "2 timed events (controller.x_ref, plant.F_load)" in caplog.text
    assert "OMSimulator and fmpy's SSP runner" in caplog.text
    assert ssp.validate(path) == []


def test_export_ssp_warns_about_a_loop_unstable_in_its_coupling(capsys, fmu_dir, tmp_path):
    """The traditional backstepping controller in a Jacobi master: 364 um, a limit cycle."""
    require_fmu(fmu_dir, "BacksteppingController")
    code, _, err = agc(capsys, "export-ssp", "--controller", "backstepping", "--fmus", fmu_dir,
                       "--output", tmp_path / "bs.ssp")
    assert code == 0
    assert "warning: this loop oscillates with jacobi coupling" in err and "364" in err
    code, _, err = agc(capsys, "export-ssp", "--controller", "backstepping", "--fmus", fmu_dir,
                       "--output", tmp_path / "bs-gs.ssp", "--coupling", "gauss-seidel")
    assert code == 0 and "warning" not in err


def test_a_step_longer_than_the_design_is_warned_and_scored(capsys, fmu_dir):
    """A 0.3 s step makes the PID loop bang-bang (+-10 V): it was scored "limit cycle: no",
    without a warning."""
    require_fmu(fmu_dir, "PidController")
    code, out, err = agc(capsys, "run", "--scenario", "step-up", "--controller", "pid",
                         "--fmus", fmu_dir, "--step", "0.3")
    assert code == 0, err
    assert "warning: the communication step 0.3 s is longer than controller" in err
    assert "crossover" in err and "0.0149 s" in err
    assert out.splitlines()[2].split("|")[-2].strip() == "yes"
    code, out, err = agc(capsys, "run", "--scenario", "step-up", "--controller", "pid",
                         "--fmus", fmu_dir, "--stop-time", "0.5")
    assert code == 0 and "warning" not in err
    assert out.splitlines()[2].split("|")[-2].strip() == "no"   # a transient, not a cycle


def test_version(capsys):
    with pytest.raises(SystemExit) as stop:
        cli.main(["--version"])
    assert stop.value.code == 0
    from orchestrator.master import stepping

    out = " ".join(capsys.readouterr().out.split())  # argparse wraps the line
    assert out == f"agc-cosim {version('agc-cosim')}; master loop: {stepping.describe()}"
    assert out.split("master loop: ")[1].split()[0] in ("compiled", "python")


def test_vv_shows_the_fmu_loggers_and_not_matplotlib(standin, tmp_path):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    done = subprocess.run([sys.executable, "-m", "orchestrator.cli", "-vv", "run", "--scenario",
                           "step-up", "--controller", "pid", "--fmus", str(standin),
                           "--stop-time", "0.01", "--plot", str(tmp_path / "p.png")],
                          capture_output=True, text=True, env=env, timeout=120)
    assert done.returncode == 0, done.stderr
    lines = done.stderr.splitlines()
    assert any(line.startswith("fmu.plant: DEBUG: instantiated AgcPlant.fmu") for line in lines)
    assert any(line.startswith("fmu.controller: DEBUG: fmi2ExitInitializationMode")
               for line in lines)
    assert not [line for line in lines if line.startswith("matplotlib")]


def test_sensors_option_measures_through_the_sensor_set(capsys, fmu_dir, tmp_path):
    """--sensors realistic: the controller sees the encoder and transducer readings (x_m
    quantised to 0.1 um, p_L_m noisy), the plant's true x is recorded beside them."""
    require_fmu(fmu_dir, "PidController")
    out = tmp_path / "realistic.csv"
    code, _, err = agc(capsys, "run", "--scenario", "step-up", "--controller", "pid",
                       "--sensors", "realistic", "--fmus", fmu_dir, "--output", out,
                       "--stop-time", "0.2")
    assert code == 0, err
    result = read_csv(out)
    x_m = np.asarray(result["plant.x_m"])
    assert np.allclose(x_m / 1e-7, np.round(x_m / 1e-7), atol=1e-6)
    assert np.std(np.asarray(result["plant.p_L_m"]) - np.asarray(result["plant.p_L"])) > 1e4
    code, _, err = agc(capsys, "run", "--scenario", "step-up", "--controller", "pid",
                       "--sensors", "nope", "--fmus", fmu_dir)
    assert code == 2 and "no such sensor set" in err and "Traceback" not in err


def test_a_bad_master_loop_choice_is_one_line(capsys, standin, monkeypatch):
    monkeypatch.setenv("AGC_COSIM_MASTER_LOOP", "turbo")
    code, _, err = agc(capsys, "run", "--scenario", "step-up", "--controller", "pid",
                       "--fmus", standin)
    assert_one_line_error(code, err, "AGC_COSIM_MASTER_LOOP='turbo' is not one of")
