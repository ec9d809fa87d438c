"""fmu_common.floats: the overflow-free exp(-r**n) of the Stribeck curve."""
import math

import pytest

from fmu_common.floats import EXP_ZERO_ABOVE, exp_neg_power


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
