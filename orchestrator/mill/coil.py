"""Coils for the roll stand, as data: the strip, the mill's disturbances and the timeline.

A coil is a dict (:data:`COILS`): the stand parameters changed from :mod:`fmu_plant.stand`'s
defaults (``stand``), the electrode (``electrode``, a key of :data:`fmu_plant.electrodes.ELECTRODES`),
the thickness target before and after a change (``h_target``, ``h_change``, ``t_change``), the
strip speed timeline (``speed``: ``[(t, v), ...]``, linear between points, held after the last)
and where the steady-coil metrics start (``t_settle``). :data:`MODES` are the four ways of
running the stand that ``agc-cosim compare --scenario coil-...`` puts side by side.
"""
from __future__ import annotations

COILS = {
    "coil-30": {
        "description": "20 s of graphite anode at 30 m/min: +-2 % coating weight (4 m "
                       "wavelength), 1.5 um backup-roll eccentricity, 30 -> 45 m/min at 8-10 s, "
                       "2 um thinner target at 13 s",
        "electrode": "graphite",
        "stand": {"cw_amplitude": 0.02, "cw_wavelength": 4.0, "ecc_amplitude": 1.5e-6,
                  "roll_diameter": 0.5, "ecc_phase": 0.3, "springback": 0.01,
                  "gauge_distance": 1.0},
        "h_target": 124e-6, "h_change": 122e-6, "t_change": 13.0,
        "speed": [(0.0, 0.5), (8.0, 0.5), (10.0, 0.75)],
        "stop_time": 20.0, "step_size": 1e-3, "t_settle": 3.0,
    },
    "coil-nmc": {
        "description": "20 s of NMC cathode at 30 m/min: seeded random coating weight within "
                       "+-2 %, 1 um eccentricity, 2 um thinner target at 12 s",
        "electrode": "nmc",
        "stand": {"cw_amplitude": 0.02, "cw_wavelength": 4.0, "cw_seed": 7.0,
                  "ecc_amplitude": 1.0e-6, "roll_diameter": 0.5, "springback": 0.01,
                  "gauge_distance": 1.0},
        "h_target": 125e-6, "h_change": 123e-6, "t_change": 12.0,
        "speed": [(0.0, 0.5)],
        "stop_time": 20.0, "step_size": 1e-3, "t_settle": 3.0,
    },
}

#: mode -> what runs the cylinder: a gauge-controller mode over the PID, or the force loop
MODES = {
    "position": {"gauge_mode": 0.0},
    "gaugemeter": {"gauge_mode": 1.0},
    "monitor": {"gauge_mode": 2.0},
    "force": {"force": True},
}


def speed_at(coil: dict, t: float) -> float:
    """The strip speed [m/s] of ``coil`` at time ``t`` (linear between the points)."""
    points = coil["speed"]
    if t <= points[0][0]:
        return points[0][1]
    for (t0, v0), (t1, v1) in zip(points, points[1:]):
        if t < t1:
            return v0 + (v1 - v0) * (t - t0) / (t1 - t0)
    return points[-1][1]
