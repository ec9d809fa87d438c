"""Any step a host takes gives sane outputs: drawn step sequences through the built FMUs.

Hosts do not all step on a clean grid. OMSimulator sums ``t + h`` and ends a 3 s run at 1 ms
with a step of 2.2e-13 s; a variable-step master shrinks its steps near an event. Before, the
encoder's difference quotient over such a step was 4.6e5 m/s and the controller refused it with
an error. Now (fmu_common.core.MIN_STEP, fmu_plant.sensors.MIN_INTERVAL, the laws' exact
discretisations and time-weighted windows) every step is OK and gives sane values.

hypothesis draws the steps (property-based; the CI profile of tests/conftest.py): the nominal
1 ms, variable steps of 10 us to 2 ms, short steps of 1 ns to 10 us (shorter than any sensor
samples) and rounding remainders below 1 ns (carried by the core into the next step).
"""
from __future__ import annotations

import math

import pytest
from hypothesis import given, settings, strategies as st

from conftest import require_fmu
from fmu_harness import Harness
from fmu_common.core import MIN_STEP
from fmu_plant import sensors
from orchestrator import build

OK = 0
NOMINAL = 1e-3
STEPS = st.one_of(
    st.just(NOMINAL),
    st.floats(1e-5, 2e-3),                                   # a variable-step host
    st.floats(MIN_STEP, 1e-5),                               # shorter than a sensor samples
    st.floats(1e-16, MIN_STEP, exclude_max=True),            # a rounding remainder
)
REALISTIC = sensors.SENSOR_SETS["realistic"]
#: what "sane" means for the measured velocity: the piston's own speed (a few mm/s, some
#: cm/s ringing after a load step) plus the quotient's noise over at least MIN_INTERVAL,
#: (x_quantum + 2 * 8.6 x_noise) / 1e-5 = 0.1 m/s (8.6 sigma: the largest normal the
#: Box-Muller transform of a 53-bit uniform gives)
XDOT_M_BOUND = 0.2


@pytest.fixture(scope="module")
def harnesses(fmu_dir):
    """One fmpy instance per (FMU, role) for the module, reset for every example."""
    opened = {}

    def get(name, role):
        if (name, role) not in opened:
            opened[name, role] = Harness(require_fmu(fmu_dir, name), instance_name=role)
        return opened[name, role]

    yield get
    for harness in opened.values():
        harness.close()


def start(h, **values):
    h.fmu.reset()
    h.messages.clear()
    return h.start(values)


def every_value(h):
    return dict(zip(h.vr, h.fmu.getReal(list(h.vr.values()))))


def loop_step(plant, controller, dt):
    """One Jacobi step of the loop (every input from the outputs at t); both statuses."""
    x_m, xdot_m, p_L_m = plant.get("x_m", "xdot_m", "p_L_m")
    v = controller.get("v")
    controller.set(x=x_m, xdot=xdot_m, p_L=p_L_m)
    plant.set(v=v)
    return controller.step(dt), plant.step(dt)


def check_sane(plant, controller, realistic, x_range):
    p, c = every_value(plant), every_value(controller)
    bad = {k: v for k, v in {**p, **c}.items() if not math.isfinite(v)}
    assert not bad, bad
    if realistic:
        assert abs(p["xdot_m"]) <= XDOT_M_BOUND, p["xdot_m"]
        assert abs(p["x_m"] - p["x"]) <= 1e-6, (p["x_m"], p["x"])
    else:  # ideal sensors are exact at every point
        assert (p["x_m"], p["xdot_m"], p["p_L_m"]) == (p["x"], p["xdot"], p["p_L"])
    assert abs(c["v"]) <= c["v_max"]
    low, high = x_range   # the prefilter is critically damped: x_d never overshoots
    assert low - 1e-12 <= c["x_d"] <= high + 1e-12, (c["x_d"], x_range)
    if "u_ff" in c:
        assert abs(c["u_ff"]) <= 5.0, c["u_ff"]
        ratio = c["proj_ratio"]
        for estimate, nominal in (("theta1_hat", "m_r"), ("theta3_hat", "m_l")):
            assert c[nominal] / ratio - 1e-12 <= c[estimate] <= c[nominal] * ratio + 1e-12


@pytest.mark.parametrize("controller", tuple(build.CONTROLLERS.values()))
def test_the_loop_gives_sane_outputs_at_any_step(harnesses, controller):
    plant_h, controller_h = harnesses("AgcPlant", "plant"), harnesses(controller, "controller")

    @settings(max_examples=50)
    @given(realistic=st.booleans(), load=st.sampled_from((0.0, 1e5)),
           warm_up=st.integers(0, 30), steps=st.lists(STEPS, min_size=1, max_size=30))
    def check(realistic, load, warm_up, steps):
        plant = start(plant_h, F_load=load, **(REALISTIC if realistic else {}))
        ctrl = start(controller_h, x_ref=5e-4)
        x_range = (0.0, 5e-4)
        for dt in [NOMINAL] * warm_up + steps:
            assert loop_step(plant, ctrl, dt) == (OK, OK), plant.messages + ctrl.messages
            check_sane(plant, ctrl, realistic, x_range)
        logged = [m for m in plant.messages + ctrl.messages if m[0] >= 1]   # warning or worse
        assert not logged, logged

    check()


@pytest.mark.parametrize("controller", tuple(build.CONTROLLERS.values()))
def test_a_rounding_remainder_changes_nothing_but_rounding(harnesses, controller):
    """A step below MIN_STEP inserted anywhere (as OMSimulator's last one) is carried into the
    next: the run ends where the clean one does, to rounding."""
    plant_h, controller_h = harnesses("AgcPlant", "plant"), harnesses(controller, "controller")

    def run(steps):
        plant, ctrl = start(plant_h), start(controller_h, x_ref=5e-4)
        for dt in steps:
            assert loop_step(plant, ctrl, dt) == (OK, OK)
        return tuple(plant.get("x", "xdot", "p_L")) + (ctrl.get("v"),)

    clean = run([NOMINAL] * 40)

    @settings(max_examples=30)
    @given(st.lists(st.tuples(st.integers(0, 39), st.floats(1e-16, MIN_STEP, exclude_max=True)),
                    min_size=1, max_size=4))
    def check(remainders):
        steps = [NOMINAL] * 40
        for position, dt in sorted(remainders, reverse=True):
            steps.insert(position, dt)
        # the run is longer by the carried time: each value may differ by that time times
        # its rate (bounds of this loop's rates: 0.05 m/s, 50 m/s2, 2e9 Pa/s, 1e4 V/s), far
        # below what a lost or doubled 1 ms step would change
        carried = sum(dt for _, dt in remainders)
        for value, reference, rate in zip(run(steps), clean, (0.05, 50.0, 2e9, 1e4)):
            assert abs(value - reference) <= 1e-15 + 1e-12 * abs(reference) + rate * carried

    check()


@pytest.mark.parametrize("name", tuple(build.FMUS))
def test_every_fmu_holds_through_a_rounding_remainder(harnesses, name):
    """Every FMU of the registry (the mill's too): a step below MIN_STEP is OK, moves the
    clock and changes no variable; the next step carries it."""
    h = harnesses(name, "instance")

    @settings(max_examples=30)
    @given(st.lists(STEPS, min_size=1, max_size=20))
    def check(steps):
        start(h)
        for dt in steps:
            before = every_value(h)
            assert h.step(dt) == OK, h.messages
            after = every_value(h)
            assert all(math.isfinite(v) for v in after.values()), after
            if dt < MIN_STEP:
                assert after == before
        assert not [m for m in h.messages if m[0] >= 1], h.messages

    check()


def test_the_encoder_quotient_over_a_remainder_is_held_not_divided(harnesses):
    """OMSimulator's case, on the plant alone: 2.2e-13 s after a 1 ms sample the realistic
    encoder reports the last quotient, not a count divided by 2.2e-13 s (4.6e5 m/s)."""
    plant = start(harnesses("AgcPlant", "plant"), v=1.0, **REALISTIC)
    for _ in range(50):
        assert plant.step(NOMINAL) == OK
    held = plant.get("x_m", "xdot_m", "p_L_m")
    assert plant.step(2.1938006966593093e-13) == OK
    assert plant.get("x_m", "xdot_m", "p_L_m") == held
    assert abs(held[1]) < XDOT_M_BOUND
