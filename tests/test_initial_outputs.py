"""Outputs read in initialization mode (fmu_common.core) and fmu_common.delay_slave, on the stand's slave classes in process:
outputs computed when read in initialization mode, the delay buffer carried in the state."""
import json

import pytest

from fmu_harness import started_in_process
from fmu_plant.roll_stand_fmu import RollStand
from fmu_plant import stand


def var(slave, name):
    return slave._by_name[name][1].value_reference


def test_outputs_read_in_initialization_mode_follow_the_inputs():
    slave = RollStand(instance_name="test")
    slave.setup_experiment(0.0)
    slave.enter_initialization_mode()
    assert slave.get_real([var(slave, "F")]) == [0.0]  # x = 0: the gap is open
    x = stand.setup_point(124e-6, stand.DEFAULTS)[0]
    slave.set_real([var(slave, "x")], [x])
    F = slave.get_real([var(slave, "F")])[0]
    assert F == pytest.approx(stand.setup_point(124e-6, stand.DEFAULTS)[1], rel=1e-9)
    slave.exit_initialization_mode()
    assert slave.get_real([var(slave, "F")])[0] == F


def test_bad_parameters_leave_the_initial_outputs_alone_and_nan_after_the_exit():
    """In initialization mode (a host may still be setting parameters) the outputs stay as they
    are; once ExitInitializationMode has refused the parameters they are NaN, not the zeros of
    a stand that never rolled."""
    slave = RollStand(instance_name="test")
    slave.setup_experiment(0.0)
    slave.set_real([var(slave, "M")], [-1.0])
    slave.enter_initialization_mode()
    assert slave.get_real([var(slave, "F")]) == [0.0]
    slave.exit_initialization_mode()
    assert all(v != v for v in slave.get_real([var(slave, "F"), var(slave, "h")]))


def test_the_delay_buffer_is_in_the_state_and_copied():
    slave = started_in_process(RollStand, gauge_distance=0.01, x=1.0e-3)
    for k in range(50):
        slave.do_step(k * 1e-3, 1e-3)
    state = slave._get_fmu_state()
    assert json.loads(json.dumps(state))["_delay_buffer"] == state["_delay_buffer"]
    kept = json.dumps(state["_delay_buffer"])
    slave.do_step(0.05, 1e-3)
    assert json.dumps(state["_delay_buffer"]) == kept  # running on did not change the copy


def test_every_fmu_reads_its_initial_outputs_in_initialization_mode():
    """The core's rule, on the plant (not a stand FMU): x read in initialization mode is its
    start value, before fmi2ExitInitializationMode (libcosim and ecos pass what they read there)."""
    from fmu_plant.agc_plant_fmu import AgcPlant

    slave = AgcPlant(instance_name="test")
    slave.setup_experiment(0.0)
    slave.set_real([var(slave, "x_start")], [2.5e-4])
    slave.enter_initialization_mode()
    assert slave.get_real([var(slave, "x")]) == [2.5e-4]
    slave.set_real([var(slave, "x_start")], [3e-4])     # still settable: the read follows it
    assert slave.get_real([var(slave, "x")]) == [3e-4]
