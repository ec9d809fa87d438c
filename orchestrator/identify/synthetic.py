"""A machine made of the co-simulation: a plant with unknown parameters, its commissioning logs
and a held-out closed-loop log, all made by the plant FMU with its realistic sensors.

What the benchmark (``benchmarks/bench_identify.py``) and the tests fit: :func:`draw_truth`
draws the plant a fit must find (each parameter within ``spread`` of nominal), :func:`logs`
runs the designed experiments on it (the plant FMU through the project's master, a noise seed
per log) and :func:`held_out` the loop scenario ``load-step`` (a 0.5 mm step, then a 200 kN
load step) with the adaptive controller, logged as a PLC would log it. The plant FMU has no load
cell: a loaded log's load column is the load applied, plus the bias ``load_bias`` [N] a load
cell would add (the fit's force offset must find its negative).
"""
from __future__ import annotations

import numpy as np

from orchestrator.identify import experiments, logs as logfiles

#: the parameters a commissioning fit determines, drawn by :func:`draw_truth`
UNKNOWN = ("b_r", "b_l", "m_r", "m_l", "F_c", "F_s", "v_s", "sigma2", "C_t", "beta_e", "m_c")


def draw_truth(seed: int, spread: float = 0.3, names=UNKNOWN) -> dict:
    """Each of ``names`` drawn uniformly within +-``spread`` of nominal (``F_s >= F_c`` kept)."""
    from fmu_plant import physics

    rng = np.random.default_rng(seed)
    while True:
        truth = {n: physics.DEFAULTS[n] * (1.0 + rng.uniform(-spread, spread)) for n in names}
        if not physics.validate_parameters({**physics.DEFAULTS, **truth}):
            return truth


def logs(fmu_dir, truth: dict, seed: int, names=experiments.DESIGNED,
         load_bias: float = 0.0) -> list:
    """The :class:`~.logs.Log` of each designed experiment ``names`` run on the plant
    ``truth`` (sensor seeds ``1000 seed + k``)."""
    out = []
    for k, name in enumerate(names):
        result = experiments.run(fmu_dir, name, {**truth, "sensor_seed": 1000 * seed + k})
        log = logfiles.from_result(result, name, name)
        if log.has_load and np.ptp(log.load) > 0:
            log.load = log.load + load_bias
        out.append(log)
    return out


def held_out(fmu_dir, truth: dict, seed: int, scenario: str = "load-step",
             controller: str = "adaptive"):
    """The closed loop ``scenario`` with ``controller`` on the plant ``truth`` (realistic
    sensors), as a log: ``controller.v`` of row ``k+1`` is the command over the step from
    ``t_k`` (``v_lag = 1``), the load the scenario's."""
    from orchestrator.experiment import scenario as scenarios
    from orchestrator.experiment.loop import loop_system

    chosen = scenarios.load(scenario)
    system = loop_system(fmu_dir, controller, {"plant": {**truth, "sensor_seed": 1000 * seed
                                                         + 99}}, None, sensors="realistic")
    result = chosen.with_inputs(chosen.run(system, progress=False))
    return logfiles.from_result(result, f"{scenario}-{controller}", None, v="controller.v",
                                v_lag=1)
