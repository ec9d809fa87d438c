# Cython types for fmu_common/floats.py (an "augmenting .pxd": the .py stays plain Python and
# the fallback): the Stribeck factor on C doubles with C's exp and log (fmu_common.floats.C_MATH).
from libc.math cimport exp as c_exp, log as c_log

cpdef double exp_neg_power(double r, double exponent)
