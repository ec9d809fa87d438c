"""orchestrator.master.fmi: loading, names, the FMU logger and the raw calls, through fmpy."""
import ctypes
import logging

import pytest

from conftest import require_fmu
from orchestrator.master.fmi import CosimError, Fmu, check_finite, close_matches


@pytest.fixture
def plant(fmu_dir):
    fmu = Fmu(require_fmu(fmu_dir, "AgcPlant"), "plant")
    yield fmu
    fmu.close()


def test_missing_fmu_is_a_cosim_error(tmp_path):
    with pytest.raises(CosimError, match="not found"):
        Fmu(tmp_path / "Nope.fmu", "plant")


def test_not_an_fmu_is_a_cosim_error(tmp_path):
    bad = tmp_path / "Bad.fmu"
    bad.write_text("not a zip")
    with pytest.raises(CosimError, match="cannot read"):
        Fmu(bad, "bad")


def test_unknown_variable_lists_close_matches(plant):
    with pytest.raises(CosimError, match=r"no variable 'F_cc' \(did you mean F_c"):
        plant.set("F_cc", 1.0)


def test_names_by_causality(plant):
    from fmu_plant.agc_plant_fmu import AgcPlant

    # in model order, as the FMU declares them (v, F_load, then the load-stiffness inputs)
    assert plant.names("input") == [spec.name for spec in AgcPlant.INPUTS]
    assert plant.names("input")[:2] == ["v", "F_load"]
    assert plant.names("output")[:3] == ["x", "xdot", "p_L"]


def test_fmu_messages_go_to_the_component_logger(plant, p_controller_fmu, caplog):
    # pythonfmu 0.7.0 reports every FMU's messages through the last instance's callbacks:
    # instantiate a second FMU after the plant, then make the plant log.
    other = Fmu(p_controller_fmu, "controller")
    try:
        with caplog.at_level(logging.DEBUG, logger="fmu"):
            plant.set("v", float("nan"))
        records = [r for r in caplog.records if r.levelno == logging.ERROR]
        assert records and all(r.name == "fmu.plant" for r in records)
        assert "v = nan" in records[0].getMessage()
        assert "v = nan" in plant.log_tail()
        assert not other.recent_log
    finally:
        other.close()


def test_fast_calls_move_values_through_c_arrays(plant):
    plant.set("x_start", 2e-4)
    plant.setup(0.0)
    plant.exit_initialization()
    set_real, do_step, get_real = plant.fast_calls()
    inputs = (ctypes.c_double * 1)(1.0)
    assert set_real(plant.component, plant.value_references(["v"]), 1, ctypes.addressof(inputs)) == 0
    assert do_step(plant.component, 0.0, 1e-3, 1) == 0
    out = (ctypes.c_double * 2)()
    assert get_real(plant.component, plant.value_references(["x", "u"]), 2,
                    ctypes.addressof(out)) == 0
    assert out[0] == plant.get("x") and out[0] > 2e-4      # 1 V beyond the dead band extends it
    assert out[1] == pytest.approx(1.0 * (1.0 - 0.25))     # u = m_r*(v - b_r)


def test_failed_step_names_component_time_and_log(plant):
    plant.setup(0.0)
    plant.exit_initialization()
    plant.set("v", float("inf"))
    status = plant.fast_calls()[1](plant.component, 0.0, 1e-3, 1)
    assert status >= 2
    message = str(plant.step_error(status, 0.0))
    assert message.startswith("plant: fmi2DoStep at t = 0 s returned")
    assert "v = inf refused" in message


def test_close_is_idempotent(plant):
    plant.close()
    plant.close()


def test_helpers():
    assert "did you mean step-up" in close_matches("step-upp", ["step-up", "load-step"])
    assert close_matches("zzz", ["step-up"]) == ""
    assert check_finite("h", "1e-3") == 1e-3
    with pytest.raises(CosimError, match="h = nan is not finite"):
        check_finite("h", float("nan"))
    with pytest.raises(CosimError, match="not a number"):
        check_finite("h", "abc")
