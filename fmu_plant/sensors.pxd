# Cython types for fmu_plant/sensors.py (an "augmenting .pxd": the .py stays plain Python and
# the fallback): the plant FMU's variables as C fields of a MeasuredPlant record (the slave is
# one; it extends physics.pxd's PlantVariables), the measurement model's parameters as C fields
# of Sensors, and its sample,
# measure(), which the plant FMU calls at every step. _quantise stays Python: its math.floor
# raises on a non-finite reading as the pure core does (the step is then refused, state kept).
# If a name below no longer matches sensors.py, the module fails to compile and is bundled as
# Python with a warning from `agc-cosim build` (orchestrator/build/compile_core.py).
import cython
from fmu_plant.physics cimport Plant, PlantVariables, commit, integrate

cdef class MeasuredPlant(PlantVariables):
    cdef public double x_m, xdot_m, p_L_m, sensor_count, x_enc_last, sensor_age
    cdef public double x_m_d1, x_m_d2, xdot_m_d1, xdot_m_d2, p_L_m_d1, p_L_m_d2

cdef class Sensors:
    cdef public double x_quantum, x_noise, p_L_noise, p_L_quantum, delay, seed
    cdef public bint ideal, noisy

    @cython.locals(interval=cython.double)
    cpdef measure(self, s, double x, double xdot, double p_L, double dt)

cpdef Sensors sensors_of(p)
@cython.locals(R=MeasuredPlant)
cpdef _publish(s, double delay, double x, double xdot, double p_L)

@cython.locals(P=Plant, S=Sensors)
cpdef measured_step(s, current_time, double step_size)
