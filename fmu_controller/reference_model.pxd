# Cython types for fmu_controller/reference_model.py (an "augmenting .pxd": the .py stays plain
# Python and the fallback). Typed fully: the parameters and the prefilter's matrices as C
# doubles of a Parameters object, the law's variables as C doubles of a LawVariables record (the
# controller FMU's slave is one), copied into a Sample for a sample and back when it is kept;
# every helper a C function on them. Bit-exact with the .py (no cdivision, no fast-math, `**`
# as C pow: cpow). If a name below no longer matches reference_model.py, the module fails to
# compile and is bundled as Python with a warning from `agc-cosim build`
# (orchestrator/build/compile_core.py).
import cython
from libc.math cimport exp as c_exp, expm1 as c_expm1, log as c_log, tanh as c_tanh
from libc.math cimport isfinite as c_isfinite, copysign as c_copysign

cdef class LawVariables:
    cdef public double x_d, x_d_dot, x_d_ddot, x_d_dddot, v, v_last, x_last, p_L_last, dt_last
    cdef public double v_i, z_hat, u_ff, e, F_load_f, F_load_hat, theta1_hat, theta2_hat
    cdef public double theta3_hat, theta4_hat, u_delivered, win_count, win_volume, win_leak
    cdef public double win_v_sum, win_branch, win_span, F_load, k_load

cdef class Sample(LawVariables):
    cdef public double z_b, F_a

cdef class Parameters(dict):
    cdef readonly double ref_omega, v_max, A_c, m_c, V_t, beta_e, C_t, K_m, D_p
    cdef readonly double sigma0, sigma1, sigma2, F_c, F_s, v_s, stribeck_exponent
    cdef readonly double Kp, Ki, e0, omega_L, Gamma_u, learn_window, learn_dead_zone
    cdef readonly double sample_delay, sample_dt, lead
    cdef readonly double a00, a01, a02, a03, a10, a11, a12, a13, a20, a21, a22, a23
    cdef readonly double a30, a31, a32, a33, b0, b1, b2, b3
    cdef readonly double l00, l01, l02, l03, l10, l11, l12, l13, l20, l21, l22, l23
    cdef readonly double l30, l31, l32, l33, lb0, lb1, lb2, lb3
    cdef readonly Sample sample

cpdef Parameters parameters(p)

@cython.locals(lead=cython.double)
cdef void _discretise(Parameters P, double dt)

cdef double _row(double a0, double a1, double a2, double a3, double b, double r0, double r1,
                 double r2, double r3, double x_ref)

@cython.locals(r=cython.double, n=cython.double, factor=cython.double)
cdef double _stribeck_g(Parameters P, double w) except? -1.0

cdef double _friction_along(Parameters P, double z, double w) except? -1.0

cpdef double friction_along_reference(double z, double w, p) except? -1.0

@cython.locals(P=Parameters, u_ff=cython.double)
cpdef tuple feedforward(p, r, double x_ref, double z, double dt, double F_load=*,
                        double k_load=*)

@cython.locals(A_c=cython.double, m_c=cython.double, a0=cython.double, a1=cython.double,
               a2=cython.double, a3=cython.double, b0=cython.double, b1=cython.double,
               b2=cython.double, w=cython.double, decay=cython.double, z_b=cython.double,
               F_a=cython.double, p_a=cython.double, p_b=cython.double, k_p=cython.double,
               q=cython.double)
cdef double _feedforward(Parameters P, Sample S, double r0, double r1, double r2, double r3,
                         double x_ref, double z, double dt, double F_load,
                         double k_load) except? -1.0

cdef double _volume(Parameters P, double x, double p_L) except? -1.0

cdef double _branch(Sample S, double v) except? -2.0

cdef void _restart_window(Sample S, Parameters P, double x, double p_L)

@cython.locals(d=cython.double, applied=cython.double, branch=cython.double,
               span=cython.double, v_mean=cython.double, error=cython.double)
cdef void _learn(Sample S, Parameters P, s, double x, double p_L, double dt)

@cython.locals(P=Parameters, S=Sample, st=dict, F_load=cython.double, r0=cython.double,
               r1=cython.double, r2=cython.double, r3=cython.double, u_ff=cython.double,
               eps=cython.double, u_d=cython.double, phi_r=cython.double, v=cython.double,
               v_max=cython.double, F_meas=cython.double, theta1=cython.double,
               theta2=cython.double, theta3=cython.double, theta4=cython.double,
               dt_last=cython.double, F_load_f=cython.double, u_delivered=cython.double,
               win_volume=cython.double, win_branch=cython.double, kept=cython.bint,
               record=cython.bint, R=LawVariables, k_load=cython.double)
cpdef sample_update(s, p, double x_ref, double x, xdot, double p_L, double dt)

@cython.locals(total=cython.double)
cdef bint _finite(Sample S) except -1
cdef _not_finite(Sample S)
cdef bint _same(double a, double b)

cdef void _copy(LawVariables dst, LawVariables src)
cdef void _load(Sample S, dict st)
cdef void _store(Sample S, dict st)
