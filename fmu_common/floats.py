"""Float helpers the physics and the laws share; standard library only (bundled into every FMU)."""
from __future__ import annotations

import math

#: The C math functions a compiled module may use by name. Cython calls a ``math.exp`` of a C
#: double through Python (box, look up, call, unbox: about 40 ns); a module whose augmenting
#: ``.pxd`` says ``from libc.math cimport exp as c_exp`` calls C's ``exp`` directly for every
#: ``c_exp(...)`` in its ``.py``. As Python the same name must be bound, and a plain assignment
#: would clash with the cimport when compiled ("Assignment to non-lvalue"): :func:`bind_c_math`
#: binds them in the module's namespace at import, which the compiled module never looks up.
#: CPython's math functions call the same C library, so both give the same bits wherever the
#: Python one returns (it raises on overflow or a domain error where C returns inf or NaN:
#: callers only pass arguments for which neither happens).
C_MATH = {"c_exp": math.exp, "c_expm1": math.expm1, "c_log": math.log, "c_sqrt": math.sqrt,
          "c_tanh": math.tanh, "c_sin": math.sin, "c_isfinite": math.isfinite,
          "c_copysign": math.copysign, "c_ceil": math.ceil}


def bind_c_math(namespace: dict) -> None:
    """Bind the names of :data:`C_MATH` that ``namespace`` (a module's ``globals()``) lacks to
    the Python math functions; a compiled module's C functions of those names stay in use."""
    for name, function in C_MATH.items():
        namespace.setdefault(name, function)


bind_c_math(globals())

#: exp(-x) is 0.0 in double precision for every x above this (exp(-745.2) is the smallest
#: subnormal, 5e-324).
EXP_ZERO_ABOVE = 750.0


def exp_neg_power(r: float, exponent: float) -> float:
    """``exp(-r**exponent)`` for ``r >= 0``, also where ``r**exponent`` itself would overflow.

    The Stribeck factor ``exp(-|w/v_s|^n)``: Python's float power raises OverflowError past
    1.8e308 (at ``n`` = 1e3 that is already ``|w|`` = 2 ``v_s``), while the factor there is 0.
    """
    if r > 1.0 and exponent * c_log(r) > 709.0:   # r**exponent > 8e307: exp(-it) is 0
        return 0.0
    return c_exp(-r ** exponent)  # c_log, c_exp: bind_c_math
