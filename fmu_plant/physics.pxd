# Cython types for fmu_plant/physics.py (an "augmenting .pxd": the .py stays plain Python and
# the fallback). Only the hot path is typed: advance(), the RK4 loop on C doubles. If a name
# below no longer matches physics.py, the module fails to compile and is bundled as Python
# with a warning from `agc-cosim build` (orchestrator/compile_core.py): update this file then.
import cython

@cython.locals(x_c=cython.double, xdot=cython.double, p_L=cython.double, z=cython.double,
               v=cython.double, F_load=cython.double, k_load=cython.double,
               x_load=cython.double, A_c=cython.double, m_c=cython.double, C_t=cython.double,
               sigma0=cython.double, sigma1=cython.double, sigma2=cython.double,
               F_c=cython.double, dF=cython.double, inv_vs=cython.double, expo=cython.double,
               k_p=cython.double, q_L=cython.double, n=cython.Py_ssize_t, h=cython.double,
               h2=cython.double, h6=cython.double, w=cython.double, a=cython.double,
               zz=cython.double, pp=cython.double, x2=cython.double, x3=cython.double,
               zd1=cython.double, zd2=cython.double, zd3=cython.double, zd4=cython.double,
               vd1=cython.double, vd2=cython.double, vd3=cython.double, vd4=cython.double,
               pd1=cython.double, pd2=cython.double, pd3=cython.double, pd4=cython.double)
cpdef tuple advance(x, u, double dt, params)

# the output map's helpers, called once per step by the FMU
cpdef double dead_zone(double v, double m_r, double m_l, double b_r, double b_l)
cpdef double stribeck_force(double w, double F_c, double F_s, double v_s, double exponent)
@cython.locals(g_sigma0=cython.double)
cpdef double bristle_rate(double xdot, double z, params)
@cython.locals(zdot=cython.double)
cpdef double friction_force(double xdot, double z, params)
@cython.locals(u=cython.double)
cpdef double load_flow(double v, params)
