"""fmu_common.floats: the overflow-free exp(-r**n) of the Stribeck curve."""
import math

import pytest

from fmu_common.floats import C_MATH, EXP_ZERO_ABOVE, exp_neg_power


@pytest.mark.parametrize("r, n", [(0.0, 2.0), (0.5, 2.0), (1.0, 1e12), (3.0, 2.0), (0.9, 1e3),
                                  (2.0, 0.5)])
def test_is_the_plain_expression_where_that_is_defined(r, n):
    assert exp_neg_power(r, n) == math.exp(-r ** n)


@pytest.mark.parametrize("r, n", [(3.0, 1e3), (1e200, 2.0), (100.0, 1e12)])
def test_is_zero_where_the_power_overflows(r, n):
    with pytest.raises(OverflowError):
        r ** n
    assert exp_neg_power(r, n) == 0.0
    assert exp_neg_power(math.inf, n) == 0.0


def test_exp_is_zero_above_the_threshold():
    assert math.exp(-EXP_ZERO_ABOVE) == 0.0 and math.exp(-745.0) > 0.0


def test_bind_c_math_binds_the_python_functions_and_keeps_what_is_there():
    from fmu_common.floats import C_MATH, bind_c_math

    namespace = {"c_exp": abs}  # as a compiled module's own C function would be kept
    bind_c_math(namespace)
    assert namespace["c_exp"] is abs
    assert {k: v for k, v in namespace.items() if k != "c_exp"} == \
        {k: v for k, v in C_MATH.items() if k != "c_exp"}
    assert all(getattr(math, name[2:]) is function for name, function in C_MATH.items())


@pytest.mark.parametrize("name", ["fmu_plant.physics", "fmu_plant.stand",
                                  "fmu_controller.reference_model"])
def test_the_modules_that_call_c_math_names_have_them_bound_as_python(name):
    import importlib
    import re

    module = importlib.import_module(name)
    with open(module.__file__, encoding="utf-8") as source:
        called = set(re.findall(r"\b(c_[a-z0-9]+)\(", source.read())) & set(C_MATH)
    assert called, f"{name} calls none of the C math names"
    for c_name in called:
        assert getattr(module, c_name) is getattr(math, c_name[2:]), c_name
