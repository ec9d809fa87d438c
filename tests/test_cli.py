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
from pathlib import Path

import numpy as np
import pytest

from conftest import ROOT, require_fmu
from orchestrator import cli, ssp
from orchestrator.build import CONTROLLERS, PLANT
from orchestrator.results import read_csv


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
        assert "resources/PidController.fmu" in z.namelist()


def test_build(capsys, tmp_path):
    code, out, _ = agc(capsys, "build", "--out", tmp_path)
    assert code == 0
    assert sorted(Path(line).name for line in out.split()) == sorted(
        f"{n}.fmu" for n in [PLANT, *CONTROLLERS.values()])


def test_subcommands_can_be_added(capsys):
    @cli.command("hello", "say hello")
    def hello(args):
        print(f"hello {args.name}")
        return 3

    hello.configure(lambda p: p.add_argument("--name", default="mill"))
    try:
        assert "hello" in cli.make_parser().format_help()
        code, out, _ = agc(capsys, "hello", "--name", "AGC")
        assert (code, out) == (3, "hello AGC\n")
    finally:
        del cli.COMMANDS["hello"]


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
    assert cli.ensure_fmus(None, ["pid"]) == Path("dist")
    assert "older than the sources; building" in capsys.readouterr().err
    assert (tmp_path / "dist" / f"{PLANT}.fmu").stat().st_mtime > 1.0
    os.utime(tmp_path / "dist" / f"{PLANT}.fmu", (1.0, 1.0))
    assert cli.ensure_fmus(tmp_path / "dist", ["pid"]) == tmp_path / "dist"
    assert f"warning: {PLANT}.fmu in" in capsys.readouterr().err
    assert (tmp_path / "dist" / f"{PLANT}.fmu").stat().st_mtime == 1.0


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
