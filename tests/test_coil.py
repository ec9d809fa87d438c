"""orchestrator.mill.coil: the coils as data and their speed timeline."""
import pytest

from fmu_plant import electrodes, stand
from orchestrator.mill import coil


@pytest.mark.parametrize("name", sorted(coil.COILS))
def test_coils_are_complete_and_their_stand_valid(name):
    c = coil.COILS[name]
    assert c["electrode"] in electrodes.ELECTRODES
    assert set(c["stand"]) <= set(stand.DEFAULTS)
    params = {**stand.DEFAULTS, **electrodes.ELECTRODES[c["electrode"]], **c["stand"]}
    assert stand.validate_parameters(params) == []
    assert 0 < c["t_settle"] < c["t_change"] < c["stop_time"]


def test_speed_is_linear_between_points_and_held_after():
    c = {"speed": [(0.0, 0.5), (8.0, 0.5), (10.0, 0.75)]}
    assert coil.speed_at(c, -1.0) == 0.5
    assert coil.speed_at(c, 9.0) == pytest.approx(0.625)
    assert coil.speed_at(c, 30.0) == 0.75


def test_every_mode_is_either_a_gauge_mode_or_the_force_loop():
    for mode, spec in coil.MODES.items():
        assert spec.get("force") or spec["gauge_mode"] in (0.0, 1.0, 2.0), mode
