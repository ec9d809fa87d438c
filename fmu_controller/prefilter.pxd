# Cython types for fmu_controller/prefilter.py (an "augmenting .pxd": the .py stays plain Python
# and the fallback). The filter's step runs three times a sample in the adaptive law: its
# products and sums on C doubles, in the .py's order (no contraction: bit-exact). If a name
# below no longer matches prefilter.py, the module fails to compile and is bundled as Python
# with a warning from `agc-cosim build` (orchestrator/compile_core.py): update this file then.
import cython

@cython.locals(r0=cython.double, r1=cython.double, r2=cython.double, r3=cython.double,
               a00=cython.double, a01=cython.double, a02=cython.double, a03=cython.double,
               a10=cython.double, a11=cython.double, a12=cython.double, a13=cython.double,
               a20=cython.double, a21=cython.double, a22=cython.double, a23=cython.double,
               a30=cython.double, a31=cython.double, a32=cython.double, a33=cython.double,
               b0=cython.double, b1=cython.double, b2=cython.double, b3=cython.double)
cpdef tuple step(r, double x_ref, double omega, double dt)

cpdef tuple load(s)

cpdef store(s, r)

cpdef advance(s, double x_ref, double omega, double dt)
