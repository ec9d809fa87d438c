"""Parameter sets for robustness campaigns: ranges, uniform and Latin-hypercube draws.

A range is written as on the command line, ``plant.F_c=2000:3500`` (absolute bounds) or
``plant.F_c=x0.7:x1.3`` (factors of the nominal value, the FMU's start value). The defaults are
the model-error ranges of the control study: LuGre friction and dead-zone break points x0.7..x1.3,
dead-zone slopes and bulk modulus x0.8..x1.2, every other parameter at its nominal value; the
static friction F_s is drawn from no lower than the highest Coulomb friction F_c, so that every
default sample is a plant the FMU accepts.

Draws are reproducible: one :class:`numpy.random.Generator` seeded once, every sample drawn up
front, so sample ``i`` of seed ``s`` is the same whichever worker runs it and in which order.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from orchestrator.master.fmi import CosimError, check_finite

SAMPLINGS = ("lhs", "uniform")

#: the model-error ranges: qualified parameter -> (low factor, high factor) of its nominal value
DEFAULT_FACTORS = {
    **{f"plant.{name}": (0.7, 1.3) for name in ("sigma0", "sigma1", "sigma2", "F_c", "F_s")},
    "plant.b_r": (0.7, 1.3),
    "plant.b_l": (0.7, 1.3),
    "plant.m_r": (0.8, 1.2),
    "plant.m_l": (0.8, 1.2),
    "plant.beta_e": (0.8, 1.2),
}


@dataclass(frozen=True)
class Range:
    """Parameter ``name`` (``"instance.variable"``) drawn between ``low`` and ``high``."""

    name: str
    low: float
    high: float

    def __post_init__(self):
        if not (math.isfinite(self.low) and math.isfinite(self.high)) or self.low > self.high:
            raise CosimError(f"range of {self.name}: [{self.low!r}, {self.high!r}] is not an "
                             "interval of finite numbers")

    def __str__(self):
        return f"{self.name}={self.low:.6g}:{self.high:.6g}"

    def exact(self) -> str:
        """The range as ``--vary`` text that :func:`parse_range` reads back bit for bit."""
        return f"{self.name}={self.low!r}:{self.high!r}"


def _bound(text: str, nominal: float | None, name: str) -> float:
    text = text.strip()
    if text[:1] in ("x", "*"):
        if nominal is None:
            raise CosimError(f"--vary {name}: a factor {text!r} needs the nominal value of "
                             f"{name}, which is unknown")
        return check_finite(f"--vary {name}", text[1:]) * nominal
    return check_finite(f"--vary {name}", text)


def parse_range(spec: str, nominal: dict | None = None) -> Range:
    """``"plant.F_c=2000:3500"`` or ``"plant.F_c=x0.7:x1.3"`` as a :class:`Range`.

    ``nominal`` maps qualified names to nominal values, needed for factors. A negative nominal
    (``b_l``) times ``x0.7:x1.3`` gives the interval between the two products, whatever order.
    """
    name, eq, bounds = spec.partition("=")
    name = name.strip()
    low_text, colon, high_text = bounds.partition(":")
    if not eq or not colon or "." not in name:
        raise CosimError(f"--vary {spec!r}: expected INSTANCE.NAME=LOW:HIGH "
                         "(e.g. plant.F_c=2000:3500 or plant.F_c=x0.7:x1.3)")
    value = (nominal or {}).get(name)
    low, high = _bound(low_text, value, name), _bound(high_text, value, name)
    return Range(name, min(low, high), max(low, high))


def nominal_values(plant_fmu, controller_fmu) -> dict:
    """``{"plant.F_c": 2500.0, "controller.k1": ...}``: every Real start value of both FMUs."""
    from fmpy import read_model_description

    out = {}
    for instance, path in (("plant", plant_fmu), ("controller", controller_fmu)):
        for var in read_model_description(str(path)).modelVariables:
            if var.type == "Real" and var.start is not None:
                out[f"{instance}.{var.name}"] = float(var.start)
    return out


def default_ranges(nominal: dict) -> list[Range]:
    """The model-error ranges of :data:`DEFAULT_FACTORS` around ``nominal`` values."""
    ranges = []
    for name, (f_low, f_high) in DEFAULT_FACTORS.items():
        if name not in nominal:
            raise CosimError(f"default range: the plant has no parameter {name!r}")
        a, b = f_low * nominal[name], f_high * nominal[name]
        ranges.append(Range(name, min(a, b), max(a, b)))
    # Static friction never below Coulomb friction (the plant refuses F_s < F_c): drawn
    # independently, x0.7 of F_s under x1.3 of F_c would waste a sample in twelve.
    by_name = {r.name: i for i, r in enumerate(ranges)}
    if "plant.F_s" in by_name and "plant.F_c" in by_name:
        f_s, f_c = ranges[by_name["plant.F_s"]], ranges[by_name["plant.F_c"]]
        if f_s.low < f_c.high <= f_s.high:
            ranges[by_name["plant.F_s"]] = Range(f_s.name, f_c.high, f_s.high)
    return ranges


def unit_samples(n: int, d: int, method: str, rng: np.random.Generator) -> np.ndarray:
    """``(n, d)`` points in the unit cube: independent uniform, or a Latin hypercube.

    The Latin hypercube puts exactly one point in each of the ``n`` equal strata of every
    dimension (a random permutation of the strata per dimension, uniform inside a stratum), so
    a small campaign still covers every range end to end.
    """
    if n < 1 or d < 0:
        raise CosimError(f"cannot draw {n} samples of {d} parameters")
    if method == "uniform":
        return rng.random((n, d))
    if method == "lhs":
        strata = np.column_stack([rng.permutation(n) for _ in range(d)]) if d else \
            np.zeros((n, 0))
        return (strata + rng.random((n, d))) / n
    raise CosimError(f"sampling {method!r} is not one of {', '.join(SAMPLINGS)}")


def draw_array(ranges: list[Range], n: int, method: str = "lhs",
               seed: int | None = 0) -> np.ndarray:
    """``(n, len(ranges))`` values within ``ranges``, reproducible from ``seed``: row ``i`` is
    sample ``i``, column ``j`` the parameter of ``ranges[j]``."""
    rng = np.random.default_rng(seed)
    unit = unit_samples(n, len(ranges), method, rng)
    low = np.array([r.low for r in ranges])
    span = np.array([r.high - r.low for r in ranges])
    return low + unit * span


def draw(ranges: list[Range], n: int, method: str = "lhs", seed: int | None = 0) -> list[dict]:
    """``n`` parameter sets ``{name: value}`` within ``ranges``, reproducible from ``seed``."""
    values = draw_array(ranges, n, method, seed)
    return [{r.name: float(row[j]) for j, r in enumerate(ranges)} for row in values]
