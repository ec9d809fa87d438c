"""Closed-loop performance measures: pure functions of sampled arrays.

The tracking error is ``e = x - x_d`` taken from the same recorded row (plant ``x`` and the
controller's shaped reference ``x_d``, both at ``t_k``), not the controller's ``e`` output,
which belongs to the previous sample. Times are in s, errors in m, the command in V.
"""
from __future__ import annotations

import json
import math

import numpy as np

#: |e| below this counts as settled (1 um)
TOLERANCE = 1e-6


#: chattering: RMS of v about its centred 20 ms moving average, over the last CHATTER_SPAN s at
#: rest (before the load step, or the end of the run)
CHATTER_WINDOW, CHATTER_SPAN = 0.02, 1.0
#: limit cycle, judged over the last LC_WINDOW s of the run (at least LC_MIN_SAMPLES samples)
#: with the reference at rest: see :func:`limit_cycle`
LC_WINDOW, LC_V_PP, LC_CHANGES, LC_MIN_SAMPLES, LC_PERIODIC = 0.5, 0.05, 4, 6, 0.5


def peak_abs(y) -> float:
    """``max |y|`` (NaN for an empty array)."""
    y = np.asarray(y, dtype=float)
    return float(np.max(np.abs(y))) if y.size else math.nan


def settle_time(t, e, tol: float = TOLERANCE) -> float:
    """The time after which ``|e| < tol`` for good: the first sample of the final run of samples
    below ``tol``; ``t[0]`` if every sample is, ``inf`` if the last one is not."""
    t, e = np.asarray(t, dtype=float), np.asarray(e, dtype=float)
    if t.size == 0:  # nothing before a load step at t = 0
        return math.nan
    outside = np.flatnonzero(~(np.abs(e) < tol))  # NaN counts as outside
    if outside.size == 0:
        return float(t[0])
    last = outside[-1]
    return math.inf if last == len(t) - 1 else float(t[last + 1])


def abs_at(t, e, when: float) -> float:
    """``|e|`` at time ``when``, linearly interpolated; NaN outside the recorded span."""
    t, e = np.asarray(t, dtype=float), np.asarray(e, dtype=float)
    if t.size == 0 or not t[0] - 1e-12 <= when <= t[-1] + 1e-12:
        return math.nan
    return float(abs(np.interp(when, t, e)))


def iae(t, e) -> float:
    """Integral of ``|e|`` over ``t`` (trapezoidal rule), m.s; NaN for no samples."""
    t, e = np.asarray(t, dtype=float), np.abs(np.asarray(e, dtype=float))
    if t.size == 0:
        return math.nan
    return float(np.sum(0.5 * (e[1:] + e[:-1]) * np.diff(t)))


def chatter_rms(t, v, t_from: float, t_to: float = math.inf,
                window: float = CHATTER_WINDOW) -> float:
    """RMS of ``v`` minus its centred moving average over ``window`` s, for ``t_from <= t <
    t_to`` (V): the chattering of the command.

    A smooth command follows its average (a centred one cancels any linear trend); a
    chattering one (a switching term across the dead band) swings around it every few samples.
    Counting direction changes instead would score a harmless 0.3 mV ripple as chattering.
    """
    t, v = np.asarray(t, float), np.asarray(v, float)
    v = v[(t >= t_from) & (t < t_to)]
    if len(t) < 2:
        return math.nan
    half = max(1, round(window / (t[1] - t[0]) / 2))
    n = 2 * half + 1
    if len(v) < n:
        return math.nan
    mean = np.convolve(v, np.ones(n) / n, mode="valid")
    return float(np.sqrt(np.mean((v[half:len(v) - half] - mean) ** 2)))


def _at_rest_from(t, x_d, tol: float) -> float:
    """The time from which ``x_d`` stays within ``tol`` of its final value (its last move)."""
    moving = np.flatnonzero(np.abs(x_d - x_d[-1]) >= tol)
    return float(t[0]) if moving.size == 0 else float(t[min(moving[-1] + 1, len(t) - 1)])


def _periodicity(r) -> float:
    """How periodic ``r`` is: the largest normalised autocorrelation at a lag beyond its first
    sign change (up to half the length). A periodic signal decorrelates, then comes back near 1
    at its period (a relay swinging every sample: -1 at lag 1, +1 at lag 2); noise, filtered
    or not, decays and stays near 0. 0 when too short or constant."""
    r = r - np.mean(r)
    n = len(r)
    energy = float(np.dot(r, r))
    if n < 4 or energy == 0.0:
        return 0.0
    acf = [float(np.dot(r[:-k], r[k:])) / energy * n / (n - k) for k in range(1, n // 2 + 1)]
    first_negative = next((i for i, a in enumerate(acf) if a < 0.0), None)
    return max(acf[first_negative:]) if first_negative is not None else 0.0


def _sustained_swing(r, floor: float, changes: int) -> tuple[bool, float, int]:
    """``(swinging, peak-to-peak, sign changes)`` of ``r`` about its mean: more than ``floor``
    peak to peak, at least ``changes`` sign changes (a hysteresis of 10 % of the swing keeps
    noise on a slope from counting), and the second half swinging at least half as much as
    the first (a decaying transient does not)."""
    ac = r - np.mean(r)
    swing = float(np.ptp(ac)) if len(ac) else 0.0
    band, side, flips = 0.1 * swing, 0, 0
    for value in ac:
        new = 1 if value > band else (-1 if value < -band else side)
        flips += side != 0 and new != side
        side = new
    half = len(ac) // 2
    sustained = half >= 2 and np.ptp(ac[half:]) >= 0.5 * np.ptp(ac[:half])
    return bool(swing > floor and flips >= changes and sustained), swing, int(flips)


def limit_cycle(t, e, v, t_from: float, x_d=None, v_pp: float = LC_V_PP,
                tol: float = TOLERANCE, changes: int = LC_CHANGES) -> dict:
    """Whether the loop oscillates by itself: one score, for any communication step.

    Judged over the samples from ``t_from`` on (at least the last :data:`LC_MIN_SAMPLES`: a
    0.3 s step leaves two samples in the last 0.5 s) where the reference ``x_d`` is at rest
    (at its final value to within ``tol``), and only when it rests over at least half of that
    window: an error that follows a moving set-point (a step still being shaped, a sine) is
    the forced response, not a limit cycle, and is not scored as one. There, a limit
    cycle is the error ``e`` swinging by more than ``2 tol`` or the command ``v`` by more than
    ``v_pp``, with at least ``changes`` sign changes about the mean, not decaying (the second
    half swings at least half as much as the first) and periodic (normalised autocorrelation
    above :data:`LC_PERIODIC` at some lag: sensor noise through a stable loop changes sign as
    often but repeats nothing). A steady offset (no swing) is not a cycle.

    Returns ``dict(cycle, judged, t_from, samples, e_pp, v_pp, v_flips, periodicity)``.
    """
    t, e, v = (np.asarray(a, float) for a in (t, e, v))
    if len(t) < 4:
        return dict(cycle=False, judged=False, t_from=math.nan, samples=int(len(t)),
                    e_pp=math.nan, v_pp=math.nan, v_flips=0, periodicity=0.0)
    rest = _at_rest_from(t, np.asarray(x_d, float), tol) if x_d is not None else float(t[0])
    start = t_from   # the nominal window, LC_MIN_SAMPLES samples at least
    if np.count_nonzero(t >= t_from - 1e-12) < LC_MIN_SAMPLES:
        start = float(t[max(0, len(t) - LC_MIN_SAMPLES)])
    keep = np.flatnonzero(t >= max(start, rest) - 1e-12)
    # judged only when the reference rests over most of that window (a sine's crest does not)
    judged = len(keep) >= 4 and t[-1] - t[keep[0]] >= 0.5 * (t[-1] - start)
    out = dict(cycle=False, judged=bool(judged), t_from=float(t[keep[0]]) if len(keep)
               else math.nan, samples=int(len(keep)), e_pp=math.nan, v_pp=math.nan, v_flips=0,
               periodicity=0.0)
    if not judged:
        return out
    e_w, v_w = e[keep], v[keep]
    e_cycle, out["e_pp"], e_flips = _sustained_swing(e_w, 2 * tol, changes)
    v_cycle, out["v_pp"], out["v_flips"] = _sustained_swing(v_w, v_pp, changes)
    out["periodicity"] = max(_periodicity(e_w) if e_cycle else 0.0,
                             _periodicity(v_w) if v_cycle else 0.0)
    out["cycle"] = bool((e_cycle or v_cycle) and out["periodicity"] > LC_PERIODIC)
    return out


def oscillates(t, e, v, x_d=None, tol: float = TOLERANCE) -> bool:
    """:func:`limit_cycle` over the last :data:`LC_WINDOW` s of a run: the one score of
    oscillation that run, compare, report, sweep and the tests use."""
    t = np.asarray(t, float)
    return limit_cycle(t, e, v, t[-1] - LC_WINDOW, x_d=x_d, tol=tol)["cycle"]


def load_response(t, e, t_load: float, tol: float = TOLERANCE) -> tuple[float, float]:
    """``(peak |e| from t_load on, time from t_load until |e| < tol for good)``."""
    t, e = np.asarray(t, dtype=float), np.asarray(e, dtype=float)
    after = t >= t_load - 1e-12
    if not np.any(after):
        return math.nan, math.nan
    return peak_abs(e[after]), settle_time(t[after], e[after], tol) - t_load


def closed_loop(t, x, x_d, v, t_load: float | None = None, tol: float = TOLERANCE) -> dict:
    """Every measure of one run, as a flat dict (SI units, names say which).

    With ``t_load`` the settle time and IAE are those before the load step and the load
    measures are added. Chattering (:func:`chatter_rms`) is measured over the last
    :data:`CHATTER_SPAN` s at rest, before the load step or the end; the limit cycle
    (:func:`limit_cycle`) over the last :data:`LC_WINDOW` s of the run.
    """
    t, x, x_d, v = (np.asarray(a, dtype=float) for a in (t, x, x_d, v))
    e = x - x_d
    before = t < t_load if t_load is not None else np.ones(t.shape, bool)
    t_rest = t_load if t_load is not None else t[-1] + 0.5 * (t[1] - t[0])
    out = {
        "peak_abs_e_m": peak_abs(e[before]),
        "settle_time_s": settle_time(t[before], e[before], tol),
        "abs_e_at_2s_m": abs_at(t, e, 2.0),
        "abs_e_at_3s_m": abs_at(t, e, 3.0),
        "peak_abs_v_V": peak_abs(v),
        "iae_m_s": iae(t[before], e[before]),
        "chatter_rms_V": chatter_rms(t, v, t_rest - CHATTER_SPAN, t_rest),
        "limit_cycle": oscillates(t, e, v, x_d, tol),
    }
    if t_load is not None:
        out["load_peak_abs_e_m"], out["load_recovery_s"] = load_response(t, e, t_load, tol)
    return out


def from_result(result, t_load: float | None = None, plant: str = "plant",
                controller: str = "controller") -> dict:
    """:func:`closed_loop` on a recorded :class:`~orchestrator.master.results.Result`."""
    return closed_loop(result.time, result[f"{plant}.x"], result[f"{controller}.x_d"],
                       result[f"{controller}.v"], t_load)


#: column title and scale of each measure in the Markdown table
_TABLE = {"peak_abs_e_m": ("peak abs e [um]", 1e6), "settle_time_s": ("settle [s]", 1.0),
          "abs_e_at_2s_m": ("abs e(2 s) [um]", 1e6), "abs_e_at_3s_m": ("abs e(3 s) [um]", 1e6),
          "peak_abs_v_V": ("peak abs v [V]", 1.0), "iae_m_s": ("IAE [um.s]", 1e6),
          "chatter_rms_V": ("v chatter RMS [mV]", 1e3),
          "limit_cycle": ("limit cycle", 1.0),
          "load_peak_abs_e_m": ("load peak abs e [um]", 1e6),
          "load_recovery_s": ("load recovery [s]", 1.0)}


def _cell(value, scale: float = 1.0) -> str:
    if isinstance(value, bool):
        return "yes" if value else "no"
    value = value * scale
    if math.isnan(value):
        return "n/a"
    if math.isinf(value):
        return "never"
    return f"{value:.4g}"


def to_markdown(table: dict[str, dict]) -> str:
    """A Markdown table, one row per controller of ``{controller: metrics}``."""
    keys = [k for k in _TABLE if any(k in m for m in table.values())]
    lines = ["| controller | " + " | ".join(_TABLE[k][0] for k in keys) + " |",
             "|---|" + "---|" * len(keys)]
    for name, m in table.items():
        cells = [_cell(m.get(k, math.nan), _TABLE[k][1]) for k in keys]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def to_json(table: dict[str, dict]) -> str:
    """JSON of ``{controller: metrics}`` in SI units; ``inf`` (never) becomes ``"never"`` and
    NaN (not applicable) ``null``, since JSON has neither."""
    clean = {name: {k: (v if math.isfinite(v) else ("never" if math.isinf(v) else None))
                    for k, v in m.items()} for name, m in table.items()}
    return json.dumps(clean, indent=2) + "\n"
