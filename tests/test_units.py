"""UnitDefinitions (fmu_common.units): base-unit exponents are dimensionally consistent."""
import pytest

from fmu_common.units import BASE_UNITS, unit_definitions
from fmu_controller import common
from fmu_plant import physics


def combine(*terms):
    total = {}
    for sign, unit in terms:
        for base, exponent in BASE_UNITS[unit].items():
            total[base] = total.get(base, 0) + sign * exponent
    return {k: v for k, v in total.items() if v}


@pytest.mark.parametrize("unit, terms", [
    ("N", [(1, "Pa"), (1, "m2")]),
    ("N/m", [(1, "N"), (-1, "m")]),
    ("N.s/m", [(1, "N"), (1, "s"), (-1, "m")]),
    ("m3/(s.Pa)", [(1, "m3"), (-1, "s"), (-1, "Pa")]),
    ("1/(s.V)", [(-1, "s"), (-1, "V")]),
    ("m3/s", [(1, "m3"), (-1, "s")]),
    ("V/m", [(1, "V"), (-1, "m")]),
])
def test_derived_units_are_consistent(unit, terms):
    assert BASE_UNITS[unit] == combine(*terms)


def test_every_unit_the_models_use_is_defined():
    specs = physics.PARAMETERS + common.INPUTS + common.OUTPUTS + common.SHARED_PARAMETERS \
        + common.NOMINAL_HYDRAULICS + common.NOMINAL_FRICTION_AND_DEAD_ZONE + common.PREFILTER_STATES
    assert {s.unit for s in specs} <= set(BASE_UNITS)


def test_unit_definitions_element():
    node = unit_definitions(["m", "unknown-unit"])
    units = {u.get("name"): u for u in node}
    assert units["m"].find("BaseUnit").get("m") == "1"
    assert units["unknown-unit"].find("BaseUnit") is None
