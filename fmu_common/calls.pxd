# Cython types for fmu_common/calls.py (an "augmenting .pxd": the .py stays plain Python and the
# fallback): the core's per-step state as C fields of CallState, and its per-step calls on them
# with C doubles. If a name below no longer matches calls.py, the module fails to compile and is
# bundled as Python with a warning from `agc-cosim build` (orchestrator/build/compile_core.py).
import cython

cdef class CallState:
    cdef public int mode
    cdef public bint ready, time_known, checks
    cdef public double time, carry
    cdef public dict values
    cdef public list names
    cdef public object inputs

cpdef do_step(slave, current_time, step_size)

@cython.locals(tolerance=cython.double, carried=cython.double)
cpdef advance(slave, CallState calls, double current_time, double step_size)

@cython.locals(calls=CallState, names=list, values=dict, result=list)
cpdef list get_real(slave, vrs)

@cython.locals(calls=CallState, store=dict, names=list, count=cython.Py_ssize_t,
               vr=cython.Py_ssize_t, low=cython.double, high=cython.double,
               number=cython.double, field=cython.bint)
cpdef set_real(slave, vrs, values)
