# Cython types for fmu_plant/stand.py (an "augmenting .pxd": the .py stays plain Python and the
# fallback). Typed: what the stand runs at every communication point, roll() and the Newton
# iteration of solve_force() with the material law it evaluates, on C doubles with C's exp and
# sin (fmu_common.floats.bind_c_math binds the same names to math's in the .py: the same bits).
# If a name below no longer matches stand.py, the module fails to compile and is bundled as
# Python with a warning from `agc-cosim build` (orchestrator/build/compile_core.py).
import cython
from libc.math cimport exp as c_exp, sin as c_sin

cpdef double entry_thickness(double s_c, p)

@cython.locals(decay=cython.double, excess=cython.double, solid_fraction=cython.double,
               coat=cython.double)
cpdef tuple material_thickness(double F, double s_c, p)

@cython.locals(H=cython.double, inv_M=cython.double, low=cython.double, high=cython.double,
               F=cython.double, h_mat=cython.double, slope=cython.double, g=cython.double,
               new=cython.double, converged=cython.bint)
cpdef tuple solve_force(double S, double s_c, p, double guess=*)

@cython.locals(c_gap=cython.double, c_entry=cython.double, c_exit=cython.double,
               eps=cython.double)
cpdef tuple exit_state(double F, double h_gap, double s_c, p)

cpdef double eccentricity(double s, p)

@cython.locals(w=cython.double, k=cython.double, phase=cython.double, weight=cython.double)
cpdef double solid_at(double s, p, profile)

@cython.locals(ecc=cython.double, S=cython.double, s_c=cython.double, F=cython.double,
               h_gap=cython.double, k_F=cython.double, h=cython.double, eps=cython.double,
               rho_c=cython.double)
cpdef tuple roll(double x, double s, p, profile, double guess=*)
