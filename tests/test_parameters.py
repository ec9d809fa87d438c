"""orchestrator.experiment.parameters: .ssv and JSON parameter files, read back exactly, every
mistake one line; applied to --set beneath it, and to the controller's nominal values on request."""
import json
import subprocess
import sys
import zipfile

import pytest

from conftest import ROOT, require_fmu
from orchestrator.experiment import parameters
from orchestrator.master.fmi import CosimError

VALUES = {"F_c": 2631.25, "b_r": 0.2712, "C_t": 1.0999e-10, "beta_e": 8.2e8}


def test_ssv_round_trip_is_exact_and_valid(tmp_path):
    path = parameters.write_ssv(tmp_path / "my.ssv", VALUES, "my-cylinder",
                                {"F_c": "fitted: 2631 N +- 0.2 % (95 %)"})
    assert parameters.read(path) == VALUES
    text = path.read_text()
    assert 'unit="m3/(s.Pa)"' in text and 'description="fitted: 2631 N' in text
    # valid against SSP 1.0's schema (fmpy ships it), inside an archive as a host gets it
    from orchestrator.archives import ssp

    archive = tmp_path / "a.ssp"
    with zipfile.ZipFile(archive, "w") as z:
        z.writestr("resources/plant.ssv", text)
    assert ssp.validate(archive) == []


def test_json_round_trip_and_plain_numbers(tmp_path):
    path = parameters.write_json(tmp_path / "my.json", VALUES, "d",
                                 {"F_c": {"std": 1.5, "status": "identified"}}, {"chi2": 1.0})
    record = json.loads(path.read_text())
    assert record["parameters"]["F_c"] == {"value": 2631.25, "unit": "N", "std": 1.5,
                                           "status": "identified"}
    assert parameters.read(path) == VALUES
    plain = tmp_path / "plain.json"
    plain.write_text(json.dumps({"parameters": {"m_c": 1800}}))
    assert parameters.read(plain) == {"m_c": 1800.0}


@pytest.mark.parametrize("content, suffix, message", [
    ({"parameters": {"F_cc": 1.0}}, ".json",
     "F_cc is not a parameter of the plant .did you mean F_c"),
    ({"parameters": {"F_c": {"value": 1.0, "unit": "kN"}}}, ".json",
     "given in 'kN'; the plant's unit is 'N'"),
    ({"parameters": {"m_c": -1.0}}, ".json", "m_c = -1.0 must be > 0"),
    ({"parameters": {"F_s": 1000.0}}, ".json", "F_s = 1000.0 must be >= F_c"),
    ({"parameters": {"F_c": "a lot"}}, ".json", "F_c"),
    ({"parameter": {}}, ".json", "unknown key 'parameter'"),
    ("<x/>", ".ssv", "not an ssv:ParameterSet"),
    ("not xml <", ".ssv", "not valid XML"),
    ("F_c=3", ".txt", "expected an .ssv"),
])
def test_bad_files_say_what_is_wrong_in_one_line(tmp_path, content, suffix, message):
    path = tmp_path / f"bad{suffix}"
    path.write_text(json.dumps(content) if isinstance(content, dict) else content)
    with pytest.raises(CosimError, match=message) as caught:
        parameters.read(path)
    assert str(path) in str(caught.value)


def test_with_parameters_puts_set_on_top_and_fills_the_controller(tmp_path):
    path = parameters.write_ssv(tmp_path / "p.ssv", VALUES)
    sets = parameters.with_parameters({"plant": {"F_c": 3000.0}}, path)
    assert sets["plant"] == {**VALUES, "F_c": 3000.0} and "controller" not in sets
    both = parameters.with_parameters({}, path, "pid")
    assert both["controller"] == {"C_t": VALUES["C_t"], "beta_e": VALUES["beta_e"]}  # no F_c
    adaptive = parameters.with_parameters({}, path, "adaptive")
    assert adaptive["controller"] == VALUES
    assert parameters.with_parameters({"plant": {}}, None) == {"plant": {}}


def test_run_and_export_ssp_take_the_parameter_file(tmp_path, fmu_dir):
    """The CLI: --parameters reaches the plant of the run, the .ssv of the SSP archive, and the
    controller's nominal values with --controller-nominal; a bad file is one line, exit 2."""
    require_fmu(fmu_dir, "AgcPlant")
    path = parameters.write_ssv(tmp_path / "my.ssv", {"F_c": 3100.0, "beta_e": 7.5e8})
    cli = [sys.executable, "-m", "orchestrator.cli"]
    out = tmp_path / "loop.ssp"
    done = subprocess.run(cli + ["export-ssp", "--controller", "adaptive", "--fmus", str(fmu_dir),
                                 "--parameters", str(path), "--controller-nominal",
                                 "--output", str(out)], capture_output=True, text=True,
                          cwd=ROOT, timeout=300)
    assert done.returncode == 0, done.stderr
    with zipfile.ZipFile(out) as z:
        plant = z.read("resources/plant.ssv").decode()
        controller = z.read("resources/controller.ssv").decode()
    assert 'name="F_c"' in plant and 'value="3100.0"' in plant
    assert 'value="750000000.0"' in controller
    done = subprocess.run(cli + ["run", "--scenario", "step-up", "--controller", "pid",
                                 "--fmus", str(fmu_dir), "--stop-time", "0.2", "--parameters",
                                 str(path), "--set", "plant.F_c=2800", "--output",
                                 str(tmp_path / "r.csv")],
                          capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert done.returncode == 0, done.stderr
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"parameters": {"F_cc": 1}}))
    done = subprocess.run(cli + ["run", "--scenario", "step-up", "--controller", "pid",
                                 "--fmus", str(fmu_dir), "--parameters", str(bad)],
                          capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert done.returncode == 2 and "Traceback" not in done.stderr
    assert "F_cc is not a parameter of the plant" in done.stderr
