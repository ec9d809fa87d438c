"""``orchestrator/build/fmi3.py``: the FMI 3.0 build of every FMU of the registry."""
from __future__ import annotations

import math
import textwrap

import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu
from pythonfmu3.builder import get_class_name

from conftest import ROOT
from orchestrator import build, cli
from orchestrator.build import fmi3 as build_fmi3
from orchestrator.master.fmi import Fmu


@pytest.mark.parametrize("name", tuple(build.FMUS))
def test_generated_script_is_found_by_pythonfmu3(tmp_path, name):
    script = tmp_path / "script.py"
    script.write_text(build_fmi3.fmi3_script(name))
    assert get_class_name(script) == name  # the binary's text match on the class line
    assert f"class {name}({name}Model, Fmi3Slave):" in script.read_text()
    compile(script.read_text(), str(script), "exec")


def test_module_name_of_a_script():
    assert build_fmi3.module_name("fmu_plant/agc_plant_fmu.py") == "fmu_plant.agc_plant_fmu"


EXTRA = textwrap.dedent('''
    """An FMU written on the FMI 2 base only, as the other branches do."""
    from fmu_common.slave import GuardedSlave as Fmi2Slave
    from fmu_common.variables import Var


    class ExtraGain(Fmi2Slave):
        """y = k u."""

        description = "A gain, registered later"
        PARAMETERS = (Var("k", "1", 2.0, "Gain", "positive"),)
        INPUTS = (Var("u", "1", 0.0, "Input"),)
        OUTPUTS = (Var("y", "1", 0.0, "Output"),)
        INPUT_LIMITS = {"u": 1e3}

        def step(self, current_time, step_size):
            self.y = self.k * self.u
''')


def test_an_fmu_added_to_the_registry_gets_fmi3_for_free(tmp_path, monkeypatch):
    root = tmp_path / "project"
    package = root / "fmu_extra_gain"
    package.mkdir(parents=True)
    (package / "__init__.py").write_text("")
    (package / "extra_gain_fmu.py").write_text(EXTRA)
    (root / "fmu_common").symlink_to(ROOT / "fmu_common")
    monkeypatch.setattr(build_fmi3, "ROOT", root)
    monkeypatch.setitem(build.FMUS, "ExtraGain", ("fmu_extra_gain/extra_gain_fmu.py",
                                                 ("fmu_common", "fmu_extra_gain")))
    monkeypatch.syspath_prepend(str(root))
    path = build_fmi3.build_fmu3("ExtraGain", tmp_path / "out")
    assert path == tmp_path / "out" / "fmi3" / "ExtraGain.fmu"
    assert validate_fmu(str(path)) == []
    assert read_model_description(str(path)).description == "A gain, registered later"
    fmu = Fmu(path, "extra")
    try:
        fmu.set("u", 1.5)
        fmu.setup(0.0, 1.0)
        fmu.exit_initialization()
        set_real, do_step, _ = fmu.fast_calls()
        assert do_step(fmu.component, 0.0, 0.1, 1) == 0 and fmu.get("y") == 3.0
        fmu.set("u", math.nan)
        assert do_step(fmu.component, 0.1, 0.1, 1) == 2  # Discard
        assert fmu.get("u") == 1.5
    finally:
        fmu.close()


def test_cli_builds_both_versions(tmp_path, capsys):
    assert cli.main(["build", "--fmi", "both", "--out", str(tmp_path)]) == 0
    for name in build.FMUS:
        assert read_model_description(str(tmp_path / f"{name}.fmu")).fmiVersion == "2.0"
        assert read_model_description(str(tmp_path / "fmi3" / f"{name}.fmu")).fmiVersion == "3.0"
    assert f"built {2 * len(build.FMUS)} FMUs" in capsys.readouterr().err


def test_unknown_fmi_version_is_refused(tmp_path):
    with pytest.raises(ValueError, match="FMI version '4'"):
        build.build_all(tmp_path, fmi="4")
