# Cython types for fmu_controller/adaptive.py (an "augmenting .pxd": the .py stays plain Python
# and the fallback). Typed: the sample update(), which dispatches to the full-state law
# (adaptive_full_state.pxd) or to the default path (reference_model.pxd, where the per-sample
# work is typed fully); each module compiles (or falls back) on its own. If a name below no
# longer matches adaptive.py, the module fails to compile and is bundled as Python with a
# warning from `agc-cosim build` (orchestrator/build/compile_core.py): update this file then.
cpdef update(s, p, double x_ref, double x, double xdot, double p_L, double dt)
