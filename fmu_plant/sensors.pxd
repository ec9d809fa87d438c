# Cython types for fmu_plant/sensors.py (an "augmenting .pxd": the .py stays plain Python and
# the fallback): the measurement model's parameters as C fields of Sensors, and its sample,
# measure(), which the plant FMU calls at every step. _quantise stays Python: its math.floor
# raises on a non-finite reading as the pure core does (the step is then refused, state kept).
# If a name below no longer matches sensors.py, the module fails to compile and is bundled as
# Python with a warning from `agc-cosim build` (orchestrator/build/compile_core.py).
import cython

cdef class Sensors:
    cdef public double x_quantum, x_noise, p_L_noise, p_L_quantum, delay, seed
    cdef public bint ideal, noisy

    @cython.locals(interval=cython.double)
    cpdef measure(self, s, double x, double xdot, double p_L, double dt)

cpdef Sensors sensors_of(p)
cpdef _publish(s, double delay, x, xdot, p_L)
