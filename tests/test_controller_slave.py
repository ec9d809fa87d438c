"""The slave shared by the controller FMUs (fmu_controller.controller_slave), in-process."""
import types

import pytest

from fmu_harness import started_in_process

from fmu_controller import adaptive, common, pid
from fmu_controller.adaptive_backstepping_fmu import AdaptiveBacksteppingController
from fmu_controller.controller_slave import ControllerSlave
from fmu_controller.pid_fmu import PidController


def started(cls, **params):
    return started_in_process(cls, **params)


def test_variables_come_from_the_law_and_the_contract():
    slave = AdaptiveBacksteppingController(instance_name="test")
    registered = {var.name: var.causality.name for var in slave.vars.values()}
    for specs, causality in ((adaptive.PARAMETERS, "parameter"),
                             (common.INPUTS + adaptive.EXTRA_INPUTS, "input"),
                             (common.OUTPUTS + adaptive.OUTPUTS, "output"),
                             (adaptive.STATES, "local")):
        for spec in specs:
            assert registered.pop(spec.name) == causality, spec.name
    assert registered == {}


def test_a_controller_without_a_law_is_refused():
    class Lawless(ControllerSlave):
        pass

    with pytest.raises(TypeError, match="LAW"):
        Lawless(instance_name="test")


def test_validate_adds_the_laws_own_checks_to_the_domains():
    assert started(PidController).validate() == []
    assert any(m.startswith("Kp = ") for m in started(PidController, Kp=-1.0).validate())
    law_errors = adaptive.validate({**started(AdaptiveBacksteppingController).params,
                                    "sample_delay": 2.0})
    slave = started(AdaptiveBacksteppingController, sample_delay=2.0)
    assert law_errors and slave.validate() == law_errors
    assert slave.do_step(0.0, 1e-3) is False


def test_a_step_is_the_law_update_on_the_slave_itself():
    slave = started(PidController)
    state = types.SimpleNamespace()
    pid.reset(state, slave.params, 0.0, 0.0, 0.0, 0.0)
    inputs = {"x_ref": 5e-4, "x": 1e-5, "xdot": 2e-4, "p_L": 3e4}
    for name, value in inputs.items():
        slave.set_real([slave._by_name[name][1].value_reference], [value])
    for k in range(20):
        assert slave.do_step(k * 1e-3, 1e-3)
        pid.update(state, slave.params, *inputs.values(), 1e-3)
        assert (slave.v, slave.x_d, slave.e, slave.v_i) == (state.v, state.x_d, state.e, state.v_i)
    assert slave.v != 0.0
