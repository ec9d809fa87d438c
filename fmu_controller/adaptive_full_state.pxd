# Cython types for fmu_controller/adaptive_full_state.py (an "augmenting .pxd": the .py stays
# plain Python and the fallback). Typed: the full-state law's sample update() and its small
# helpers, on C doubles; clip, stribeck_g and learn_dead_zone are also called per sample by the
# default law (fmu_controller/adaptive.py, through their Python entry points). If a name below
# no longer matches adaptive_full_state.py, the module fails to compile and is bundled as Python
# with a warning from `agc-cosim build` (orchestrator/compile_core.py): update this file then.
import cython

cpdef double clip(double value, double low, double high)

cpdef double stribeck_g(double w, p)

@cython.locals(g=cython.double, a_z=cython.double, zeta=cython.double)
cpdef tuple friction_estimate(s, double x2, p)

@cython.locals(phi_r=cython.double)
cpdef tuple dead_zone_inverse(double u_d, double theta1, double theta2, double theta3,
                              double theta4, double e0)

@cython.locals(r=cython.double, err=cython.double, g=cython.double, m=cython.double,
               b=cython.double)
cpdef learn_dead_zone(s, p, double v, double u_meas, double gain)

@cython.locals(A_c=cython.double, m_c=cython.double, r=cython.double,
               alpha1=cython.double, alpha2=cython.double, alpha3=cython.double,
               k1=cython.double, k2=cython.double, k3=cython.double,
               xd0=cython.double, xd1=cython.double, xd2=cython.double, xd3=cython.double,
               F_f=cython.double, zeta=cython.double, a_z=cython.double, g=cython.double,
               h=cython.double, q=cython.double, F=cython.double, F_load_meas=cython.double,
               F_hat=cython.double, z1=cython.double, e1=cython.double, s_z=cython.double,
               drive=cython.double, decay=cython.double, gain=cython.double,
               z_max=cython.double, z_next=cython.double, x1=cython.double,
               x2=cython.double, pL=cython.double, delayed=cython.bint,
               v_held=cython.double, u_held=cython.double, F_f_law=cython.double,
               x3=cython.double, z2=cython.double, x3d=cython.double, z3=cython.double,
               a2=cython.double, zdot_c=cython.double, sgn2=cython.double,
               zeta_dot=cython.double, F_f_dot=cython.double, x3d_dot=cython.double,
               sgn3=cython.double, nu=cython.double, u_d=cython.double, v=cython.double,
               phi_r=cython.double, v_max=cython.double, dm=cython.double,
               gz=cython.double, m_r=cython.double, b_r=cython.double, m_l=cython.double,
               b_l=cython.double)
cpdef update(s, p, double x_ref, double x, double xdot, double p_L, double dt)
