r"""The cylinder, the PID and the roll stand on their plain functions: the coupling, without FMI.

Why the plant takes the load's stiffness (``k_load``, ``x_load``). Between communication points
a co-simulation holds each input. Held as a force, the strip is a spring of stiffness
``k_F`` (3.8e9 N/m on the graphite anode, mill and strip in series) that acts one step late on
the piston's 2000 kg: with the oil column (9.1e9 N/m) the piston's mode is near 2.5 krad/s and
``omega dt`` is 2.5 at 1 ms. A spring lagged by one sample, ``m x'' = -K x - k x[k-1]``, is
unstable once ``k`` is a sizeable part of ``K`` and ``omega dt`` is not small (the lag turns the
spring's work over a cycle positive): :func:`simulate` with ``coupling="lagged"`` shows it.

With the stiffness the plant applies ``F(x_F) + k_F (x - x_F)`` inside its step, the tangent of
the force at the position it was solved at. The spring is then part of the plant's own
integration (implicitly as stiff as the plant's RK4 substeps allow: ``omega h`` = 0.5 at 0.2 ms)
and only the curvature is lagged::

    F(x) - F(x_F) - k_F (x - x_F) = F''(x_F) (x - x_F)^2 / 2

With ``|x - x_F|`` the motion over one or two steps (micrometres at most), this is a fraction
``F'' dx / (2 k_F)`` of the linear term: 2e-3 for 1 um on the graphite anode, so it is stable and
exact to second order in any order of the exchange:

* ``stand-first`` (Gauss-Seidel, stand before plant): the stand solves at ``x_k``, the plant
  steps from ``x_k`` with that tangent;
* ``plant-first`` (Gauss-Seidel, plant before stand): the plant steps on the tangent at
  ``x_k`` solved at the end of the last step, then the stand solves at ``x_k+1``: the recorded
  force and position are the consistent pair at each communication point;
* ``jacobi``: both from the values at ``t_k``: the same tangent as plant-first.

For the first two the plant's step uses the same tangent, so their plant trajectories are
identical; what differs is what the stand records. ``tests/test_stand_direct.py`` checks all of
them against a reference exchanging every 10 us.
"""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from fmu_controller import pid
from fmu_plant import physics, stand

COUPLINGS = ("stand-first", "plant-first", "jacobi", "lagged")


def simulate(x_ref, duration, stand_params, coupling="stand-first", dt=1e-3, exchange=None,
             x0=None, F0=None, ref_omega=100.0, speed=0.5):
    """Run the PID on the cylinder with the stand; ``(t, x, F)`` at the 1 ms samples.

    ``exchange`` is the plant-stand exchange step (default ``dt``; smaller for a reference,
    with the PID still sampled every ``dt``). ``coupling="lagged"`` passes the force without
    its stiffness (``k_load = 0``), as a held input.
    """
    plant_p = physics.Plant(physics.DEFAULTS)  # its step reads no dict
    ctrl_p = {s.name: s.start for s in pid.PARAMETERS}
    ctrl_p["ref_omega"] = ref_omega
    profile = stand.coating_profile(stand_params)
    exchange = exchange or dt
    sub = int(round(dt / exchange))
    state = (x0, 0.0, F0 / plant_p["A_c"], 0.0)
    s_strip = 0.0
    solved = stand.roll_dict(x0, s_strip, stand_params, profile)
    ctrl = SimpleNamespace()
    pid.reset(ctrl, ctrl_p, x_ref, x0, 0.0, state[2])
    times, xs, forces = [0.0], [x0], [solved["F"]]
    for k in range(int(round(duration / dt))):
        pid.update(ctrl, ctrl_p, x_ref, state[0], state[1], state[2], dt)
        for _ in range(sub):
            s_next = s_strip + speed * exchange
            if coupling == "stand-first":
                solved = stand.roll_dict(state[0], s_next, stand_params, profile, solved["F"])
            load = (solved["F"], solved["k_F"], solved["x_F"])
            if coupling == "lagged":
                load = (solved["F"], 0.0, 0.0)
            try:
                state = physics.advance(state, (ctrl.v,) + load, exchange, plant_p)
            except (OverflowError, physics.StepRefused):  # diverged (the lagged coupling):
                # the plant refuses a step beyond its work bound; stop the record here
                return np.array(times), np.array(xs), np.array(forces)
            if coupling in ("plant-first", "jacobi", "lagged"):
                solved = stand.roll_dict(state[0], s_next, stand_params, profile, solved["F"])
            s_strip = s_next
        times.append((k + 1) * dt)
        xs.append(state[0])
        forces.append(solved["F"])
        if not abs(state[0]) < 1.0:  # diverged
            break
    return np.array(times), np.array(xs), np.array(forces)
