"""The FMUs under bad use, through fmpy: calling sequence, reset, FMU state, bad inputs.

Every FMU of the project is driven by the same deterministic input sequence (:func:`drive`):
a run is a list of every output after each step, compared bit for bit. A refused call must give
a non-OK status (or, for ``fmi2SetReal``, which pythonfmu 0.7.0 cannot fail, a refusal at the
next ``fmi2DoStep``), a logged error that names what was refused, and no change of state.
"""
from __future__ import annotations

import math

import pytest
from fmpy.fmi1 import FMICallException

from conftest import require_fmu
from fmu_harness import Harness

FMUS = ("AgcPlant", "PidController", "BacksteppingController", "AdaptiveBacksteppingController")
H = 1e-3
BAD_VALUES = (math.nan, math.inf, -math.inf, 1e300, -1e300)
BAD_STEPS = (0.0, -1e-3, math.nan, math.inf)
OK, DISCARD, ERROR = 0, 2, 3


@pytest.fixture(params=FMUS)
def fmu(request, fmu_dir):
    """A started Harness of each FMU (own unzip folder), closed after the test."""
    harness = Harness(require_fmu(fmu_dir, request.param), instance_name=request.param)
    yield harness
    harness.close()


def path_of(h, fmu_dir):
    return fmu_dir / f"{h.md.coSimulation.modelIdentifier}.fmu"


def names(h, causality):
    return [v.name for v in h.md.modelVariables if v.causality == causality]


def drive(h, k):
    """The inputs of step ``k``: a plant gets a slowly varying command, a controller a moving
    set-point and a measured piston that follows it."""
    if "F_load" in h.vr:
        h.set(v=1.0 + 0.5 * math.sin(0.05 * k), F_load=2e4 * math.cos(0.03 * k))
    else:
        x = 4e-4 * (1.0 - math.exp(-0.02 * k))
        h.set(x_ref=5e-4, x=x, xdot=8e-3 * math.exp(-0.02 * k), p_L=1e5 * math.sin(0.01 * k))


def run(h, k0, steps):
    """``steps`` steps driven from step index ``k0``: every output after each step."""
    outputs = names(h, "output")
    trajectory = []
    for k in range(k0, k0 + steps):
        drive(h, k)
        status = h.step(H)
        assert status == OK, h.errors()
        trajectory.append(tuple(h.get(*outputs)))
    return trajectory


def step_at(h, t, dt):
    """doStep at an explicit communication point; the FMI status."""
    try:
        h.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=dt)
    except FMICallException as exc:
        return exc.status
    return OK


def logged(h, text):
    return any(text in message for message in h.errors())


# ---- calling sequence ----------------------------------------------------------------------
def test_do_step_before_initialisation_is_refused(fmu):
    fmu.fmu.setupExperiment(startTime=0.0)
    before = fmu.get(*names(fmu, "output"))
    assert step_at(fmu, 0.0, H) in (DISCARD, ERROR)
    assert logged(fmu, "fmi2DoStep is not allowed in mode 'instantiated'")
    assert fmu.get(*names(fmu, "output")) == before
    fmu.fmu.enterInitializationMode()
    fmu.fmu.exitInitializationMode()
    run(fmu, 0, 3)  # the refused call left the FMU usable


def test_do_step_after_terminate_is_refused(fmu):
    fmu.start()
    run(fmu, 0, 5)
    fmu.fmu.terminate()
    before = fmu.get(*names(fmu, "output"))
    assert step_at(fmu, fmu.time, H) in (DISCARD, ERROR)
    assert logged(fmu, "fmi2DoStep is not allowed in mode 'terminated'")
    assert fmu.get(*names(fmu, "output")) == before


def test_jump_back_in_time_is_refused(fmu):
    fmu.start()
    run(fmu, 0, 5)
    before = fmu.get(*names(fmu, "output"))
    assert step_at(fmu, 2e-3, H) in (DISCARD, ERROR)
    assert logged(fmu, "currentCommunicationPoint = 0.002 but the last step ended at t = 0.005")
    assert fmu.get(*names(fmu, "output")) == before
    assert step_at(fmu, 5e-3, H) == OK  # from where it stands it goes on


def test_set_real_on_an_output_or_a_fixed_parameter_is_refused(fmu, fmu_dir):
    reference = Harness(path_of(fmu, fmu_dir), "reference").start()
    try:
        expected = run(reference, 0, 10)
    finally:
        reference.close()
    fmu.start()
    first = run(fmu, 0, 5)
    output = names(fmu, "output")[0]
    parameter = next(n for n in names(fmu, "parameter") if n in ("m_c", "ref_omega"))
    kept_output, kept_parameter = fmu.get(output), fmu.get(parameter)
    fmu.set(**{output: kept_output + 1.0, parameter: 2.0 * kept_parameter})
    assert logged(fmu, f"fmi2SetReal on output {output!r} refused")
    assert logged(fmu, f"fmi2SetReal on fixed parameter {parameter!r} refused after "
                       "initialisation")
    assert (fmu.get(output), fmu.get(parameter)) == (kept_output, kept_parameter)
    assert first + run(fmu, 5, 5) == expected  # not obeyed: the run is the undisturbed one


# ---- reset ---------------------------------------------------------------------------------
def test_reset_gives_the_same_trajectory(fmu):
    fmu.start()
    first = run(fmu, 0, 50)
    fmu.fmu.terminate()
    fmu.fmu.reset()
    fmu.start()
    assert run(fmu, 0, 50) == first


# ---- FMU state -----------------------------------------------------------------------------
def test_fmu_state_round_trips_reproduce_the_trajectory(fmu, fmu_dir):
    """get/set, and serialize/deserialize (here and into a second instance), bit for bit."""
    fmu.start()
    run(fmu, 0, 40)
    state, t_state = fmu.fmu.getFMUstate(), fmu.time
    after = run(fmu, 40, 40)
    fmu.fmu.setFMUstate(state)
    fmu.time = t_state
    assert run(fmu, 40, 40) == after
    serialized = fmu.fmu.serializeFMUstate(state)
    fmu.fmu.freeFMUstate(state)
    run(fmu, 80, 7)  # move away, then come back through the bytes
    restored = fmu.fmu.deSerializeFMUstate(serialized)
    fmu.fmu.setFMUstate(restored)
    fmu.fmu.freeFMUstate(restored)
    fmu.time = t_state
    assert run(fmu, 40, 40) == after
    other = Harness(path_of(fmu, fmu_dir), "other").start()
    try:
        state = other.fmu.deSerializeFMUstate(serialized)
        other.fmu.setFMUstate(state)
        other.fmu.freeFMUstate(state)
        other.time = t_state
        assert run(other, 40, 40) == after
    finally:
        other.close()


# ---- bad input -----------------------------------------------------------------------------
def reset_and_run(h, steps=3):
    h.fmu.reset()
    h.start()
    return run(h, 0, steps)


def test_bad_values_on_every_input_and_parameter_are_refused(fmu):
    """NaN, +-inf and +-1e300 on every input (after initialisation) and every parameter (before
    it): a non-OK doStep, a logged error naming the variable and value, the host alive, and a
    reset gives the normal run again."""
    fmu.start()
    normal = run(fmu, 0, 3)
    failures = []
    for causality in ("input", "parameter"):
        for name in names(fmu, causality):
            for value in BAD_VALUES:
                fmu.fmu.reset()
                fmu.messages.clear()
                fmu.fmu.setupExperiment(startTime=0.0)
                fmu.time = 0.0
                if causality == "parameter":
                    fmu.set(**{name: value})
                    fmu.fmu.enterInitializationMode()
                    fmu.fmu.exitInitializationMode()
                else:
                    fmu.fmu.enterInitializationMode()
                    fmu.fmu.exitInitializationMode()
                    drive(fmu, 0)
                    fmu.set(**{name: value})
                status = fmu.step(H)
                named = logged(fmu, f"{name} = {value!r}")
                if status not in (DISCARD, ERROR) or not named:
                    failures.append(f"{name} = {value!r}: status {status}, log {fmu.errors()}")
    assert failures == []
    assert reset_and_run(fmu) == normal


@pytest.mark.parametrize("dt", BAD_STEPS, ids=repr)
def test_bad_step_sizes_are_refused(fmu, dt):
    fmu.start()
    normal = run(fmu, 0, 3)
    fmu.fmu.reset()
    fmu.start()
    before = fmu.get(*names(fmu, "output"))
    assert step_at(fmu, 0.0, dt) in (DISCARD, ERROR)
    assert logged(fmu, f"communicationStepSize = {dt!r} must be a positive finite number")
    assert fmu.get(*names(fmu, "output")) == before
    assert run(fmu, 0, 3) == normal  # the refused step changed nothing
    assert reset_and_run(fmu) == normal
