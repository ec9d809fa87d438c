# Cython types for fmu_controller/adaptive.py (an "augmenting .pxd": the .py stays plain Python
# and the fallback). Typed: the sample update() and the default law's per-sample helpers
# (step 1's feedforward, step 5's learning window), on C doubles. The full-state law and the
# helpers imported from it (clip, stribeck_g, learn_dead_zone, ...) are typed in
# adaptive_full_state.pxd; here they are Python-level calls, so that each module compiles (or
# falls back) on its own. If a name below no longer matches adaptive.py, the module fails to
# compile and is bundled as Python with a warning from `agc-cosim build`
# (orchestrator/compile_core.py): update this file then.
import cython
from libc.math cimport exp as c_exp, expm1 as c_expm1, tanh as c_tanh

cpdef update(s, p, double x_ref, double x, double xdot, double p_L, double dt)

cpdef double friction_along_reference(double z, double w, p)

@cython.locals(omega=cython.double, A_c=cython.double, m_c=cython.double, lead=cython.double,
               w=cython.double, decay=cython.double, z_b=cython.double, F_a=cython.double,
               p_a=cython.double, p_b=cython.double, k_p=cython.double, q=cython.double)
cpdef tuple feedforward(p, r, double x_ref, double z, double dt, double F_load=*,
                        double k_load=*)

cpdef double _volume(p, double x, double p_L)

cpdef double _branch(s, double v)

cpdef _restart_window(s, p, double x, double p_L)

@cython.locals(d=cython.double, applied=cython.double, branch=cython.double,
               span=cython.double, v_mean=cython.double, error=cython.double)
cpdef _learn(s, p, double x, double p_L, double dt)

@cython.locals(u_ff=cython.double, z_next=cython.double, F_f=cython.double, eps=cython.double,
               u_d=cython.double, phi_r=cython.double, v=cython.double, v_max=cython.double,
               F_meas=cython.double)
cpdef _update_reference_model(s, p, double x_ref, double x, double p_L, double dt)
