"""The machine-code reference of ``bench_core.py``: the benchmark's closed loop in C (``limit_loop.c``).

:func:`build` compiles ``limit_loop.c`` with the C compiler Python was built with (``-O2
-ffp-contract=off -fno-fast-math``: the product's rounding, operation for operation) into a
shared library; :class:`LimitLoop` runs it through ctypes on the parameters of given model
modules (the FMUs' own, in ``bench_core``) and compares its trajectory with the product's
(:meth:`LimitLoop.compare`). One call of the library is one 3 s run, so ctypes costs nothing
measurable per step.
"""
from __future__ import annotations

import ctypes
import os
import shlex
import subprocess
import sysconfig
from pathlib import Path

import numpy as np

SOURCE = Path(__file__).resolve().with_name("limit_loop.c")
#: the plant_t and law_t fields of limit_loop.c, in their order (the parameters' names)
PLANT_ORDER = ("V_t", "A_c", "m_c", "C_t", "beta_e", "K_m", "D_p", "sigma0", "sigma1", "sigma2",
               "F_c", "F_s", "v_s", "stribeck_exponent", "m_r", "m_l", "b_r", "b_l",
               "max_substep")
LAW_ORDER = ("ref_omega", "v_max", "A_c", "m_c", "V_t", "beta_e", "C_t", "K_m", "D_p", "sigma0",
             "sigma1", "sigma2", "F_c", "F_s", "v_s", "stribeck_exponent", "m_r", "m_l", "b_r",
             "b_l", "Kp", "Ki", "e0", "omega_L", "Gamma_u", "learn_window", "learn_dead_zone",
             "proj_ratio", "sample_delay")
#: the columns run_loop writes, by the names of orchestrator.experiment.direct's result
COLUMNS = ("time", "x", "xdot", "p_L", "z", "F_f", "u", "v", "x_d", "e", "z_hat", "sigma0_hat",
           "sigma1_hat", "sigma2_hat", "beta_hat", "alpha2_hat", "alpha3_hat", "D_hat",
           "theta1_hat", "theta2_hat", "theta3_hat", "theta4_hat", "F_load_hat", "u_delivered",
           "u_ff")
FLAGS = ["-O2", "-ffp-contract=off", "-fno-fast-math", "-shared", "-fPIC"]


def build(out: Path) -> Path:
    """Compile ``limit_loop.c`` into ``out``; the shared library's path."""
    compiler = shlex.split(os.environ.get("CC") or sysconfig.get_config_var("CC") or "cc")
    library = Path(out) / "limit_loop.so"
    subprocess.run(compiler + FLAGS + ["-o", str(library), str(SOURCE), "-lm"], check=True,
                   capture_output=True, text=True)
    return library


class LimitLoop:
    """``run()``: the 3 s loop of ``bench_core`` in machine code, on the defaults of the model
    modules ``physics`` and ``law`` (``fmu_plant.physics``, ``fmu_controller.adaptive``), the
    prefilter matrices from ``law``'s prefilter (scipy's ``expm`` in the product)."""

    def __init__(self, library: Path, physics, law, x_ref: float, dt: float = 1e-3,
                 t_end: float = 3.0):
        from fmu_common.variables import defaults

        self.lib = ctypes.CDLL(str(library))
        double_p = ctypes.POINTER(ctypes.c_double)
        self.lib.run_loop.restype = ctypes.c_long
        self.lib.run_loop.argtypes = [double_p] * 6 + [ctypes.c_double] * 3 + [ctypes.c_long,
                                                                                double_p]
        plant, gains = dict(physics.DEFAULTS), defaults(law.PARAMETERS)
        if gains["state_feedback"] or gains["sample_delay"] <= 0.0:
            raise ValueError("the reference is the default law (state_feedback = 0, a lead)")
        omega = gains["ref_omega"]
        lead = law.prefilter.discretize(omega, gains["sample_delay"] * dt)
        step = law.prefilter.discretize(omega, dt)
        self.arrays = [np.array([plant[n] for n in PLANT_ORDER]),
                       np.array([gains[n] for n in LAW_ORDER]),
                       np.array(lead[0]).ravel(), np.array(lead[1]),
                       np.array(step[0]).ravel(), np.array(step[1])]
        self.pointers = [a.ctypes.data_as(double_p) for a in self.arrays]
        self.n = int(round(t_end / dt)) + 1
        self.out = np.zeros((self.n, len(COLUMNS)))
        self.args = (*self.pointers, x_ref, 0.0, dt, self.n, self.out.ctypes.data_as(double_p))

    def run(self) -> np.ndarray:
        refused = self.lib.run_loop(*self.args)
        if refused >= 0:
            raise RuntimeError(f"the reference refused the plant step of row {refused}")
        return self.out

    def compare(self, result: dict) -> tuple[float, bool]:
        """``(largest difference relative to each column's largest magnitude, equal to the last
        bit)`` of the reference against ``result`` (columns by name: a direct-loop result)."""
        worst, same = 0.0, True
        for i, name in enumerate(COLUMNS):
            mine, theirs = self.out[:, i], np.asarray(result[name])
            scale = max(float(np.max(np.abs(theirs))), 1e-300)
            worst = max(worst, float(np.max(np.abs(mine - theirs))) / scale)
            same = same and bool(np.array_equal(mine, theirs))
        return worst, same
