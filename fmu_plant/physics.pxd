# Cython types for fmu_plant/physics.py (an "augmenting .pxd": the .py stays plain Python and
# the fallback). Only the hot path is typed: the plant's variables as C doubles of a
# PlantVariables record (the plant FMU's slave is one), the parameters a step reads as C doubles
# of the Plant object, _integrate() (the RK4 loop with its step control, on C doubles, results in the
# Plant's end_* fields), advance() and step() around it, and the helpers they call. If a name below no longer matches
# physics.py, the module fails to compile and is bundled as Python with a warning from
# `agc-cosim build` (orchestrator/build/compile_core.py): update this file then.
#
# Bit-exact with the .py (no cdivision, no fast-math; `**` of two doubles is C pow by the cpow
# directive, as CPython's float power). n_left is a double, not a C integer: it holds
# ceil(t_left / h), integral and exact as a double, and in a step that will be refused h can be
# so short that it exceeds any C integer (Python's int would not overflow; a double gives the
# same quotients t_left / n_left and the same n_left == 1 tests). tries is bounded by
# MAX_SUBSTEPS + 1.
import cython
from libc.math cimport exp as c_exp, sqrt as c_sqrt, isfinite as c_isfinite, ceil as c_ceil

cdef class PlantVariables:
    cdef public double x, xdot, p_L, z, F_f, u, q_L, v, F_load, k_load, x_load

cdef class Plant(dict):
    cdef readonly double V_t, A_c, m_c, C_t, beta_e, K_m, D_p, sigma0, sigma1, sigma2, F_c
    cdef readonly double F_s, v_s, stribeck_exponent, m_r, m_l, b_r, b_l, max_substep, r_cap
    cdef public double end_x, end_xdot, end_p_L, end_z, end_F_f, end_u, end_q_L

cpdef Plant plant(params)

@cython.locals(P=Plant, x_c=cython.double, xdot=cython.double, p_L=cython.double,
               z=cython.double, v=cython.double, F_load=cython.double, k_load=cython.double,
               x_load=cython.double)
cpdef tuple advance(x, u, double dt, params)

@cython.locals(P=Plant, refusal=object)
cpdef step(s, double dt, params)
@cython.locals(P=Plant, R=PlantVariables, x=cython.double, xdot=cython.double,
               p_L=cython.double, z=cython.double, v=cython.double, F_load=cython.double,
               k_load=cython.double, x_load=cython.double, dz_u=cython.double,
               total=cython.double, value=cython.double)
cpdef integrate(s, double dt, params)
@cython.locals(P=Plant, R=PlantVariables)
cpdef commit(s, params)

cdef double _ceil(double q) except? -1.0

@cython.locals(A_c=cython.double, m_c=cython.double, C_t=cython.double,
               sigma0=cython.double, sigma1=cython.double, sigma2=cython.double,
               F_c=cython.double, dF=cython.double, inv_vs=cython.double, expo=cython.double,
               r_cap=cython.double, k_p=cython.double, q_L=cython.double,
               h_cap=cython.double, s_b=cython.double, b_step=cython.double,
               n_left=cython.double, h_plan=cython.double, t_left=cython.double,
               tries=cython.Py_ssize_t, replan=cython.bint, max_substeps=cython.Py_ssize_t,
               bristle_limit=cython.double, bristle_step=cython.double,
               w=cython.double, a=cython.double, r=cython.double, acc=cython.double,
               h=cython.double, a_limit=cython.double, h2=cython.double, h6=cython.double,
               zz=cython.double, pp=cython.double, x2=cython.double, x3=cython.double,
               a2=cython.double, a3=cython.double, a4=cython.double,
               zd1=cython.double, zd2=cython.double, zd3=cython.double, zd4=cython.double,
               vd1=cython.double, vd2=cython.double, vd3=cython.double, vd4=cython.double,
               pd1=cython.double, pd2=cython.double, pd3=cython.double, pd4=cython.double,
               omega=cython.double, damping=cython.double)
cdef int _integrate(Plant P, double x_c, double xdot, double p_L, double z, double v,
                    double F_load, double k_load, double x_load, double dt) except -1

# the step control's bounds, once per step
@cython.locals(k_load=cython.double)
cpdef tuple stiffness_bounds(u, params)
@cython.locals(k_p=cython.double)
cdef double _omega(Plant P, double k_load)
cdef double _damping(Plant P)
cpdef double largest_substep(u, params)
@cython.locals(omega=cython.double, damping=cython.double, h=cython.double)
cdef double _largest_substep(Plant P, double k_load)
@cython.locals(g_sigma0=cython.double, zdot=cython.double)
cdef double _friction(Plant P, double xdot, double z)

# the output map, called once per step by the FMU, and its helpers
@cython.locals(x_c=cython.double, xdot=cython.double, p_L=cython.double, z=cython.double,
               v=cython.double, dz_u=cython.double)
cpdef tuple output_values(x, u, params)
cpdef double dead_zone(double v, double m_r, double m_l, double b_r, double b_l)
cpdef double stribeck_force(double w, double F_c, double F_s, double v_s, double exponent)
@cython.locals(g_sigma0=cython.double)
cpdef double bristle_rate(double xdot, double z, params)
@cython.locals(zdot=cython.double)
cpdef double friction_force(double xdot, double z, params)
@cython.locals(u=cython.double)
cpdef double load_flow(double v, params)
