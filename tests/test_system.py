"""orchestrator.master.system: the master loop's coupling, timing and errors, on any FMI 2.0 CS FMUs.

The controller here is TestPController (plain pythonfmu, tests/fixtures): v = -Kp*(x - x_ref)
saturated, x_d = x_ref, e = x - x_ref of the sample the step started from.
"""
import math

import numpy as np
import pytest

from conftest import require_fmu
from orchestrator.master import stepping
from orchestrator.master.fmi import CosimError
from orchestrator.master.system import AGC_WIRING, System, agc_system, check_grid

KP, X_REF, B_R, M_R = 1.0e4, 5e-4, 0.25, 1.0


@pytest.fixture(autouse=True, params=["compiled", "python"])
def master_loop(request, monkeypatch):
    """Every test here on each of the master's loops (orchestrator/master/stepping.py)."""
    if request.param == "compiled" and stepping._stepper is None:
        pytest.skip(f"compiled loop not built: {stepping._WHY_NOT}")
    monkeypatch.setenv(stepping.CHOICE_VARIABLE, request.param)
    return request.param


@pytest.fixture
def loop(fmu_dir, p_controller_fmu):
    return agc_system(require_fmu(fmu_dir, "AgcPlant"), p_controller_fmu,
                      controller_start={"Kp": KP})


def run(system, stop=0.05, **kw):
    kw.setdefault("inputs", {"controller.x_ref": 0.0})
    kw.setdefault("events", [(0.0, "controller.x_ref", X_REF)])
    return system.run(stop, 1e-3, **kw)


def test_recording_layout(loop, master_loop):
    r = run(loop)
    assert r.meta["master_loop"] == master_loop
    assert r.names[0] == "time" and r.data.shape == (51, len(r.names))
    assert r.names[1:4] == ["controller.v", "controller.x_d", "controller.e"]
    assert {"plant.x", "plant.xdot", "plant.p_L", "plant.F_f", "plant.z", "plant.u",
            "plant.q_L"} <= set(r.names)
    np.testing.assert_allclose(r.time, np.arange(51) * 1e-3, rtol=0, atol=1e-15)
    assert r.meta["coupling"] == "gauss-seidel"


def test_gauss_seidel_plant_uses_the_command_of_the_same_step(loop):
    r = run(loop)
    # the step at t=0 applies before the first doStep: the controller sees x_ref(0+)
    assert r["controller.v"][1] == pytest.approx(KP * X_REF)
    # ... and the plant integrates that v over the same step: u = m_r*(v - b_r) at once
    assert r["plant.u"][1] == pytest.approx(M_R * (KP * X_REF - B_R))
    assert r["plant.x"][1] > 0.0
    # the controller's inputs at t_k are the plant's outputs at t_k: e[k+1] = x[k] - x_ref
    np.testing.assert_allclose(r["controller.e"][1:], r["plant.x"][:-1] - X_REF, rtol=1e-12)


def test_jacobi_plant_uses_the_previous_command(loop):
    r = run(loop, coupling="jacobi")
    assert r["controller.v"][1] == pytest.approx(KP * X_REF)
    assert r["plant.u"][1] == 0.0 and r["plant.x"][1] == 0.0   # v(row 0) = 0: inside the dead band
    assert r["plant.u"][2] == pytest.approx(M_R * (KP * X_REF - B_R))


def test_initial_state_and_initialisation_order(loop):
    loop.set_start("plant.x_start", 1e-4)
    r = run(loop, inputs={"controller.x_ref": 3e-4}, events=[])
    assert r.time[0] == 0.0 and r["plant.x"][0] == 1e-4
    assert r["controller.x_d"][0] == 3e-4        # input start values apply before initialisation
    assert r["controller.e"][0] == pytest.approx(1e-4 - 3e-4)  # controller saw the plant's x(0)
    # the plant stepped first: the controller is still initialised from the plant's x(0)
    r = run(loop, inputs={"controller.x_ref": 3e-4}, events=[], order=["plant", "controller"])
    assert r["controller.e"][0] == pytest.approx(1e-4 - 3e-4)


def test_event_applies_before_the_step_that_starts_at_its_time(loop):
    r = run(loop, events=[(0.02, "controller.x_ref", X_REF)])
    k = 20  # t_k = 0.02
    assert r["controller.x_d"][k] == 0.0 and r["controller.x_d"][k + 1] == X_REF
    assert r["controller.v"][k] == 0.0 and r["controller.v"][k + 1] > 0.0


def test_input_function_drives_an_input(loop):
    r = run(loop, input_functions={"plant.F_load": lambda t: 2e5 if t >= 0.01 else 0.0})
    assert r["plant.xdot"][11] < r["plant.xdot"][10]   # the load pushes the piston back


def test_p_control_settles_near_the_set_point(loop):
    r = run(loop, stop=1.0)
    error = X_REF - r["plant.x"][-1]
    # the dead band and static friction leave a small offset below the set-point
    assert 0.0 < error < 0.1 * X_REF
    assert abs(r["plant.xdot"][-1]) < 1e-6


def test_a_plant_alone_open_loop(fmu_dir):
    system = System()
    system.add_component("plant", require_fmu(fmu_dir, "AgcPlant"), {"v": 2.0})
    r = system.run(0.02, 1e-3)
    u = M_R * (2.0 - B_R)
    assert r["plant.u"][-1] == pytest.approx(u)
    assert r["plant.q_L"][-1] == pytest.approx(1.9e-5 * 5.0 * u)   # q_L = D_p*K_m*u


@pytest.mark.parametrize("stop, step, message", [
    (3.0, 7e-4, "does not divide"), (3.0, 0.0, "must be > 0"), (3.0, -1e-3, "must be > 0"),
    (3.0, math.nan, "not finite"), (0.0, 1e-3, "must be after")])
def test_bad_grid(stop, step, message):
    with pytest.raises(CosimError, match=message):
        check_grid(stop, step)


def test_grid_tolerates_rounding():
    assert check_grid(0.3, 0.1) == 3
    assert check_grid(5.0, 1e-3) == 5000


def test_unknown_variable_in_a_connection(fmu_dir, p_controller_fmu):
    system = System()
    system.add_component("controller", p_controller_fmu)
    system.add_component("plant", require_fmu(fmu_dir, "AgcPlant"))
    system.connect("plant.xdott", "controller.xdot")
    with pytest.raises(CosimError, match=r"plant has no variable 'xdott' \(did you mean xdot"):
        system.run(0.01, 1e-3)


def test_connection_errors(loop):
    with pytest.raises(CosimError, match="already connected"):
        loop.connect("plant.x", "plant.v")
    with pytest.raises(CosimError, match="no component 'plnt'.*did you mean plant"):
        loop.connect("plnt.x", "controller.x_ref")
    with pytest.raises(CosimError, match="INSTANCE.VARIABLE"):
        loop.connect("plant", "controller.x_ref")
    loop.connect("plant.F_f", "controller.x_ref")
    loop.connections[-1] = ("plant.F_f", "plant.x")   # an output as a target
    with pytest.raises(CosimError, match="plant.x is a output Real, not a Real input"):
        loop.run(0.01, 1e-3)


def test_scenario_cannot_drive_a_connected_input(loop):
    with pytest.raises(CosimError, match="is connected"):
        run(loop, events=[(0.0, "plant.v", 1.0)])


def test_unknown_start_value(loop):
    loop.set_start("controller.Kpp", 1.0)
    with pytest.raises(CosimError, match="did you mean Kp"):
        run(loop)


def test_failed_do_step_names_component_time_and_log(loop):
    loop.set_start("controller.Kp", -1.0)   # the test controller refuses to step
    with pytest.raises(CosimError) as info:
        run(loop)
    message = str(info.value)
    assert message.startswith("controller: fmi2DoStep at t = 0 s returned Discard")
    assert "negative gain Kp = -1.0" in message


def test_missing_fmu(tmp_path):
    system = System()
    system.add_component("plant", tmp_path / "AgcPlant.fmu")
    with pytest.raises(CosimError, match="not found"):
        system.run(1.0, 1e-3)


def test_bad_order_and_coupling(loop):
    with pytest.raises(CosimError, match="must name each component once"):
        run(loop, order=["plant"])
    with pytest.raises(CosimError, match="coupling 'newton'"):
        run(loop, coupling="newton")


def test_wiring_is_the_contract():
    assert set(AGC_WIRING) == {("plant.x_m", "controller.x"), ("plant.xdot_m", "controller.xdot"),
                               ("plant.p_L_m", "controller.p_L"), ("controller.v", "plant.v")}


def test_record_a_subset(loop):
    full = run(loop)
    part = run(loop, record=["controller.x_d"])
    # the requested output and every connected one, nothing else
    assert part.names == ["time", "controller.v", "controller.x_d", "plant.x_m", "plant.xdot_m",
                          "plant.p_L_m"]
    np.testing.assert_array_equal(part["plant.x_m"], full["plant.x"])   # ideal sensors
    with pytest.raises(CosimError, match="did you mean x_d"):
        run(loop, record=["controller.xd"])


def test_run_on_lent_instances_reset_between_runs(fmu_dir, p_controller_fmu):
    from orchestrator.master.fmi import Fmu

    system = agc_system(require_fmu(fmu_dir, "AgcPlant"), p_controller_fmu,
                        controller_start={"Kp": KP})
    fmus = {"plant": Fmu(system.components["plant"].path, "plant"),
            "controller": Fmu(p_controller_fmu, "controller")}
    try:
        first = run(system, instances=fmus)
        for fmu in fmus.values():
            fmu.reset()
        second = run(system, instances=fmus)
        np.testing.assert_array_equal(first.data, second.data)   # reset: the same run again
        assert fmus["plant"].component is not None               # the caller's, not freed
    finally:
        for fmu in fmus.values():
            fmu.close()
    with pytest.raises(CosimError, match="not components"):
        run(system, instances={"pump": None})


def test_a_start_value_the_fmu_refuses_stops_the_run(fmu_dir, p_controller_fmu):
    """Regression: ``--set plant.x=1`` (an output) was only logged by the FMU
    (fmi2SetReal cannot fail in pythonfmu) and the run went on."""
    system = agc_system(require_fmu(fmu_dir, "AgcPlant"), p_controller_fmu,
                        plant_start={"x": 1.0})
    with pytest.raises(CosimError, match="plant: the FMU refused its start values or "
                                         "initialisation: fmi2SetReal on output 'x' refused"):
        system.run(0.01, 1e-3, progress=False)


def test_a_run_of_absurd_length_is_refused():
    """Found by hypothesis (tests/test_scenario.py): a stop time of 1.8e305 s overflowed."""
    with pytest.raises(CosimError, match="more than the 1e\\+09 a run may take"):
        check_grid(1.8e305, 1e-3)
    assert check_grid(1e6, 1e-3) == 10**9
