"""The issue's targets on the coil coil-30, measured through the FMUs in the project's master.

Prints the figures of every mode (the README and docs/mill.md quote them from here):
exit-thickness deviation 2 sigma and max, porosity deviation, roll-force range, and the
thickness-target change on the same coil without disturbances.
"""
import pytest

from conftest import require_fmu
from orchestrator.mill import coil, stand as mill

COIL = coil.COILS["coil-30"]


@pytest.fixture(scope="module")
def runs(fmu_dir):
    for name in mill.STAND_FMUS:
        require_fmu(fmu_dir, name)
    table = {mode: mill.metrics(mill.run_coil(fmu_dir, COIL, mode), COIL) for mode in coil.MODES}
    for mode, row in table.items():
        print(mode, {k: round(v, 3) for k, v in row.items()})
    return table


@pytest.fixture(scope="module")
def target_step(fmu_dir):
    quiet = mill.quiet(COIL)
    figures = mill.step_metrics(mill.run_coil(fmu_dir, quiet, "monitor"), quiet)
    print("target change, monitor AGC:", figures)
    return figures


def test_gaugemeter_and_monitor_agc_hold_the_thickness(runs):
    monitor, position = runs["monitor"], runs["position"]
    assert monitor["h_2sigma_um"] <= 1.0
    assert monitor["h_2sigma_um"] <= position["h_2sigma_um"] / 3.0


def test_gaugemeter_agc_alone_falls_into_the_eccentricity_trap(runs):
    # without the monitor's eccentricity estimate it does worse than its thickness model allows
    assert runs["gaugemeter"]["h_2sigma_um"] > 3.0 * runs["monitor"]["h_2sigma_um"]


def test_fixed_force_holds_force_and_porosity(runs):
    force = runs["force"]
    assert force["F_max_dev_pct"] <= 0.5
    assert force["eps_max_pp"] <= 0.2
    # the trade-off: density held, thickness left to the coating weight
    assert force["h_2sigma_um"] > runs["monitor"]["h_2sigma_um"]


def test_thickness_target_change(target_step):
    assert target_step["settle_s"] <= target_step["limit_s"]
    assert target_step["overshoot_um"] <= 0.5
