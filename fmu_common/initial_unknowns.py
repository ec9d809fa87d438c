"""What each output depends on in initialization mode: the ``dependencies`` of ``InitialUnknowns``.

FMI 2.0 (section 2.2.8) and FMI 3.0 (``<InitialUnknown>``) define the initial unknowns as
``f_init(inputs, variables with initial = "exact", start time)``; an unknown whose
``dependencies`` attribute is missing "depends on all knowns", which a host reads as direct
feedthrough from every input (OMSimulator then reports an algebraic loop through every
connected pair of FMUs). Here every output of an agc-cosim FMU is an initial unknown, and its
knowns are its inputs and parameters.

The FMU layer writes them from the model itself, with nothing declared per model: the outputs
read in initialization mode are what :meth:`~fmu_common.core.SlaveCore.initialize` computes from
the current parameters and inputs (``fmu_common.core``), so :func:`initial_dependencies` runs
that function. At each of a set of *generic* points (every known moved off its default, so that
no product with a zero and no branch hides a dependency) it changes one known at a time and
records which outputs change. A dependency is structural when its partial derivative is
not identically zero, so it shows at almost every point; piecewise laws (the dead zone's two
branches, a switch parameter such as ``force_source``) are covered by points on either side:
zero defaults are moved by several orders of magnitude of either sign, switch parameters to
each neighbouring value their ``validate`` accepts. The points are drawn from a fixed seed, so
a build writes the same XML every time.

Standard library only (bundled into every FMU; used when the modelDescription is written).
"""
from __future__ import annotations

import math
import random

#: generic points: how many, and the seed they are drawn from
POINTS = 48   # 24 missed the roll stand's line load against gamma_c (contact is rare)
SEED = 20250618
#: magnitudes a known with a zero default takes at the generic points (cycled): a dead band,
#: a Stribeck velocity or a quantum each show at one of them
ZERO_SCALES = (1.0, 1e-3, 1e-6, 1e3)
#: discrete moves of a known whose continuous move is refused (switches, counts)
STEPS = (1.0, -1.0, 2.0, -2.0)


def knowns(slave) -> list:
    """The ``Var`` rows of the knowns in initialization mode: parameters, then inputs."""
    return list(slave.PARAMETERS) + list(slave.INPUTS)


def _outputs(slave):
    return tuple(getattr(slave, spec.name) for spec in slave.OUTPUTS)


def _differs(a: float, b: float) -> bool:
    return a != b and not (a != a and b != b)   # NaN on both sides is no change


def _limit(slave, spec) -> float:
    return min(slave.INPUT_LIMITS.get(spec.name, math.inf), spec.limit)


def evaluate(slave, values: dict):
    """The outputs after initialisation with ``values`` ({known: value}, the others as they
    are), or None when the model refuses them (``validate``, an input beyond its limit, a
    non-finite output or an exception: a point the model does not initialise at)."""
    for name, value in values.items():
        setattr(slave, name, value)
    for spec in slave.INPUTS:
        value = getattr(slave, spec.name)
        if not (math.isfinite(value) and abs(value) <= _limit(slave, spec)):
            return None
    try:
        if slave.validate():
            return None
        slave.initialize()
        outputs = _outputs(slave)
    except Exception:  # a point this model does not initialise at: not a probe
        return None
    return outputs if all(math.isfinite(v) for v in outputs) else None


def _moves(spec, value, rng, j: int, k: int):
    """Values to try for the known ``spec`` (now at ``value``) at generic point ``j``: a
    continuous move first, then a discrete one."""
    sign = 1.0 if (j + k) % 2 == 0 else -1.0
    if value != 0.0:
        yield value * rng.uniform(0.8, 1.25)
        yield -value * rng.uniform(0.8, 1.25)
    else:
        yield sign * ZERO_SCALES[(j // 2) % len(ZERO_SCALES)] * rng.uniform(0.5, 1.5)
    yield value + STEPS[j % len(STEPS)]
    yield value + STEPS[(j + 1) % len(STEPS)]


def generic_points(slave, count: int = POINTS, seed: int = SEED) -> list[dict]:
    """``count`` points ({known: value}) at which the model initialises: the defaults, then
    points with every known moved (each move kept only if the model still initialises)."""
    rng = random.Random(seed)
    specs = knowns(slave)
    defaults = {spec.name: float(spec.start) for spec in specs}
    points = [dict(defaults)]
    for j in range(1, count):
        point = dict(defaults)
        evaluate(slave, point)
        order = list(enumerate(specs))
        rng.shuffle(order)
        for k, spec in order:
            for value in _moves(spec, defaults[spec.name], rng, j, k):
                if evaluate(slave, {spec.name: value}) is not None:
                    point[spec.name] = value
                    break
            else:
                setattr(slave, spec.name, point[spec.name])
        if evaluate(slave, point) is not None:
            points.append(point)
    return points


def probes(value: float):
    """Changes of a known at a point: a quarter either way (half a unit from zero), then one
    unit either way (a whole step: a seed or a switch read as an integer moves only so)."""
    if value != 0.0:
        yield value * 1.25
        yield value * 0.75
    else:
        yield 0.5
        yield -0.5
    yield value + 1.0
    yield value - 1.0


def dependencies_at(slave, point: dict) -> dict[str, set]:
    """``{output: {known}}``: which outputs change when each known alone changes at ``point``
    (by each of its :func:`probes` the model accepts)."""
    base = evaluate(slave, point)
    found = {spec.name: set() for spec in slave.OUTPUTS}
    if base is None:
        return found
    names = [spec.name for spec in slave.OUTPUTS]
    for spec in knowns(slave):
        for value in probes(point[spec.name]):
            moved = evaluate(slave, {**point, spec.name: value})
            if moved is None:
                continue
            for name, a, b in zip(names, base, moved):
                if _differs(a, b):
                    found[name].add(spec.name)
    return found


def initial_dependencies(slave, count: int = POINTS, seed: int = SEED) -> dict[str, list]:
    """``{output: [known, ...]}`` in registration order: every known that changes the output
    at one of the :func:`generic_points` of ``slave`` (a slave instance; its variables are
    put back as they were)."""
    saved = dict(slave.__dict__)
    record = {name: getattr(slave, name) for name in slave._record}  # C fields, not in it
    calls = slave._calls   # the core's mode, clock and flags (fmu_common.calls.CallState)
    fields = ("mode", "ready", "time_known", "checks", "time", "carry")
    saved_calls = [getattr(calls, field) for field in fields]
    try:
        found = {spec.name: set() for spec in slave.OUTPUTS}
        for point in generic_points(slave, count, seed):
            for name, names in dependencies_at(slave, point).items():
                found[name] |= names
    finally:
        slave.__dict__.clear()
        slave.__dict__.update(saved)
        for name, value in record.items():
            setattr(slave, name, value)
        for field, value in zip(fields, saved_calls):
            setattr(calls, field, value)
    order = [spec.name for spec in knowns(slave)]
    return {name: [k for k in order if k in names] for name, names in found.items()}
