r"""Measurement model of the AGC loop: position encoder, velocity from it, pressure transducer.

Plain functions of floats, free of FMI. The plant FMU publishes ``x_m``, ``xdot_m``, ``p_L_m``
through :func:`measure`; :mod:`orchestrator.experiment.direct` calls the same functions, so both loops see
the same samples bit for bit. Every sample ``k`` (0 at initialisation, then one per
communication step)::

    x_m(k)    = Q(x(k) + n_x(k), x_quantum)           encoder: noise, then quantisation
    xdot_m(k) = (x_m(k) - x_m(k-1)) / dt               the encoder's difference quotient
                (the true xdot when the encoder is ideal: x_quantum = x_noise = 0)
    p_L_m(k)  = Q(p_L(k) + n_p(k), p_L_quantum)        transducer: noise, then ADC step
    Q(y, q)   = q * floor(y/q + 1/2)                   (Q(y, 0) = y)

and the outputs are the raw sample ``sensor_delay`` samples earlier (0, 1 or 2; before the
first samples: the initial one). ``n_x``, ``n_p`` are independent standard normals times
``x_noise``, ``p_L_noise``, drawn from a counter-based generator: :func:`normal_pair` of
``(sensor_seed, k)``, a SplitMix64 hash of the two (Steele, Lea, Flood, "Fast splittable
pseudorandom number generators", OOPSLA 2014) and a Box-Muller transform. Its whole state is the
sample counter ``sensor_count`` and the delay line (:data:`STATES`), plain FMI variables, so
``getFMUstate``/``setFMUstate`` and serialisation restore the sequence bit for bit, and two
instances with the same seed give the same noise.

Ideal sensors are the defaults (every noise and quantum 0): then ``x_m == x``, ``xdot_m ==
xdot`` and ``p_L_m == p_L`` exactly (no arithmetic is applied to them), at every communication
point.

Any step size. The model above is a sampler, and a host decides where its samples are: a
variable-step master, or one that sums ``t + h`` and ends a run with a remainder step
(OMSimulator ends 3 s at 1 ms with a step of 2.2e-13 s), puts two communication points closer
than any sensor samples. Taken literally, the difference quotient over such a step is the
encoder's noise and quantum divided by it: one 0.1 um count over 2.2e-13 s is 4.6e5 m/s, and a
fresh noise draw at every point makes the noise per second grow without bound as the steps
shrink. So a sample needs :data:`MIN_INTERVAL` (10 us) since the last one: a communication
point closer than that takes none (outputs, delay line and noise counter hold; the time is kept
in ``sensor_age``), and the next sample's quotient is over the whole time since the last,
``xdot_m(k) = (x_m(k) - x_m(k-1)) / (t_k - t_k-1)`` with ``t_k - t_k-1 >= MIN_INTERVAL``. The
quotient's noise is then at most ``(x_quantum + 2 * 8.6 x_noise) / MIN_INTERVAL`` (0.1 m/s at
the realistic set; 8.6 sigma is the largest normal the Box-Muller transform below gives),
whatever the host does; any step of at least ``MIN_INTERVAL`` (1 ms, 0.5 ms, a variable step)
samples as before, bit for bit. Holding rather than differentiating over a fixed window keeps
the sensor's state to one reading, as a real encoder interface has (a new position per sampling
cycle). Ideal sensors never hold: they are exact at every point. Steps below 1e-9 s never reach
the model at all (``fmu_common.core.MIN_STEP``).

Realistic values (:data:`SENSOR_SETS` ``["realistic"]``; each at the coarse end of what a mill's
AGC has):

* Position: absolute linear encoders built into AGC cylinders resolve 0.1 um or finer
  (e.g. Heidenhain LC 100 / LC 400 series, 0.1 um down to 1 nm measuring step; Temposonics
  magnetostrictive R-series, 0.1 um... 1 um resolution). ``x_quantum = 0.1 um`` and an
  interpolation / electrical noise of ``x_noise = 0.05 um`` (half a quantum, so the reading
  dithers between neighbouring counts at rest, the worse case for a difference quotient).
* Velocity: a drive has no velocity sensor on the ram; ``xdot_m`` is the encoder difference:
  one count per 1 ms sample is 0.1 mm/s of velocity noise.
* Pressure: industrial transducers of a 40 MPa (400 bar) range have 0.05-0.1 % of full scale
  accuracy (e.g. Hydac HDA 4000, Parker SCP, WIKA S-20: <= 0.1 %, 0.05 % best-fit straight line);
  ``p_L_noise = 40 kPa`` (0.1 % of 40 MPa, per sample, white: worse than their real noise,
  which is below their accuracy), ``p_L_quantum = 0``. ``p_L`` is the difference of the two
  chamber transducers; taking both at 0.1 % and uncorrelated would add a factor sqrt(2), which
  the 0.1 % figure covers for the 0.05 % sensors.
* Extra delay: ``sensor_delay = 0`` (a fieldbus sample of delay is available as 1).
"""
from __future__ import annotations

import math

from fmu_common.variables import Var, check_parameters
from fmu_plant.physics import PlantVariables, commit, integrate

PARAMETERS = (
    Var("x_quantum", "m", 0.0, "Position encoder resolution (0: ideal, no quantisation)",
        "nonnegative"),
    Var("x_noise", "m", 0.0, "Standard deviation of the encoder noise before quantisation",
        "nonnegative"),
    Var("p_L_noise", "Pa", 0.0, "Standard deviation of the load-pressure measurement noise",
        "nonnegative"),
    Var("p_L_quantum", "Pa", 0.0, "Pressure ADC step (0: none)", "nonnegative"),
    Var("sensor_delay", "1", 0.0, "Extra samples of measurement delay: 0, 1 or 2",
        "nonnegative"),
    Var("sensor_seed", "1", 1.0, "Seed of the measurement noise (an integer >= 0)",
        "nonnegative", 2.0 ** 53),
)

STATES = (
    Var("sensor_count", "1", 0.0, "Samples drawn so far (the noise generator's counter)"),
    Var("x_enc_last", "m", 0.0, "Encoder reading of the previous sample"),
    Var("x_m_d1", "m", 0.0, "Raw position sample one sample back (delay line)"),
    Var("x_m_d2", "m", 0.0, "Raw position sample two samples back (delay line)"),
    Var("xdot_m_d1", "m/s", 0.0, "Raw velocity sample one sample back (delay line)"),
    Var("xdot_m_d2", "m/s", 0.0, "Raw velocity sample two samples back (delay line)"),
    Var("p_L_m_d1", "Pa", 0.0, "Raw pressure sample one sample back (delay line)"),
    Var("p_L_m_d2", "Pa", 0.0, "Raw pressure sample two samples back (delay line)"),
    Var("sensor_age", "s", 0.0, "Time since the last sample (non-ideal sensors)"),
)

OUTPUTS = (
    Var("x_m", "m", 0.0, "Measured piston displacement (encoder; = x with ideal sensors)"),
    Var("xdot_m", "m/s", 0.0, "Measured piston velocity: difference quotient of the encoder "
                              "(= xdot with an ideal encoder)"),
    Var("p_L_m", "Pa", 0.0, "Measured load pressure (= p_L with ideal sensors)"),
)


class MeasuredPlant(PlantVariables):
    """The plant FMU's variables as fields of one record (C doubles when compiled:
    ``sensors.pxd``): the plant's (:class:`fmu_plant.physics.PlantVariables`) and the
    measurement's (:data:`STATES`, :data:`OUTPUTS`). The plant FMU's slave derives from it
    (:class:`fmu_plant.plant_slave.PlantSlave`); its parameters stay in the instance
    dictionary. No ``__init__``, as :class:`~fmu_plant.physics.PlantVariables`."""


#: The class a container of the plant's and the sensors' variables may derive from (their C
#: fields, compiled), as the plant FMU's slave does.
RECORD = MeasuredPlant


#: Shortest time between two samples of non-ideal sensors [s]: a communication point closer to
#: the last sample holds it (module docstring). A constant of the measurement model, not a
#: parameter: 1000 times below the 1 ms the loop is made for, so no usual step is affected.
MIN_INTERVAL = 1e-5

IDEAL = {spec.name: spec.start for spec in PARAMETERS}
#: Sensor sets by name (see the module docstring for the sources of "realistic").
SENSOR_SETS = {
    "ideal": dict(IDEAL),
    "realistic": dict(IDEAL, x_quantum=1e-7, x_noise=5e-8, p_L_noise=4e4),
}

_MASK = (1 << 64) - 1


def _splitmix64(value: int) -> int:
    z = (value + 0x9E3779B97F4A7C15) & _MASK
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & _MASK
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & _MASK
    return z ^ (z >> 31)


def normal_pair(seed: float, count: float):
    """Two independent standard normals for sample ``count`` of the stream ``seed``."""
    h1 = _splitmix64((int(seed) << 32) ^ (2 * int(count)))
    h2 = _splitmix64(h1 ^ (2 * int(count) + 1))
    u1 = ((h1 >> 11) + 1.0) * 2.0 ** -53          # (0, 1]: log is finite
    u2 = (h2 >> 11) * 2.0 ** -53
    r = math.sqrt(-2.0 * math.log(u1))
    return r * math.cos(2.0 * math.pi * u2), r * math.sin(2.0 * math.pi * u2)


def validate(p) -> list[str]:
    """Each domain of :data:`PARAMETERS`, ``sensor_delay`` in {0, 1, 2}, an integer seed."""
    errors = check_parameters(PARAMETERS, p)
    if errors:
        return errors
    if p["sensor_delay"] not in (0.0, 1.0, 2.0):
        errors.append(f"sensor_delay = {p['sensor_delay']!r} must be 0, 1 or 2 samples")
    if p["sensor_seed"] != int(p["sensor_seed"]):
        errors.append(f"sensor_seed = {p['sensor_seed']!r} must be an integer")
    return errors


def is_ideal(p) -> bool:
    return not (p["x_quantum"] or p["x_noise"] or p["p_L_noise"] or p["p_L_quantum"])


class Sensors:
    """The measurement model of one parameter set: its parameters as attributes (C fields when
    compiled: ``sensors.pxd``) and :meth:`measure`. Build one per parameter set
    (``Sensors(params)``: the plant FMU does at initialisation); :func:`measure` builds one
    itself from a plain mapping."""

    def __init__(self, p):
        self.x_quantum, self.x_noise = p["x_quantum"], p["x_noise"]
        self.p_L_noise, self.p_L_quantum = p["p_L_noise"], p["p_L_quantum"]
        self.delay, self.seed = p["sensor_delay"], p["sensor_seed"]
        self.ideal = is_ideal(p)
        self.noisy = bool(self.x_noise or self.p_L_noise)

    def measure(self, s, x, xdot, p_L, dt):
        """:func:`measure` with these parameters."""
        if self.ideal:
            _publish(s, self.delay, x, xdot, p_L)
            return None
        take, interval = due(s.sensor_age, dt, MIN_INTERVAL)
        if not take:
            s.sensor_age = interval
            return None
        x_enc, p_meas = _reading(self, s.sensor_count, x, p_L)
        if self.x_quantum or self.x_noise:
            xdot = (x_enc - s.x_enc_last) / interval
        for name, value in (("x_m", x_enc), ("xdot_m", xdot), ("p_L_m", p_meas)):
            if not math.isfinite(value):
                return f"produced {name} = {value!r}"
        s.sensor_count += 1.0
        s.sensor_age = 0.0
        s.x_enc_last = x_enc
        _publish(s, self.delay, x_enc, xdot, p_meas)
        return None


def measured_step(s, current_time, step_size):
    """The plant FMU's step (bound as ``AgcPlant.step``) on its slave ``s``, all or nothing:
    the physics' step on its :class:`~fmu_plant.physics.Plant` ``s.params``
    (:func:`fmu_plant.physics.integrate`, nothing written), the sample of the new state by its
    sensors ``s._sensors`` (:meth:`Sensors.measure`, written only when finite), then the state
    written (:func:`fmu_plant.physics.commit`); a refusal at either leaves every variable as it
    was. One compiled function whose calls are C calls (no Python call with boxed arguments),
    bound as the method; a container other than the slave needs ``params`` and ``_sensors``
    too."""
    P = s.params
    refusal = integrate(s, step_size, P)
    if refusal is None:
        S = s._sensors
        refusal = S.measure(s, P.end_x, P.end_xdot, P.end_p_L, step_size)
    if refusal is None:
        commit(s, P)
    return refusal


def sensors_of(p) -> Sensors:
    """``p`` as :class:`Sensors` (itself when it is one)."""
    return p if type(p) is Sensors else Sensors(p)


def _quantise(y, q):
    return q * math.floor(y / q + 0.5) if q > 0.0 else y


def _reading(S, count, x, p_L):
    """Encoder and transducer readings of sample ``count`` (its noise drawn) with the
    :class:`Sensors` ``S``: nothing written."""
    if S.noisy:
        n_x, n_p = normal_pair(S.seed, count)
        x, p_L = x + S.x_noise * n_x, p_L + S.p_L_noise * n_p
    return _quantise(x, S.x_quantum), _quantise(p_L, S.p_L_quantum)


def _publish(s, delay, x, xdot, p_L):
    """Push the raw sample ``(x, xdot, p_L)`` into the delay line of ``delay`` samples; outputs
    the delayed one."""
    if delay == 0.0:
        if isinstance(s, MeasuredPlant):  # the FMU's slave: its outputs in C
            R = s
            R.x_m, R.xdot_m, R.p_L_m = x, xdot, p_L
        else:
            s.x_m, s.xdot_m, s.p_L_m = x, xdot, p_L
        return
    out = (s.x_m_d1, s.xdot_m_d1, s.p_L_m_d1) if delay == 1.0 else \
        (s.x_m_d2, s.xdot_m_d2, s.p_L_m_d2)
    s.x_m_d2, s.xdot_m_d2, s.p_L_m_d2 = s.x_m_d1, s.xdot_m_d1, s.p_L_m_d1
    s.x_m_d1, s.xdot_m_d1, s.p_L_m_d1 = x, xdot, p_L
    s.x_m, s.xdot_m, s.p_L_m = out


def reset(s, p, x, xdot, p_L) -> None:
    """Sample 0 (at initialisation): the delay line filled with it, velocity the true one."""
    S = sensors_of(p)
    s.sensor_count = 0.0
    s.sensor_age = 0.0
    if not S.ideal:
        x, p_L = _reading(S, 0.0, x, p_L)
        s.sensor_count = 1.0
        s.x_enc_last = x        # no previous reading: the velocity the plant starts at
    s.x_m_d1, s.xdot_m_d1, s.p_L_m_d1 = x, xdot, p_L
    s.x_m_d2, s.xdot_m_d2, s.p_L_m_d2 = x, xdot, p_L
    s.x_m, s.xdot_m, s.p_L_m = x, xdot, p_L


def due(age: float, dt: float, min_interval: float):
    """``(take, age)`` of a sampled measurement ``age`` after its last sample, at a communication
    point ``dt`` later: a sample is taken when the time since the last one reaches
    ``min_interval`` (``age`` is then the interval it spans), else the reading holds and the
    time adds up. The rule of every sampled sensor of the FMUs (module docstring)."""
    age += dt
    return age >= min_interval, age


def measure(s, p, x, xdot, p_L, dt):
    """The next sample, ``dt`` after the previous communication point: sets ``s.x_m``,
    ``s.xdot_m``, ``s.p_L_m`` (held when it comes sooner than :data:`MIN_INTERVAL` after the
    last sample of non-ideal sensors: module docstring).

    ``s`` holds :data:`STATES` and :data:`OUTPUTS`; ``p`` the values of :data:`PARAMETERS` (or
    a :class:`Sensors` built from them). All or nothing: with finite ``x``, ``xdot``, ``p_L``
    the ideal sensors copy them; a non-ideal sample is computed before anything is written, and
    a reading that is not finite (or an exception) leaves ``s`` as it was. Returns why
    (``"produced x_m = inf"``) or None.
    """
    return sensors_of(p).measure(s, x, xdot, p_L, dt)
