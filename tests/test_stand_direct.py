"""orchestrator.mill.direct: the cylinder-stand coupling is stable and accurate in every order.

A 5 um closing step of the PID's set-point on the graphite anode at 300 kN, with the
coating-weight variation running; reference: the same loop exchanging every 10 us.
"""
import numpy as np
import pytest

from orchestrator.mill import coil, stand as mill, direct as stand_direct

COIL = coil.load("coil-30")
SETUP = mill.setup(COIL)
X0, F0, P = SETUP["x"], SETUP["F"], SETUP["params"]


@pytest.fixture(scope="module")
def reference():
    return stand_direct.simulate(X0 + 5e-6, 0.3, P, "plant-first", exchange=1e-5, x0=X0, F0=F0)


@pytest.mark.parametrize("coupling", ["stand-first", "plant-first", "jacobi"])
def test_linearised_coupling_is_stable_and_accurate(reference, coupling):
    t, x, F = stand_direct.simulate(X0 + 5e-6, 0.3, P, coupling, x0=X0, F0=F0)
    assert len(t) == len(reference[0])
    error = np.max(np.abs(x - reference[1]))
    print(f"{coupling}: max |x - x_ref| = {error * 1e9:.2f} nm on a 5 um step")
    assert error < 10e-9
    assert abs(x[-1] - (X0 + 5e-6)) < 0.05e-6  # the PID got there


def test_the_force_recorded_after_the_plant_is_the_force_at_that_position(reference):
    t, x, F = stand_direct.simulate(X0 + 5e-6, 0.3, P, "plant-first", x0=X0, F0=F0)
    error = np.max(np.abs(F - reference[2])) / F0
    print(f"plant-first: max |F - F_ref| / F0 = {error:.2e}")
    assert error < 1e-4


def test_the_force_held_without_its_stiffness_is_unstable():
    t, x, F = stand_direct.simulate(X0 + 5e-6, 0.3, P, "lagged", x0=X0, F0=F0)
    diverged = len(t) < 301 or np.max(np.abs(x - X0)) > 1e-3
    assert diverged, "a stiff load held over the step should not be stable at 1 ms"
