"""``UnitDefinitions`` for the modelDescription: each SI unit with its base-unit exponents.

Units are written the way INTERFACE.md writes them (``m3/(s.Pa)``, ``N.s/m``); a revolution
counts as 1, so ``1/(s.V)`` is the servo-motor gain in rev/(s.V).
"""
from __future__ import annotations

from xml.etree.ElementTree import Element, SubElement

# exponents of kg, m, s, A (the only base units these models need)
_V = {"kg": 1, "m": 2, "s": -3, "A": -1}
BASE_UNITS = {
    "1": {},
    "m": {"m": 1},
    "m/s": {"m": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
    "m/s3": {"m": 1, "s": -3},
    "m2": {"m": 2},
    "m3": {"m": 3},
    "m3/s": {"m": 3, "s": -1},
    "kg": {"kg": 1},
    "kg/m2": {"kg": 1, "m": -2},
    "kg/m3": {"kg": 1, "m": -3},
    "V/N": {"m": 1, "s": -1, "A": -1},
    "V/(N.s)": {"m": 1, "s": -2, "A": -1},
    "s": {"s": 1},
    "1/s": {"s": -1},
    "rad/s": {"s": -1},
    "N": {"kg": 1, "m": 1, "s": -2},
    "N/m": {"kg": 1, "s": -2},
    "N.s/m": {"kg": 1, "s": -1},
    "Pa": {"kg": 1, "m": -1, "s": -2},
    "m3/(s.Pa)": {"kg": -1, "m": 4, "s": 1},
    "V": _V,
    "1/V": {k: -e for k, e in _V.items()},
    "V/m": {"kg": 1, "m": 1, "s": -3, "A": -1},
    "1/(s.V)": {"kg": -1, "m": -2, "s": 2, "A": 1},
    "V.s": {"kg": 1, "m": 2, "s": -2, "A": -1},
    "V.s/m": {"kg": 1, "m": 1, "s": -2, "A": -1},
    "V/(m.s)": {"kg": 1, "m": 1, "s": -4, "A": -1},
    "1/(m.s)": {"m": -1, "s": -1},
    "1/(m.s2)": {"m": -1, "s": -2},
    # adaptive backstepping (fmu_controller.adaptive): estimates and adaptation gains
    "1/s2": {"s": -2},
    "V.s3/m": {"kg": 1, "m": 1, "A": -1},
    "kg2/(m2.s2)": {"kg": 2, "m": -2, "s": -2},
    "kg2/m2": {"kg": 2, "m": -2},
    "V.s7/m3": {"kg": 1, "m": -1, "s": 4, "A": -1},
    "1/m2": {"m": -2},
    "s2/m2": {"m": -2, "s": 2},
    "s.V/m": {"kg": 1, "m": 1, "s": -2, "A": -1},
}


def unit_definitions(units) -> Element:
    """The ``<UnitDefinitions>`` element for ``units``; an unknown unit gets no BaseUnit."""
    node = Element("UnitDefinitions")
    for name in units:
        unit = SubElement(node, "Unit", name=name)
        exponents = BASE_UNITS.get(name)
        if exponents is not None:
            SubElement(unit, "BaseUnit", {k: str(e) for k, e in exponents.items()})
    return node
