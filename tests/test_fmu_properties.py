"""Property-based tests (hypothesis) of every FMU in ``orchestrator.build.FMUS``, driven through
fmpy on the built FMUs.

For each FMU the ranges come from its own modelDescription (``min``/``max`` of every parameter
and input, written from the ``Var`` rows and ``INPUT_LIMITS``), so an FMU added to
``build.FMUS`` is covered as it is. hypothesis draws a session: up to three parameters away from
their start values, then a call sequence of input changes, ``fmi2DoStep`` of drawn sizes and
FMU-state round trips. After every ``fmi2DoStep``:

* the status is OK, Warning or Discard: never Error or Fatal, and nothing logs a traceback (an
  exception the model did not expect);
* after OK, every variable is finite;
* after Discard, every variable is what it was before the call (a Discard loses nothing), the
  cause is logged, and restoring the FMU state taken before the call gives the same values;
* a step taken again from a restored FMU state gives the same status and values (round trip).

The CI profile (tests/conftest.py) is derandomized with a bounded number of examples;
``AGC_HYPOTHESIS_PROFILE=sweep`` hunts longer with random seeds.
"""
from __future__ import annotations

import math

import pytest
from hypothesis import event, given, strategies as st

from conftest import require_fmu
from fmu_harness import Harness
from orchestrator import build

OK, WARNING, DISCARD, ERROR, FATAL = range(5)
STEP_SIZES = st.one_of(st.just(1e-3), st.sampled_from((1e-5, 1e-4, 1e-2)), st.floats(1e-6, 0.1))


@pytest.fixture(scope="module")
def harnesses(fmu_dir):
    """One fmpy instance per FMU for the module, reset for every example."""
    opened = {}

    def get(name):
        if name not in opened:
            opened[name] = Harness(require_fmu(fmu_dir, name), instance_name=name)
        return opened[name]

    yield get
    for harness in opened.values():
        harness.close()


def in_range(variable):
    """Values across ``variable``'s declared range: its start, its ends, any float in it, and
    magnitudes of every decade from 1e-9 up to its end, of either sign, and the start scaled."""
    low, high, start = float(variable.min), float(variable.max), float(variable.start)
    top = max(abs(low), abs(high))
    decades = st.builds(lambda sign, exponent: sign * 10.0 ** exponent,
                        st.sampled_from((-1.0, 1.0)), st.floats(-9.0, math.log10(top)))
    scaled = st.builds(lambda factor: start * factor, st.floats(0.1, 10.0))
    return st.one_of(st.just(start), st.sampled_from((low, high)), st.floats(low, high),
                     decades, scaled).filter(lambda value: low <= value <= high)


@st.composite
def sessions(draw, md):
    """``(start_values, calls)``: drawn parameters and a call sequence for the FMU ``md``."""
    variables = md.modelVariables
    parameters = [v for v in variables if v.causality == "parameter"]
    inputs = [v for v in variables if v.causality == "input"]
    changed = draw(st.lists(st.sampled_from(parameters), max_size=3, unique_by=lambda v: v.name))
    start_values = {v.name: draw(in_range(v)) for v in changed}
    calls = []
    for _ in range(draw(st.integers(1, 8))):
        kind = draw(st.sampled_from(("set", "step", "step", "round trip")))
        if kind == "set":
            chosen = draw(st.lists(st.sampled_from(inputs), min_size=1,
                                   unique_by=lambda v: v.name))
            calls.append(("set", {v.name: draw(in_range(v)) for v in chosen}))
        else:
            calls.append((kind, draw(STEP_SIZES)))
    return start_values, calls


def every_value(h):
    return dict(zip(h.vr, h.fmu.getReal(list(h.vr.values()))))


def same(a, b):
    return all(x == y or (x != x and y != y) for x, y in zip(a.values(), b.values()))


def checked_step(h, dt, before):
    """doStep; the properties of its outcome (see the module docstring). Its status."""
    logged = len(h.messages)
    status = h.step(dt)
    new = h.messages[logged:]
    event(f"doStep status {status}")
    assert status in (OK, WARNING, DISCARD), (status, new)
    assert not any("Traceback" in text for _, text in new), new
    after = every_value(h)
    if status == DISCARD:
        assert same(after, before), {n: (before[n], v) for n, v in after.items()
                                     if not same({n: v}, {n: before[n]})}
        assert any(s >= ERROR for s, _ in new), "a Discard without a logged cause"
    else:
        assert all(map(math.isfinite, after.values())), after
    return status, after


def run_session(h, start_values, calls):
    h.fmu.reset()
    h.messages.clear()
    h.fmu.setupExperiment(startTime=0.0)
    h.time = 0.0
    h.set(**start_values)
    h.fmu.enterInitializationMode()
    h.fmu.exitInitializationMode()
    for kind, argument in calls:
        if kind == "set":
            h.set(**argument)
            continue
        before, time_before = every_value(h), h.time
        state = h.fmu.getFMUstate()
        try:
            status, after = checked_step(h, argument, before)
            if status == DISCARD or kind == "round trip":
                h.fmu.setFMUstate(state)
                h.time = time_before
                assert same(every_value(h), before), "setFMUstate did not restore the state"
            if kind == "round trip":
                again, repeated = checked_step(h, argument, before)
                assert again == status and same(repeated, after)
        finally:
            h.fmu.freeFMUstate(state)


@pytest.mark.parametrize("name", tuple(build.FMUS))
def test_any_session_in_the_declared_ranges_is_ok_or_a_clean_discard(harnesses, name):
    h = harnesses(name)

    @given(sessions(h.md))
    def check(session):
        run_session(h, *session)

    check()
