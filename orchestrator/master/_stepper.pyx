# cython: language_level=3, boundscheck=False, wraparound=False, initializedcheck=False
"""The master's stepping loop in C: :mod:`orchestrator.master.stepping` runs the steps between two
events here when this extension was built (``pip install`` compiles it when it can), else its
Python loop, which does the same calls in the same order and is the reference that
``tests/test_stepping.py`` holds this one to, bit for bit.

Per step and component, in coupling order: the connected inputs are copied from the recording
into the component's input buffer (from row ``k``, or ``k + 1`` for a source that stepped
earlier in a Gauss-Seidel step; in Jacobi every component's buffer is filled first), one
``SetReal``, one ``DoStep``, one ``GetReal`` straight into row ``k + 1``. The calls go through
the FMU's own function pointers, which is what saves the time: no ctypes conversion of the
arguments, no Python between them.

The GIL: a component flagged ``hold_gil`` (a pythonfmu FMU, whose binary takes the GIL in every
call from the calling thread) is called with it held, which saves the binary a release and a
re-take per call; every other FMU is called with the GIL released, as ctypes calls it, so that
an FMU whose own threads call back into Python (its logger) cannot deadlock.
"""
from cpython.exc cimport PyErr_Clear, PyErr_Occurred
from libc.stdint cimport uintptr_t
from libc.stdlib cimport calloc, free

# FMI 2: fmi2SetReal/fmi2GetReal(c, vr, nvr, value), fmi2DoStep(c, t, h, noSetFMUStatePrior)
ctypedef int (*io2_t)(void*, const unsigned int*, size_t, double*) noexcept nogil
ctypedef int (*step2_t)(void*, double, double, int) noexcept nogil
# FMI 3: fmi3SetFloat64/fmi3GetFloat64(instance, vr, nvr, values, nValues), fmi3DoStep(instance,
# t, h, noSetFMUStatePriorToCurrentPoint, *eventHandlingNeeded, *terminateSimulation,
# *earlyReturn, *lastSuccessfulTime)
ctypedef unsigned char fmi3_bool  # C99 bool, one byte
ctypedef int (*io3_t)(void*, const unsigned int*, size_t, double*, size_t) noexcept nogil
ctypedef int (*step3_t)(void*, double, double, fmi3_bool, fmi3_bool*, fmi3_bool*, fmi3_bool*,
                        double*) noexcept nogil

cdef enum:  # what failed, the third field of run()'s result
    SET_REAL = 0
    DO_STEP = 1
    GET_REAL = 2


cdef struct Unit:
    void* c
    int fmi3
    int hold_gil
    void* set_real
    void* do_step
    void* get_real
    unsigned int* in_vr
    size_t n_in
    double* in_buf
    Py_ssize_t n_links
    Py_ssize_t* link_j   # input buffer index
    Py_ssize_t* link_src # offset in the recording from the start of row k
    unsigned int* out_vr
    size_t n_out
    Py_ssize_t out_off   # column of the first output
    fmi3_bool flags[3]   # FMI 3 doStep's eventHandlingNeeded, terminateSimulation, earlyReturn
    double last_time     # FMI 3 doStep's lastSuccessfulTime


cdef inline int set_inputs(Unit* u) noexcept nogil:
    if u.fmi3:
        return (<io3_t>u.set_real)(u.c, u.in_vr, u.n_in, u.in_buf, u.n_in)
    return (<io2_t>u.set_real)(u.c, u.in_vr, u.n_in, u.in_buf)


cdef inline int step(Unit* u, double t, double h) noexcept nogil:
    if u.fmi3:
        return (<step3_t>u.do_step)(u.c, t, h, 1, &u.flags[0], &u.flags[1], &u.flags[2],
                                    &u.last_time)
    return (<step2_t>u.do_step)(u.c, t, h, 1)


cdef inline int get_outputs(Unit* u, double* into) noexcept nogil:
    if u.fmi3:
        return (<io3_t>u.get_real)(u.c, u.out_vr, u.n_out, into, u.n_out)
    return (<io2_t>u.get_real)(u.c, u.out_vr, u.n_out, into)


cdef inline int call(Unit* u, int which, double t, double h, double* into) noexcept nogil:
    if which == SET_REAL:
        return set_inputs(u)
    if which == DO_STEP:
        return step(u, t, h)
    return get_outputs(u, into)


cdef class Stepper:
    """The components of one run, in coupling order, over the recording at address ``data``
    (``rows x width`` doubles, C order, column 0 the time).

    Each unit is ``(component, fmi3, hold_gil, set_real, do_step, get_real, in_vr, n_in,
    in_buf, links, out_vr, n_out, out_column)``: addresses as integers (the FMU's functions, its
    value reference and input arrays; ``keep`` holds the objects that own them, for the life of
    this object), ``links`` a list of ``(buffer index, source column, source row offset 0 or
    1)``. A call that returns Error or worse, or leaves a Python exception set (a pythonfmu
    binary clears its own: never seen), ends :meth:`run` at that call.
    """
    cdef Unit* units
    cdef Py_ssize_t n_units
    cdef double* data
    cdef Py_ssize_t width
    cdef Py_ssize_t rows
    cdef double h
    cdef bint jacobi
    cdef object keep

    def __cinit__(self, units, uintptr_t data, Py_ssize_t rows, Py_ssize_t width, double h,
                  bint jacobi, keep=None):
        cdef Py_ssize_t i, j
        cdef Unit* u
        self.keep = keep
        self.n_units = len(units)
        self.units = <Unit*>calloc(max(self.n_units, 1), sizeof(Unit))
        if self.units == NULL:
            raise MemoryError()
        self.data, self.rows, self.width, self.h, self.jacobi = <double*>data, rows, width, h, jacobi
        for i, spec in enumerate(units):
            (component, fmi3, hold_gil, set_real, do_step, get_real, in_vr, n_in, in_buf, links,
             out_vr, n_out, out_column) = spec
            u = &self.units[i]
            u.c = <void*><uintptr_t>component
            u.fmi3, u.hold_gil = fmi3, hold_gil
            u.set_real = <void*><uintptr_t>set_real
            u.do_step = <void*><uintptr_t>do_step
            u.get_real = <void*><uintptr_t>get_real
            u.in_vr, u.n_in, u.in_buf = <unsigned int*><uintptr_t>in_vr, n_in, <double*><uintptr_t>in_buf
            if n_out and not (1 <= out_column and out_column + n_out <= width):
                raise ValueError(f"outputs at columns {out_column}.. outside the {width} columns")
            u.out_vr, u.n_out, u.out_off = <unsigned int*><uintptr_t>out_vr, n_out, out_column
            u.link_j = <Py_ssize_t*>calloc(max(len(links), 1), sizeof(Py_ssize_t))
            u.link_src = <Py_ssize_t*>calloc(max(len(links), 1), sizeof(Py_ssize_t))
            if u.link_j == NULL or u.link_src == NULL:
                raise MemoryError()
            u.n_links = len(links)
            for j, (index, column, later_row) in enumerate(links):
                if not (0 <= column < width and 0 <= index < max(n_in, 1)):
                    raise ValueError(f"link {(index, column)} outside the buffers")
                u.link_j[j] = index
                u.link_src[j] = column + (width if later_row else 0)

    def __dealloc__(self):
        cdef Py_ssize_t i
        if self.units != NULL:
            for i in range(self.n_units):
                free(self.units[i].link_j)
                free(self.units[i].link_src)
            free(self.units)

    def run(self, Py_ssize_t k0, Py_ssize_t k1):
        """Steps ``k0`` to ``k1 - 1``: ``None``, or ``(k, unit, call, status)`` of the first
        call that returned Error or worse (``call``: SET_REAL, DO_STEP or GET_REAL)."""
        cdef Py_ssize_t k, i, j
        cdef int which, status
        cdef Unit* u
        cdef double* row
        cdef double t
        if not (0 <= k0 <= k1 < self.rows):
            raise ValueError(f"steps {k0}..{k1} outside the recording of {self.rows} rows")
        for k in range(k0, k1):
            row = self.data + k * self.width
            t = row[0]
            if self.jacobi:  # every input from the outputs at t_k, before anyone steps
                for i in range(self.n_units):
                    u = &self.units[i]
                    for j in range(u.n_links):
                        u.in_buf[u.link_j[j]] = row[u.link_src[j]]
            for i in range(self.n_units):
                u = &self.units[i]
                if not self.jacobi:
                    for j in range(u.n_links):
                        u.in_buf[u.link_j[j]] = row[u.link_src[j]]
                for which in range(3):
                    if (which == SET_REAL and not u.n_in) or (which == GET_REAL and not u.n_out):
                        continue
                    if u.hold_gil:
                        status = call(u, which, t, self.h, row + self.width + u.out_off)
                    else:
                        with nogil:
                            status = call(u, which, t, self.h, row + self.width + u.out_off)
                    if PyErr_Occurred() != NULL:  # the FMU's log says what it was
                        PyErr_Clear()
                        status = max(status, 3)  # fmi2Error
                    if status > 1:
                        return k, i, which, status
        return None
