r"""Measurement model of the mill: the thickness gauge and the roll-force load cell.

Plain functions of floats, free of FMI; the stand FMU (``roll_stand_fmu.py``) publishes
``h_gauge_m`` and ``F_m`` through :func:`measure`. They are outputs of the stand, not an FMU of
their own, for the reason the plant's sensors are outputs of the plant: an FMU between the stand
and the gauge and force controllers would add one sample of delay in every Jacobi master.

Both sensors are a first-order lag of the true signal plus band-limited noise::

    y'  = (s - y) / tau                         the sensor's averaging (gauge) or bandwidth
    n   : Ornstein-Uhlenbeck, std sigma, correlation time tau   (white noise through the lag)
    out = Q(y + n, quantum),   Q(v, q) = q floor(v/q + 1/2)

* thickness gauge: ``s = h_gauge`` (the thickness under the gauge), ``tau = gauge_tau`` (its
  averaging time), ``sigma = gauge_noise`` (the std of its averaged reading), ``quantum =
  gauge_quantum`` (the resolution of its output);
* load cell: ``s = F``, ``tau = 1/(2 pi load_cell_bandwidth)``, ``sigma = load_cell_noise *
  load_cell_range`` (noise as a fraction of the range), no quantisation.

Both are stepped exactly for the held input, whatever the step::

    a = exp(-dt/tau):   y <- s + (y - s) a,   n <- n a + sigma sqrt(1 - a^2) N(0, 1)

so the noise's std is ``sigma`` and its spectrum that of the sensor for any communication step,
variable steps and micro steps included: a step of 1e-13 s moves neither the lag nor the noise
(``a = 1``), and no quantity is divided by the step. ``tau = 0`` (bandwidth 0 for the load cell)
is no lag: then the noise is white, one draw per sample, the idealisation of a sensor sampled at
the communication rate. The defaults are ideal: every noise 0 and no lag, ``h_gauge_m == h_gauge``
and ``F_m == F`` exactly.

The normals come from the plant sensors' counter-based generator
(:func:`fmu_plant.sensors.normal_pair` of ``(mill_sensor_seed, count)``), so the state is the
counter and the filter values, plain FMI variables: ``getFMUstate`` and serialisation restore the
sequence bit for bit, and a seed reproduces a run in any master.

Realistic values (:data:`SENSOR_SETS` ``["realistic"]``; assumed, in the range of what an
electrode calender line has):

* thickness gauge: inline X-ray, beta or laser-triangulation gauges of electrode lines resolve
  0.1 um and repeat to 0.1-0.3 um at averaging times of tens of milliseconds:
  ``gauge_noise = 0.2 um``, ``gauge_tau = 20 ms``, ``gauge_quantum = 0.1 um``;
* load cell: a strain-gauge (or magnetoelastic) roll-force cell of 1 MN range with 0.1 % of its
  range as noise, 1 kN, behind an amplifier of 100 Hz bandwidth.
"""
from __future__ import annotations

import math

from fmu_common.variables import Var, check_parameters
from fmu_plant.sensors import normal_pair

PARAMETERS = (
    Var("gauge_noise", "m", 0.0, "Std of the thickness gauge's averaged reading (0: ideal)",
        "nonnegative"),
    Var("gauge_tau", "s", 0.0, "Averaging time constant of the thickness gauge (0: none)",
        "nonnegative"),
    Var("gauge_quantum", "m", 0.0, "Resolution of the thickness gauge's output (0: none)",
        "nonnegative"),
    Var("load_cell_range", "N", 1.0e6, "Range of the roll-force load cell", "positive"),
    Var("load_cell_noise", "1", 0.0, "Noise std of the load cell as a fraction of its range "
        "(0: ideal)", "nonnegative"),
    Var("load_cell_bandwidth", "Hz", 0.0, "Bandwidth of the load cell and its amplifier "
        "(0: no lag)", "nonnegative"),
    Var("mill_sensor_seed", "1", 2.0, "Seed of the gauge's and the load cell's noise (an "
        "integer >= 0)", "nonnegative", 2.0 ** 53),
)

STATES = (
    Var("mill_sensor_count", "1", 0.0, "Samples drawn so far (the noise generator's counter)"),
    Var("gauge_lag", "m", 0.0, "The gauge's averaged thickness before its noise"),
    Var("gauge_noise_state", "m", 0.0, "The gauge's band-limited noise"),
    Var("load_lag", "N", 0.0, "The load cell's lagged force before its noise"),
    Var("load_noise_state", "N", 0.0, "The load cell's band-limited noise"),
)

OUTPUTS = (
    Var("h_gauge_m", "m", 0.0, "Thickness measured by the gauge (= h_gauge with an ideal "
        "gauge)"),
    Var("F_m", "N", 0.0, "Roll force measured by the load cell (= F with an ideal cell)"),
)

IDEAL = {spec.name: spec.start for spec in PARAMETERS}
#: Sensor sets by name (the module docstring gives the sources of "realistic")
SENSOR_SETS = {
    "ideal": dict(IDEAL),
    "realistic": dict(IDEAL, gauge_noise=0.2e-6, gauge_tau=0.02, gauge_quantum=0.1e-6,
                      load_cell_noise=1e-3, load_cell_bandwidth=100.0),
}


def validate(p) -> list[str]:
    """Each domain of :data:`PARAMETERS` and an integer seed."""
    errors = check_parameters(PARAMETERS, p)
    if not errors and p["mill_sensor_seed"] != int(p["mill_sensor_seed"]):
        errors.append(f"mill_sensor_seed = {p['mill_sensor_seed']!r} must be an integer")
    return errors


def _load_tau(p) -> float:
    bandwidth = p["load_cell_bandwidth"]
    return 1.0 / (2.0 * math.pi * bandwidth) if bandwidth > 0.0 else 0.0


def _quantise(y, q):
    return q * math.floor(y / q + 0.5) if q > 0.0 else y


def _noisy(p) -> bool:
    return p["gauge_noise"] > 0.0 or p["load_cell_noise"] > 0.0


def _lag(y, s, tau, dt):
    """One exact step of ``y' = (s - y)/tau`` with ``s`` held (no lag for ``tau = 0``);
    ``(new y, a)``."""
    if tau <= 0.0:
        return s, 0.0
    a = math.exp(-dt / tau)
    return s + (y - s) * a, a


def _noise(n, sigma, a, z):
    """One exact step of the band-limited noise (white for ``a = 0``)."""
    return n * a + sigma * math.sqrt(max(1.0 - a * a, 0.0)) * z


def reset(s, p, h_gauge, F) -> None:
    """At initialisation: the lags on the true values, each noise a draw of its stationary law."""
    s.mill_sensor_count = 0.0
    s.gauge_lag, s.load_lag = h_gauge, F
    s.gauge_noise_state = s.load_noise_state = 0.0
    if _noisy(p):
        z_h, z_F = normal_pair(p["mill_sensor_seed"], s.mill_sensor_count)
        s.mill_sensor_count += 1.0
        s.gauge_noise_state = p["gauge_noise"] * z_h
        s.load_noise_state = p["load_cell_noise"] * p["load_cell_range"] * z_F
    _publish(s, p)


def measure(s, p, h_gauge, F, dt) -> None:
    """The readings ``dt`` after the previous ones, the true ``h_gauge`` and ``F`` held over it.

    ``s`` holds :data:`STATES` and :data:`OUTPUTS`; ``p`` the values of :data:`PARAMETERS`.
    """
    s.gauge_lag, a_h = _lag(s.gauge_lag, h_gauge, p["gauge_tau"], dt)
    s.load_lag, a_F = _lag(s.load_lag, F, _load_tau(p), dt)
    if _noisy(p):
        z_h, z_F = normal_pair(p["mill_sensor_seed"], s.mill_sensor_count)
        s.mill_sensor_count += 1.0
        s.gauge_noise_state = _noise(s.gauge_noise_state, p["gauge_noise"], a_h, z_h)
        s.load_noise_state = _noise(s.load_noise_state,
                                    p["load_cell_noise"] * p["load_cell_range"], a_F, z_F)
    _publish(s, p)


def _publish(s, p) -> None:
    s.h_gauge_m = _quantise(s.gauge_lag + s.gauge_noise_state, p["gauge_quantum"])
    s.F_m = s.load_lag + s.load_noise_state
