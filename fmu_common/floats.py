"""Float helpers the physics and the laws share; standard library only (bundled into every FMU)."""
from __future__ import annotations

import math

#: exp(-x) is 0.0 in double precision for every x above this (exp(-745.2) is the smallest
#: subnormal, 5e-324).
EXP_ZERO_ABOVE = 750.0


def exp_neg_power(r: float, exponent: float) -> float:
    """``exp(-r**exponent)`` for ``r >= 0``, also where ``r**exponent`` itself would overflow.

    The Stribeck factor ``exp(-|w/v_s|^n)``: Python's float power raises OverflowError past
    1.8e308 (at ``n`` = 1e3 that is already ``|w|`` = 2 ``v_s``), while the factor there is 0.
    """
    if r > 1.0 and exponent * math.log(r) > 709.0:   # r**exponent > 8e307: exp(-it) is 0
        return 0.0
    return math.exp(-r ** exponent)
