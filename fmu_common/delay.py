"""A transport delay in material position: what a gauge ``L`` metres downstream of the gap sees.

The strip carries the thickness rolled at the gap downstream at the strip speed ``v(t)``. With
the strip length ``s(t) = integral of v dt`` that has passed the gap, the material under the
gauge at time ``t`` passed the gap when the strip length was ``s(t) - L``; the gauge reads the
value recorded then. Keyed by ``s`` instead of time, the delay is exact for any speed history
(the time delay ``tau`` solves ``s(t) - s(t - tau) = L``, which is ``L / v`` only at constant
speed). Between recorded points the value is interpolated linearly in ``s``.

Standard library only: bundled into the stand and the gauge-controller FMUs. The buffer is three
plain lists of floats, so it goes through ``fmi2GetFMUstate`` and its JSON serialisation as it is.
"""
from __future__ import annotations

import bisect


class MaterialDelay:
    """Values recorded against strip position, read back ``distance`` metres later.

    Parameters
    ----------
    distance : float
        Gap-to-gauge distance L [m], >= 0.
    """

    def __init__(self, distance: float):
        self.distance = float(distance)
        self.s: list[float] = []      # strip position at the gap when recorded [m], increasing
        self.t: list[float] = []      # time of the record [s]
        self.value: list[float] = []  # the recorded value (thickness, ...)

    def reset(self, s: float, t: float, value: float, speed: float = 0.0) -> None:
        """Start with a strip that was ``value`` all along, rolled in steady state before ``t``
        at ``speed`` [m/s]: the material ``d`` metres behind the gap was there ``d / speed``
        before ``t``, so the delay reads ``distance / speed`` from the start. A strip at rest
        (``speed <= 0``) has no such past: its delay reads the time since ``t``, the least it
        can be."""
        # three points, one of them where the gauge reads at the start: at rest the material
        # there reads t (interpolating to a point recorded later would not)
        offsets = (self.distance + 1.0, self.distance, 0.0)
        self.s = [s - d for d in offsets]
        self.t = [t - d / speed if speed > 0.0 else t for d in offsets]
        self.value = [value] * 3

    def push(self, s: float, t: float, value: float) -> None:
        """Record ``value`` of the material at the gap when the strip position is ``s``.

        A record at a position not beyond the last one (the strip stopped) replaces it; records
        the gauge has passed are dropped in batches, keeping those behind it the interpolation
        needs.
        """
        if s <= self.s[-1]:  # the strip did not move (v = 0): the same material is at the gap
            self.t[-1], self.value[-1] = t, value
            return
        self.s.append(s)
        self.t.append(t)
        self.value.append(value)
        behind = bisect.bisect_right(self.s, s - self.distance) - 1
        if behind > 64 and behind * 2 > len(self.s):  # drop in batches: amortised O(1)
            del self.s[:behind], self.t[:behind], self.value[:behind]

    def _at(self, s_read: float, series: list[float]) -> float:
        positions = self.s
        i = bisect.bisect_right(positions, s_read)
        if i <= 0:
            return series[0]
        if i >= len(positions):
            return series[-1]
        s0, s1 = positions[i - 1], positions[i]
        w = (s_read - s0) / (s1 - s0)
        return series[i - 1] + w * (series[i] - series[i - 1])

    def read(self, s: float) -> float:
        """The value of the material under the gauge when the strip position at the gap is ``s``."""
        return self._at(s - self.distance, self.value)

    def delay(self, s: float, t: float) -> float:
        """The transport delay [s] now: ``t`` minus the time the gauged material was in the gap."""
        return t - self._at(s - self.distance, self.t)

    def to_state(self) -> list:
        """The buffer as ``[s, t, value]`` lists (copies), for an FMU state."""
        return [list(self.s), list(self.t), list(self.value)]

    def from_state(self, state) -> None:
        """Restore the buffer from :meth:`to_state` output (copied, so the state stays intact)."""
        self.s, self.t, self.value = (list(part) for part in state)
