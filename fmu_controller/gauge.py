r"""Gauge control for fixed-gap rolling: gaugemeter AGC, monitor AGC with a Smith predictor.

Writes ``x_ref`` of the position controller. Three modes (``mode``):

0. **position only** (set-up): ``x_ref = x_setup + (h_ref - h_setup) / G``, the set-up
   calculation of the pass (``x_setup``, ``h_setup`` and the sensitivity ``G = dh/dx < 0`` at
   the set-up point, from :func:`fmu_plant.stand.setup_point` on the nominal strip). A target
   change moves the gap by the set-up model; nothing reacts to the strip.
1. **gaugemeter AGC**: the thickness in the gap is estimated now, from the measured piston
   position and roll force and the mill's stretch (BISRA gaugemeter)::

       h_gm = gap_offset_model - x + F_m / M_model

   and an integral loop drives it to the target, ``x_agc' = Ki_gm (h_est - h_ref) / (-G)``,
   ``x_ref = x_setup + x_agc`` (``x_agc`` starts at the set-up step of the initial target).
   Dividing by ``-G`` makes the loop gain ``Ki_gm`` [1/s] whatever the strip stiffness.
   ``Ki_gm`` = 12 1/s sits well inside the position loop (PID crossover about 67 1/s, behind
   its reference prefilter, set to 100 rad/s in the stand): 25 1/s overshoots a target change
   by 1.2 um, 40 1/s is unstable, 15 1/s gives 0.47 um (coil-30, measured). With
   ``feedforward = 1`` a target change also steps ``x_ref`` by the set-up model,
   ``(h_ref - h_setup)/G``; together with the integral that double action overshoots (1.7 um
   on coil-30 with Ki_gm = 25 1/s), so it is off by default.
2. **gaugemeter + monitor AGC**: the gauge ``L`` downstream reads the thickness rolled one
   transport delay ago. A Smith predictor: the controller keeps its own gaugemeter estimate in a
   buffer keyed by strip position (:class:`fmu_common.delay.MaterialDelay`, exact for any speed),
   reads it back at the gauge, and the difference ``r = h_gauge - h_gm(delayed)`` is what the
   gaugemeter misses (calibration, springback, mill modulus error, eccentricity), free of the
   delay's loop: ``h_est = h_gm + r_hat(now)``. ``r`` is fitted by a gradient estimator::

       r_hat = b + a_s sin(phi) + a_c cos(phi),     phi = 2 s / D_model (backup-roll angle)
       b'    = g_bias err,  a_s' = 2 g_ecc err sin(phi_d),  a_c' = 2 g_ecc err cos(phi_d)

   with ``err = r - r_hat(phi_d)`` at the angle ``phi_d`` the gauged material was rolled at. The
   slow term ``b`` is the monitor; the harmonic term at the backup roll's revolution is the
   eccentricity. ``r`` depends on the piston only through model errors (``M_model``,
   springback), so the estimate is nearly an open regression and its rates are limited by the
   noise they let through. Noise here is delayed too: what the estimate learns from the gauge's
   (and, through the gaugemeter, the load cell's) error at ``t - tau`` it adds to the strip at
   ``t``, so at frequencies near ``1/(2 tau)`` a fast estimate adds the error a second time.
   Measured on coil-30 (docs/mill.md), the largest gain from the gauge's noise to the exit
   thickness is 1.56 at ``g = 1 1/s`` (``g tau = 2``, amplified) and 0.89 at ``g = 0.5 1/s``:
   ``g_bias = g_ecc = 0.5 1/s``. A slow rate learns slowly at the start, so the rates start at
   ``g_start = 1 1/s`` and fall as ``1/t`` to their own (the estimate is the running mean of
   what the gauge has seen until then). The estimates learn only once the gauge sees material
   rolled after the start (before, it reads the steady strip threaded in before t = 0).

The trap of gaugemeter AGC: a backup-roll eccentricity ``e`` opens the gap without changing the
measured position, the force falls and the gaugemeter reads a thinner strip; the loop closes the
gap, the force falls further: the loop behaves as an infinitely stiff mill and the exit
thickness follows the full ``e`` instead of ``M/(M + K_s) e`` with the gap held (a quarter on
the graphite anode). Mode 1 shows it. Mode 2 with ``ecc_comp = 1`` handles it: the gauge sees the
eccentricity the gaugemeter misses, delayed, at the roll angle it was rolled at; the harmonic
estimate brings it forward to the angle now, and the loop acts on the true thickness.
"""
from __future__ import annotations

import math

from fmu_common.variables import Var

PARAMETERS = (
    Var("mode", "1", 2.0, "0: position only (set-up); 1: gaugemeter AGC; 2: gaugemeter + "
                          "monitor AGC (Smith predictor)", "nonnegative"),
    Var("ecc_comp", "1", 1.0, "Mode 2: 1 estimates and compensates the backup-roll "
                              "eccentricity; 0 does not", "nonnegative"),
    Var("x_setup", "m", 1.0007334e-3, "Set-up piston position for h_setup"),
    Var("h_setup", "m", 124e-6, "Thickness at the set-up point", "positive"),
    Var("setup_gain", "1", -0.2425, "dh/dx at the set-up point (< 0: extending thins)"),
    Var("M_model", "N/m", 5.0e9, "Mill modulus of the gaugemeter", "positive"),
    Var("gap_offset_model", "m", 1.065e-3, "Unloaded gap at x = 0 of the gaugemeter"),
    Var("gauge_distance_model", "m", 1.0, "Gap-to-gauge distance of the predictor",
        "nonnegative"),
    Var("roll_diameter_model", "m", 0.5, "Backup-roll diameter of the eccentricity estimate",
        "positive"),
    Var("feedforward", "1", 0.0, "AGC modes: 1 adds the set-up step of a target change to the "
                                 "integral; 0 leaves it to the integral", "nonnegative"),
    Var("Ki_gm", "1/s", 12.0, "Integral gain of the gaugemeter loop", "nonnegative"),
    Var("g_bias", "1/s", 0.5, "Rate of the monitor (bias) estimate", "nonnegative"),
    Var("g_ecc", "1/s", 0.5, "Rate of the eccentricity estimate", "nonnegative"),
    Var("g_start", "1/s", 1.0, "Rate the monitor's estimates start at, falling as 1/t to "
        "g_bias, g_ecc (0: the steady rates from the start)", "nonnegative"),
)
INPUTS = (
    Var("h_ref", "m", 124e-6, "Exit-thickness target"),
    Var("F_m", "N", 0.0, "Measured roll force (load cell)"),
    Var("x", "m", 0.0, "Measured piston position"),
    Var("h_gauge", "m", 0.0, "Thickness measured by the gauge downstream"),
    Var("s_strip", "m", 0.0, "Strip length that has passed the gap"),
)
INPUT_LIMITS = {"h_ref": 1.0, "F_m": 1e9, "x": 10.0, "h_gauge": 1.0, "s_strip": 1e7}
OUTPUTS = (
    Var("x_ref", "m", 0.0, "Piston position set-point for the position controller"),
    Var("h_est", "m", 0.0, "Estimated exit thickness now"),
    Var("h_gm", "m", 0.0, "Gaugemeter thickness gap_offset_model - x + F_m/M_model"),
    Var("bias_hat", "m", 0.0, "Monitor estimate b of what the gaugemeter misses"),
    Var("ecc_hat", "m", 0.0, "Eccentricity estimate at the roll angle now"),
)
STATES = (
    Var("x_agc", "m", 0.0, "Integral correction of the gap by the AGC"),
    Var("a_sin", "m", 0.0, "Eccentricity estimate, sine coefficient"),
    Var("a_cos", "m", 0.0, "Eccentricity estimate, cosine coefficient"),
    Var("s_first", "m", 0.0, "Strip position at the start: the gauge sees rolled material "
                             "once s_strip - gauge_distance_model passes it"),
    Var("t_learn", "s", 0.0, "Time the monitor has learnt from rolled material"),
)


def validate(p) -> list[str]:
    errors = []
    if p["mode"] not in (0.0, 1.0, 2.0):
        errors.append(f"mode = {p['mode']!r} must be 0, 1 or 2")
    if p["ecc_comp"] not in (0.0, 1.0):
        errors.append(f"ecc_comp = {p['ecc_comp']!r} must be 0 or 1")
    if not p["setup_gain"] < 0.0:
        errors.append(f"setup_gain = {p['setup_gain']!r} must be < 0 (extending thins)")
    return errors


def gaugemeter(p, x, F_m) -> float:
    """``gap_offset_model - x + F_m / M_model`` [m]."""
    return p["gap_offset_model"] - x + F_m / p["M_model"]


def set_up(p, h_ref) -> float:
    """The set-up position for ``h_ref``: ``x_setup + (h_ref - h_setup) / setup_gain``."""
    return p["x_setup"] + (h_ref - p["h_setup"]) / p["setup_gain"]


def reset(s, p, delay) -> None:
    """At rest: no correction yet; the buffer starts as if the strip had been steady."""
    s.x_agc = s.a_sin = s.a_cos = s.bias_hat = s.ecc_hat = s.t_learn = 0.0
    s.s_first = s.s_strip
    s.h_gm = gaugemeter(p, s.x, s.F_m)
    s.h_est = s.h_gm
    delay.reset(s.s_strip, 0.0, s.h_gm)
    s.x_ref = set_up(p, s.h_ref)
    if p["mode"] != 0.0 and p["feedforward"] != 1.0:  # the integral starts from the set-up error
        s.x_agc = s.x_ref - p["x_setup"]


def update(s, p, delay, t, dt) -> None:
    """One sample at time ``t`` from the inputs then: estimate, monitor, AGC integral, x_ref."""
    mode = p["mode"]
    s.h_gm = gaugemeter(p, s.x, s.F_m)
    delay.push(s.s_strip, t, s.h_gm)
    omega = 2.0 / p["roll_diameter_model"]
    correction = 0.0
    if mode == 2.0 and s.s_strip - p["gauge_distance_model"] > s.s_first:
        phi_d = omega * (s.s_strip - p["gauge_distance_model"])
        sin_d, cos_d = math.sin(phi_d), math.cos(phi_d)
        residual = s.h_gauge - delay.read(s.s_strip)
        use_ecc = p["ecc_comp"] == 1.0
        predicted = s.bias_hat + ((s.a_sin * sin_d + s.a_cos * cos_d) if use_ecc else 0.0)
        err = residual - predicted
        # the rates start high and fall as 1/t to their own (the running mean of what the gauge
        # has seen so far), so the first revolutions teach fast and the steady ones slowly
        s.t_learn += dt
        start = 1.0 / (s.t_learn + 1.0 / p["g_start"]) if p["g_start"] > 0.0 else 0.0
        s.bias_hat += max(p["g_bias"], start) * dt * err
        if use_ecc:
            g_ecc = max(p["g_ecc"], start)
            s.a_sin += 2.0 * g_ecc * dt * err * sin_d
            s.a_cos += 2.0 * g_ecc * dt * err * cos_d
            phi = omega * s.s_strip
            s.ecc_hat = s.a_sin * math.sin(phi) + s.a_cos * math.cos(phi)
        correction = s.bias_hat + s.ecc_hat
    s.h_est = s.h_gm + correction
    if mode >= 1.0:
        s.x_agc += p["Ki_gm"] * dt * (s.h_est - s.h_ref) / -p["setup_gain"]
    if mode == 0.0 or p["feedforward"] == 1.0:
        s.x_ref = set_up(p, s.h_ref) + s.x_agc
    else:
        s.x_ref = p["x_setup"] + s.x_agc
