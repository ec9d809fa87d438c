"""What the controllers share (fmu_controller.common) and the law-module interface they obey."""
import importlib
import importlib.util
import math
from types import SimpleNamespace

import pytest

from fmu_common.units import BASE_UNITS
from fmu_common.variables import check_parameters, defaults
from fmu_controller import backstepping, common, pid
from fmu_plant import physics

PLANT = {spec.name: spec for spec in physics.PARAMETERS}
LAWS = [pid, backstepping]
if importlib.util.find_spec("fmu_controller.adaptive") is not None:
    from fmu_controller import adaptive
    LAWS.append(adaptive)


@pytest.mark.parametrize("spec", common.NOMINAL_HYDRAULICS + common.NOMINAL_FRICTION_AND_DEAD_ZONE,
                         ids=lambda s: s.name)
def test_nominal_defaults_equal_the_plant_defaults(spec):
    assert spec.start == physics.DEFAULTS[spec.name]
    assert spec.unit == PLANT[spec.name].unit
    assert spec.domain == PLANT[spec.name].domain


def test_ports_are_the_contract():
    assert [(v.name, v.unit) for v in common.INPUTS] == [
        ("x_ref", "m"), ("x", "m"), ("xdot", "m/s"), ("p_L", "Pa")]
    assert [(v.name, v.unit) for v in common.OUTPUTS] == [("v", "V"), ("x_d", "m"), ("e", "m")]
    assert defaults(common.SHARED_PARAMETERS) == {"ref_omega": 10.0, "v_max": 10.0}


@pytest.mark.parametrize("law", LAWS, ids=lambda m: m.__name__)
def test_law_module_interface(law):
    names = [spec.name for spec in law.PARAMETERS + law.STATES + law.OUTPUTS]
    assert len(set(names)) == len(names)
    assert not set(names) & {v.name for v in common.INPUTS + common.OUTPUTS}
    assert set(common.SHARED_PARAMETERS + common.NOMINAL_HYDRAULICS) <= set(law.PARAMETERS)
    assert set(common.PREFILTER_STATES) <= set(law.STATES)
    assert {s.unit for s in law.PARAMETERS + law.STATES + law.OUTPUTS} <= set(BASE_UNITS)
    assert all(s.description for s in law.PARAMETERS + law.STATES + law.OUTPUTS)
    assert {"default", "paper"} <= set(law.GAIN_SETS)
    p = defaults(law.PARAMETERS)
    assert law.GAIN_SETS["default"] == {k: p[k] for k in law.GAIN_SETS["default"]}
    for gains in law.GAIN_SETS.values():
        assert set(gains) <= set(p)
        q = dict(p, **gains)
        assert check_parameters(law.PARAMETERS, q) == [] and law.validate(q) == []


@pytest.mark.parametrize("law", LAWS, ids=lambda m: m.__name__)
def test_reset_and_update_set_every_state_and_output(law):
    p = defaults(law.PARAMETERS)
    s = SimpleNamespace()
    law.reset(s, p, 1e-4, 2e-4, 0.0, 1e5)
    wanted = [spec.name for spec in law.STATES + law.OUTPUTS] + ["v", "x_d", "e"]
    assert all(isinstance(getattr(s, n), float) and math.isfinite(getattr(s, n)) for n in wanted)
    # bumpless start: the prefilter at rest on the measured x (2e-4), not on x_ref (1e-4)
    assert s.v == 0.0 and s.x_d == 2e-4 and s.e == 0.0
    assert (s.x_d_dot, s.x_d_ddot, s.x_d_dddot) == (0.0, 0.0, 0.0)
    x_d_at_t = s.x_d
    law.update(s, p, 5e-4, 2e-4, 0.0, 1e5, 1e-3)
    assert all(math.isfinite(getattr(s, n)) for n in wanted)
    assert abs(s.v) <= p["v_max"]
    assert s.e == 2e-4 - x_d_at_t          # the error of the sample the command came from
    assert s.x_d > x_d_at_t                # x_d(t + dt): the prefilter has moved towards 5e-4


def test_state_space_coefficients_match_the_plant():
    """alpha2 is the oil-column mode squared; alpha1/alpha2 is the flow gain D_p K_m / A_c."""
    import pytest
    from fmu_common.variables import defaults
    from fmu_controller.common import NOMINAL_HYDRAULICS, coefficients
    from fmu_plant import physics

    p = defaults(NOMINAL_HYDRAULICS)
    alpha1, alpha2, alpha3 = coefficients(p)
    assert alpha2 == pytest.approx(physics.hydraulic_natural_frequency(physics.DEFAULTS) ** 2)
    assert alpha1 / alpha2 == pytest.approx(p["D_p"] * p["K_m"] / p["A_c"])
    assert alpha3 == pytest.approx(4 * p["beta_e"] * p["C_t"] / p["V_t"])


@pytest.mark.parametrize("law_name", ["backstepping", "adaptive"])
def test_coefficients_that_underflow_are_impossible_parameters(law_name):
    """A_c and beta_e of 7e-211 are each inside their domain, but alpha1 is 0.0, which the law
    divides by (a ZeroDivisionError in doStep before: found by tests/test_fmu_properties.py)."""
    law = importlib.import_module(f"fmu_controller.{law_name}")
    p = {**defaults(law.PARAMETERS), "A_c": 7.46e-211, "beta_e": 7.46e-211}
    errors = law.validate(p)
    assert any("alpha1 = 0.0" in e for e in errors), errors
    assert law.validate(defaults(law.PARAMETERS)) == []
