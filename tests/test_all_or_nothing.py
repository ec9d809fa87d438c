"""Steps that check their own results (``SlaveCore.step``): the plant and the adaptive law's
default path write nothing of a step with a result that is not finite, so the slave core skips
its snapshot and check for them. Here, on the source modules in this process: the same
trajectory as the core's own check gives, and a refused step that leaves every variable as it
was, whichever part of the step (physics, sensors, law, dead-band learning) went wrong."""
import math
from types import SimpleNamespace

import pytest
from fmu_harness import closed_loop, started_with_references

from fmu_common.variables import defaults
from fmu_controller import adaptive, reference_model
from fmu_controller.adaptive_backstepping_fmu import AdaptiveBacksteppingController
from fmu_plant import physics, sensors
from fmu_plant.agc_plant_fmu import AgcPlant

DT = 1e-3
REALISTIC = sensors.SENSOR_SETS["realistic"]


def started(cls, **values):
    return started_with_references(cls, **values)


def loop(checked: bool, steps: int = 400):
    """The plant with realistic sensors and the adaptive controller, stepped in this process;
    ``checked=False`` turns the models' own check off, so that the core checks instead."""
    plant, pvr = started(AgcPlant, **REALISTIC)
    ctrl, cvr = started(AdaptiveBacksteppingController)
    assert plant._checks_own_results and ctrl._checks_own_results
    plant._checks_own_results = ctrl._checks_own_results = checked
    ctrl.set_real([cvr["x_ref"]], [5e-4])
    rows = []
    closed_loop(plant, pvr, ctrl, cvr, steps, DT,
                each=lambda: rows.append((plant._snapshot(), ctrl._snapshot())))
    return rows


def test_the_models_own_check_gives_the_trajectory_of_the_cores_check():
    assert loop(checked=True) == loop(checked=False)


def test_the_full_state_law_is_left_to_the_cores_check():
    ctrl, _ = started(AdaptiveBacksteppingController, state_feedback=1.0)
    assert not ctrl._checks_own_results


def errors(slave):
    return [m.msg for m in slave.log_queue if m.status >= 3]


def stepped(slave, steps):
    for k in range(steps):
        assert slave.do_step(slave.time, DT) is True


@pytest.mark.parametrize("noise", [math.inf, math.nan])
def test_a_sensor_reading_that_is_not_finite_refuses_the_plant_step_with_nothing_written(
        monkeypatch, noise):
    plant, vr = started(AgcPlant, **dict(REALISTIC, x_quantum=0.0))  # noise, no quantiser
    plant.set_real([vr["v"]], [2.0])
    stepped(plant, 20)
    before, t = plant._snapshot(), plant.time
    monkeypatch.setattr(sensors, "normal_pair", lambda seed, count: (noise, 0.0))
    assert plant.do_step(t, DT) is False
    assert plant._snapshot() == before and plant.time == t   # the physics' state too
    assert any(f"produced x_m = {noise!r}" in m for m in errors(plant)), errors(plant)
    monkeypatch.undo()
    assert plant.do_step(t, DT) is True and plant.x != before["x"]


@pytest.mark.parametrize("noise", [math.inf, math.nan])
def test_a_sensor_exception_leaves_the_plant_as_it_was(monkeypatch, noise):
    # with a quantiser, floor() of a non-finite reading raises (OverflowError, ValueError)
    plant, vr = started(AgcPlant, **REALISTIC)
    plant.set_real([vr["v"]], [2.0])
    stepped(plant, 20)
    before, t = plant._snapshot(), plant.time
    monkeypatch.setattr(sensors, "normal_pair", lambda seed, count: (noise, 0.0))
    assert plant.do_step(t, DT) is False
    assert plant._snapshot() == before and plant.time == t
    assert any("failed" in m for m in errors(plant)), errors(plant)


def test_a_physics_result_that_is_not_finite_is_named_and_nothing_written(monkeypatch):
    plant, vr = started(AgcPlant)
    plant.set_real([vr["v"]], [2.0])
    stepped(plant, 20)
    before, t = plant._snapshot(), plant.time
    monkeypatch.setattr(physics, "_friction", lambda P, xdot, z: math.nan)
    assert plant.do_step(t, DT) is False
    assert plant._snapshot() == before
    assert any("produced F_f = nan" in m for m in errors(plant)), errors(plant)


def test_a_law_result_that_is_not_finite_refuses_the_sample_and_keeps_the_last_good_v(
        monkeypatch):
    ctrl, vr = started(AdaptiveBacksteppingController)
    ctrl.set_real([vr["x_ref"]], [5e-4])
    stepped(ctrl, 30)
    before, t = ctrl._snapshot(), ctrl.time
    assert before["v"] != 0.0
    monkeypatch.setattr(reference_model, "_row", lambda *args: math.nan)
    assert ctrl.do_step(t, DT) is False
    assert ctrl._snapshot() == before and ctrl.get_real([vr["v"]]) == [before["v"]]
    assert any("produced v = nan" in m for m in errors(ctrl)), errors(ctrl)


@pytest.mark.parametrize("kind", ["namespace", "record"])
def test_a_refused_sample_takes_back_the_dead_band_update_of_its_window(monkeypatch, kind):
    s, p, x = learning_container(kind)
    before = dict(vars(s))
    moved = []

    def spy(container, *args):
        estimates = lambda: tuple(getattr(container, f"theta{i}_hat") for i in range(1, 5))  # noqa: E731
        start = estimates()
        original(container, *args)
        moved.append(estimates() != start)

    original = reference_model.learn_dead_zone
    monkeypatch.setattr(reference_model, "learn_dead_zone", spy)
    monkeypatch.setattr(reference_model, "_row", lambda *args: math.nan)
    assert adaptive.update(s, p, 5e-4, x, 0.0, 3e5, DT) == "produced v = nan"
    assert any(moved), "the refused sample did not move the estimates: the test proves nothing"
    assert vars(s) == before


def test_a_subclass_with_its_own_step_is_checked_by_the_core():
    class OwnStep(AgcPlant):
        def step(self, current_time, step_size):
            return super().step(current_time, step_size)

    class OwnLaw(AdaptiveBacksteppingController):
        def step(self, current_time, step_size):
            return super().step(current_time, step_size)

    assert not started(OwnStep)[0]._checks_own_results
    assert not started(OwnLaw)[0]._checks_own_results


def namespace_samples(steps: int = 300):
    """The adaptive law's variables after each sample on a plain namespace (the FMU's slave
    is a record of them, copied whole: tests/test_records.py), learning every 5 samples."""
    p = reference_model.Parameters(dict(defaults(adaptive.PARAMETERS), learn_window=5.0))
    names = {r.name: r.start for r in adaptive.STATES + adaptive.OUTPUTS + adaptive.EXTRA_INPUTS}
    s = SimpleNamespace(**names, v=0.0, x_d=0.0, e=0.0)
    adaptive.reset(s, p, 0.0, 0.0, 0.0, 0.0)
    rows, x = [], 0.0
    for k in range(steps):
        assert adaptive.update(s, p, 5e-4, x, 0.0, 1e5 * math.cos(k / 11.0), DT) is None
        x += 2e-7 * math.sin(k / 7.0)
        rows.append(dict(vars(s)))
    return rows


def test_storing_every_variable_at_every_sample_gives_the_same_trajectory(monkeypatch):
    # on a namespace the law stores its once-a-window variables only when they change: as if
    # it stored all
    stored = namespace_samples()
    compared = []
    monkeypatch.setattr(reference_model, "_same", lambda a, b: compared.append(1) or False)
    assert namespace_samples() == stored and compared


def learning_container(kind="namespace"):
    """A container of the adaptive law 40 samples into a move, every sample a learning window
    whose error updates the estimates (learn_window = 1, no dead zone): a plain namespace, or
    (``kind="record"``) derived from the law's record, as the FMU's slave is (its own path of
    the sample)."""
    p = reference_model.Parameters(dict(defaults(adaptive.PARAMETERS), learn_window=1.0,
                                        learn_dead_zone=0.0))
    names = {r.name: r.start for r in adaptive.STATES + adaptive.OUTPUTS + adaptive.EXTRA_INPUTS}
    names.update(v=0.0, x_d=0.0, e=0.0)
    if kind == "record":
        s = type("Container", (adaptive.RECORD,), {})()
        for name, value in names.items():
            setattr(s, name, value)
    else:
        s = SimpleNamespace(**names)
    adaptive.reset(s, p, 0.0, 0.0, 0.0, 0.0)
    x = 0.0
    for k in range(40):
        assert adaptive.update(s, p, 5e-4, x, 0.0, 1e5, DT) is None
        x += 2e-6
    return s, p, x


@pytest.mark.parametrize("kind", ["namespace", "record"])
def test_an_exception_after_the_dead_band_update_takes_it_back(monkeypatch, kind):
    s, p, x = learning_container(kind)
    before = dict(vars(s))
    original, moved = reference_model.learn_dead_zone, []

    def spy(container, *args):
        start = container.theta1_hat, container.theta3_hat
        original(container, *args)
        moved.append((container.theta1_hat, container.theta3_hat) != start)

    def boom(*args):
        raise ZeroDivisionError("in the prefilter")

    monkeypatch.setattr(reference_model, "learn_dead_zone", spy)
    monkeypatch.setattr(reference_model, "_row", boom)
    with pytest.raises(ZeroDivisionError):
        adaptive.update(s, p, 5e-4, x, 0.0, 3e5, DT)
    assert any(moved), "the sample did not move the estimates: the test proves nothing"
    assert vars(s) == before


def test_a_restored_state_of_other_parameters_decides_who_checks():
    full, _ = started(AdaptiveBacksteppingController, state_feedback=1.0)
    default, _ = started(AdaptiveBacksteppingController)
    assert default._checks_own_results and not full._checks_own_results
    default._set_fmu_state(full._get_fmu_state())
    assert default.state_feedback == 1.0 and not default._checks_own_results
    full._set_fmu_state(started(AdaptiveBacksteppingController)[0]._get_fmu_state())
    assert full._checks_own_results
