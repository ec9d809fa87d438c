"""The shared FMI layer (fmu_common.slave), driven in-process without the binary."""
import math
import xml.etree.ElementTree as ET

import pytest

from fmu_harness import started_in_process

from fmu_common.variables import Var
from fmu_plant.agc_plant_fmu import AgcPlant


class Exploding(AgcPlant):
    def step(self, current_time, step_size):
        raise ZeroDivisionError("boom")


class HalfDone(AgcPlant):
    def step(self, current_time, step_size):
        self.x = 1.0
        raise RuntimeError("failed half way")


class Diverging(AgcPlant):
    def step(self, current_time, step_size):
        super().step(current_time, step_size)
        self.xdot = math.nan


class Refusing(AgcPlant):
    def step(self, current_time, step_size):
        self.x = 2.0                   # changed, then refused: must not survive
        return "needs more work than one call may take"


def started(cls=AgcPlant, **params):
    return started_in_process(cls, **params)


def errors(slave):
    return [m.msg for m in slave.log_queue if m.status >= 3]


def vr(slave, name):
    return slave._by_name[name][1].value_reference


def test_do_step_before_initialisation_is_refused():
    slave = AgcPlant(instance_name="test")
    assert slave.do_step(0.0, 1e-3) is False
    assert "not allowed in mode 'instantiated'" in errors(slave)[-1]


def test_do_step_after_terminate_is_refused():
    slave = started()
    assert slave.do_step(0.0, 1e-3) is True
    slave.terminate()
    assert slave.do_step(1e-3, 1e-3) is False
    assert "mode 'terminated'" in errors(slave)[-1]


def test_exit_initialisation_without_enter_is_refused():
    slave = AgcPlant(instance_name="test")
    slave.exit_initialization_mode()
    assert slave._mode == "instantiated" and "fmi2ExitInitializationMode" in errors(slave)[-1]


def test_an_exception_in_the_model_never_escapes():
    slave = started(Exploding)
    assert slave.do_step(0.0, 1e-3) is False
    assert "ZeroDivisionError" in errors(slave)[-1]


def test_a_step_that_fails_half_way_is_rolled_back():
    slave = started(HalfDone)
    assert slave.do_step(0.0, 1e-3) is False
    assert slave.x == 0.0 and "failed half way" in errors(slave)[-1]


def test_a_non_finite_result_is_rolled_back():
    slave = started(Diverging)
    slave.set_real([vr(slave, "v")], [2.0])
    before = slave._snapshot()
    assert slave.do_step(0.0, 1e-3) is False
    assert slave._snapshot() == before and "xdot = nan" in errors(slave)[-1]
    assert slave._time == 0.0


def test_a_step_the_model_refuses_keeps_the_state_and_logs_why():
    slave = started(Refusing)
    before = slave._snapshot()
    assert slave.do_step(0.0, 1e-3) is False
    assert slave._snapshot() == before and slave._time == 0.0
    assert errors(slave)[-1] == ("doStep at t = 0.0 refused: needs more work than one call may "
                                 "take; state kept")


class DivergingAt(AgcPlant):
    """Diverges at the step from ``diverge_at`` only (to test the rollback after good steps)."""

    diverge_at = -1.0

    def step(self, current_time, step_size):
        super().step(current_time, step_size)
        if abs(current_time - self.diverge_at) < 1e-9:
            self.xdot = math.nan


def test_a_refused_step_right_after_a_restore_rolls_back_to_the_restored_state():
    # doStep reuses the values its finiteness check read as the next step's snapshot; a
    # SetFMUstate in between must drop it, or the rollback would bring back t = 2 ms
    slave = started(DivergingAt)
    slave.set_real([vr(slave, "v")], [2.0])
    assert slave.do_step(0.0, 1e-3)
    state, at_1ms = slave._get_fmu_state(), slave._snapshot()
    assert slave.do_step(1e-3, 1e-3)
    assert slave._snapshot() != at_1ms
    slave._set_fmu_state(state)                  # back to t = 1 ms
    slave.diverge_at = 1e-3                      # and the step from there fails
    assert slave.do_step(1e-3, 1e-3) is False and "xdot = nan" in errors(slave)[-1]
    assert slave._snapshot() == at_1ms and slave._time == 1e-3


def test_the_snapshot_of_the_last_step_serves_the_next_rollback():
    slave = started(DivergingAt)
    slave.set_real([vr(slave, "v")], [2.0])
    assert slave.do_step(0.0, 1e-3) and slave.do_step(1e-3, 1e-3)
    at_2ms = slave._snapshot()
    slave.diverge_at = 2e-3
    assert slave.do_step(2e-3, 1e-3) is False
    assert slave._snapshot() == at_2ms and slave._time == 2e-3
    slave.diverge_at = -1.0                      # the same step again, now good
    assert slave.do_step(2e-3, 1e-3) and slave._time == 3e-3


def test_communication_point_tolerance_accepts_host_rounding_only():
    slave = started()
    assert slave.do_step(0.0, 1e-3)
    assert slave.do_step(1e-3 + 1e-10, 1e-3)         # libcosim rounds to nanoseconds
    assert not slave.do_step(5e-3, 1e-3)
    assert "currentCommunicationPoint" in errors(slave)[-1]


@pytest.mark.parametrize("name", ["x", "F_f"])
def test_set_real_on_an_output_is_refused(name):
    slave = started()
    slave.set_real([vr(slave, name)], [1.0])
    assert getattr(slave, name) == 0.0 and f"output '{name}'" in errors(slave)[-1]


def test_set_real_on_a_parameter_after_initialisation_is_refused():
    slave = started()
    slave.set_real([vr(slave, "m_c")], [10.0])
    assert slave.m_c == 2000.0 and "fixed parameter 'm_c'" in errors(slave)[-1]


def test_impossible_parameter_blocks_every_step():
    slave = started(m_c=-1.0)
    assert not slave.do_step(0.0, 1e-3) and not slave.do_step(0.0, 1e-3)
    assert "m_c = -1.0 must be > 0" in errors(slave)[-1]


def test_fmu_state_carries_time_and_mode():
    slave = started()
    slave.set_real([vr(slave, "v")], [1.0])
    slave.do_step(0.0, 1e-3)
    state = slave._get_fmu_state()
    assert state["_time"] == 1e-3 and state["_mode"] == "step"
    slave.do_step(1e-3, 1e-3)
    slave._set_fmu_state(state)
    assert slave._time == 1e-3 and slave.x == state["x"]


def test_model_description_has_units_bounds_and_structure():
    root = AgcPlant(instance_name="test").to_xml()
    units = {u.get("name") for u in root.find("UnitDefinitions")}
    reals = [(sv, sv.find("Real")) for sv in root.find("ModelVariables")]
    assert all(real.get("unit") in units for _, real in reals)
    assert all(sv.get("description") for sv, _ in reals)
    by_name = {sv.get("name"): real for sv, real in reals}
    assert by_name["m_c"].get("min") == "0" and by_name["b_l"].get("max") == "0"
    assert by_name["v"].get("min") == "-1000" and by_name["x"].get("min") is None
    outputs = root.find("ModelStructure/Outputs")
    initial = root.find("ModelStructure/InitialUnknowns")
    assert [u.get("dependencies") for u in outputs] == [""] * 10   # with x_m, xdot_m, p_L_m
    assert [u.get("index") for u in initial] == [u.get("index") for u in outputs]
    children = [c.tag for c in root]
    assert children.index("UnitDefinitions") == children.index("CoSimulation") + 1
    ET.tostring(root)  # serialisable


def test_name_clash_with_a_base_attribute_is_rejected():
    class Clash(AgcPlant):
        OUTPUTS = AgcPlant.OUTPUTS + (Var("vars", "1", 0.0, "clashes"),)

    with pytest.raises(ValueError, match="clashes"):
        Clash(instance_name="test")


def test_name_clash_with_a_class_attribute_is_rejected():
    # variables are read from the instance dict: a property or method of that name would hide
    class Clash(AgcPlant):
        OUTPUTS = AgcPlant.OUTPUTS + (Var("validate", "1", 0.0, "a method's name"),)

    with pytest.raises(ValueError, match="clashes"):
        Clash(instance_name="test")


def test_a_startup_problem_is_told_at_the_first_call_not_in_init(monkeypatch):
    # the binary can crash freeing an instance with a message still queued from __init__
    import fmu_common.slave as slave_module
    monkeypatch.setattr(slave_module, "pin_interpreter_state", lambda resources: "no symbol")
    slave = AgcPlant(instance_name="test")
    assert slave.log_queue == []
    slave.setup_experiment(0.0)
    assert [m.msg for m in slave.log_queue if m.status == 1] == [
        "pythonfmu exit-crash workaround not applied (no symbol): this process may crash at exit"]
    told = len(slave.log_queue)  # the warning, and which model core (fmu_common.model_core)
    slave.enter_initialization_mode()
    assert len(slave.log_queue) == told


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf, 1e300, -1001.0])
def test_the_set_real_fast_path_refuses_what_the_checks_refuse(value):
    slave = started()
    slave.set_real([vr(slave, "v")], [0.5])
    slave.set_real([vr(slave, "v")], [value])
    assert slave.v == 0.5 and "input v" in errors(slave)[-1]
    assert slave.do_step(0.0, 1e-3) is False


def test_get_real_of_an_unknown_reference_is_an_error_not_an_exception():
    slave = started()
    assert slave.get_real([vr(slave, "x"), 10_000])[1] != slave.get_real([vr(slave, "x")])[0]
    assert "fmi2GetReal" in errors(slave)[-1]
