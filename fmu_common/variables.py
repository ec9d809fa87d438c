"""Declarative variable specifications shared by the physics modules and the FMU layer.

A model module lists its parameters once, as :class:`Var` rows (name, unit, default,
description, domain); the FMU layer turns the same rows into registered FMI variables with
units and ``min``/``max``, and :func:`check_parameters` turns them into the error messages a
user sees. Standard library only: this package is bundled into every FMU.
"""
from __future__ import annotations

import math
from typing import Iterable, Mapping, NamedTuple

DOMAINS = ("any", "positive", "nonnegative", "nonpositive")


class Var(NamedTuple):
    """One FMI variable: ``name`` with its SI ``unit``, ``start`` value and ``description``.

    ``domain`` is the physical range a parameter must lie in: ``"positive"`` (> 0),
    ``"nonnegative"`` (>= 0), ``"nonpositive"`` (<= 0) or ``"any"`` (finite), and its magnitude
    may not exceed ``limit`` (a value like 1e300 is a typo or a corrupted file, never a plant).
    """

    name: str
    unit: str
    start: float
    description: str
    domain: str = "any"
    limit: float = 1e12


def domain_error(name: str, value: float, domain: str, limit: float = 1e12) -> str | None:
    """The message for ``name = value`` outside ``domain`` or ``|value| > limit``, else None."""
    if not isinstance(value, (int, float)) or not math.isfinite(value):
        return f"{name} = {value!r} is not a finite number"
    if abs(value) > limit:
        return f"{name} = {value!r} exceeds the plausible magnitude {limit:g}"
    if domain == "positive" and not value > 0.0:
        return f"{name} = {value!r} must be > 0"
    if domain == "nonnegative" and not value >= 0.0:
        return f"{name} = {value!r} must be >= 0"
    if domain == "nonpositive" and not value <= 0.0:
        return f"{name} = {value!r} must be <= 0"
    return None


def check_parameters(specs: Iterable[Var], values: Mapping[str, float]) -> list[str]:
    """Every domain violation of ``values`` against ``specs``, as readable messages."""
    errors = []
    for spec in specs:
        message = domain_error(spec.name, values[spec.name], spec.domain, spec.limit)
        if message:
            errors.append(message)
    return errors


def defaults(specs: Iterable[Var]) -> dict[str, float]:
    """``{name: start}`` for ``specs``."""
    return {spec.name: spec.start for spec in specs}
