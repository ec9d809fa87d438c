"""Var rows and their checks (fmu_common.variables)."""
import pytest

from fmu_common.variables import Var, check_parameters, defaults, domain_error


@pytest.mark.parametrize("value, domain, ok", [
    (1.0, "positive", True), (0.0, "positive", False), (0.0, "nonnegative", True),
    (-1e-9, "nonnegative", False), (0.0, "nonpositive", True), (0.1, "nonpositive", False),
    (-5.0, "any", True), (float("nan"), "any", False), (float("inf"), "positive", False),
    (1e300, "positive", False), (-1e13, "any", False), (9e11, "positive", True)])
def test_domain_error(value, domain, ok):
    message = domain_error("k", value, domain)
    assert (message is None) == ok
    if not ok:
        assert message.startswith("k = ")


def test_check_parameters_names_each_violation_and_defaults_collects_starts():
    specs = (Var("a", "1", 1.0, "a", "positive"), Var("b", "1", -1.0, "b", "nonpositive"))
    assert defaults(specs) == {"a": 1.0, "b": -1.0}
    assert check_parameters(specs, {"a": 1.0, "b": -1.0}) == []
    found = check_parameters(specs, {"a": -2.0, "b": 3.0})
    assert [m.split(" =")[0] for m in found] == ["a", "b"]


def test_limit_is_per_variable():
    assert domain_error("p", 5e12, "positive", limit=1e13) is None
    assert "exceeds" in domain_error("p", 5e12, "positive")
