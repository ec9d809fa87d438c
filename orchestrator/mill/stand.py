"""The whole roll stand as a system of FMUs, run through a coil in each mode, and its metrics.

Components (``stand_system``): ``plant`` (AgcPlant), ``stand`` (RollStand) and either
``controller`` (PidController) with ``gauge`` (GaugeController) for fixed-gap rolling, or
``force`` (ForceController) for fixed-force rolling. Coupling order ``controller, gauge, stand,
plant`` (the master initialises in the reverse order: the plant first, so the stand starts on
the set-up position, the gauge controller on the stand's force and the PID on x_ref).

Wiring (the gap closes as the piston extends; the plant applies ``F + k_F (x - x_F)``)::

    plant.x -> stand.x, plant.x_m -> controller.x    stand.F   -> plant.F_load, gauge.F_m
    plant.xdot_m -> controller.xdot                  stand.k_F -> plant.k_load
    stand.x_F -> gauge.x (the position F was solved at: a consistent pair)
    plant.p_L_m -> controller.p_L                    stand.x_F -> plant.x_load
    controller.v -> plant.v                          stand.h_gauge -> gauge.h_gauge
    gauge.x_ref -> controller.x_ref                  stand.s_strip -> gauge.s_strip
    (force mode: stand.F -> force.F_m, plant.p_L_m -> force.p_L, force.v -> plant.v)
    (the plant's measured outputs: its sensors, ideal unless a sensor set is given; the stand
    is coupled to the true position)
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from fmu_plant import electrodes, stand as stand_physics
from orchestrator.mill import coil as coils
from orchestrator.master.fmi import CosimError
from orchestrator.master.system import System

STAND_FMUS = ("AgcPlant", "PidController", "RollStand", "GaugeController", "ForceController")
#: the PID's reference prefilter in the stand: fast enough for the gauge loop (default 10 rad/s)
PID_START = {"ref_omega": 100.0}
FIXED_GAP_WIRING = (
    ("plant.x_m", "controller.x"), ("plant.xdot_m", "controller.xdot"),
    ("plant.p_L_m", "controller.p_L"), ("controller.v", "plant.v"),
    ("plant.x", "stand.x"), ("stand.F", "plant.F_load"), ("stand.k_F", "plant.k_load"),
    ("stand.x_F", "plant.x_load"),
    ("stand.F", "gauge.F_m"), ("stand.x_F", "gauge.x"), ("stand.h_gauge", "gauge.h_gauge"),
    ("stand.s_strip", "gauge.s_strip"), ("gauge.x_ref", "controller.x_ref"),
)
FORCE_WIRING = (
    ("plant.x", "stand.x"), ("stand.F", "plant.F_load"), ("stand.k_F", "plant.k_load"),
    ("stand.x_F", "plant.x_load"),
    ("stand.F", "force.F_m"), ("plant.p_L_m", "force.p_L"), ("force.v", "plant.v"),
)


def coil_params(coil: dict) -> dict:
    """The stand parameters of ``coil``: defaults, the electrode, then the coil's own."""
    return {**stand_physics.DEFAULTS, **electrodes.ELECTRODES[coil["electrode"]], **coil["stand"]}


def setup(coil: dict) -> dict:
    """The pass set-up on the nominal strip: position, force, sensitivity, exit porosity."""
    p = coil_params(coil)
    x0, F0, gain = stand_physics.setup_point(coil["h_target"], p)
    _, eps0, _ = stand_physics.exit_state(F0, coil["h_target"], stand_physics.solid_thickness(p), p)
    return dict(x=x0, F=F0, gain=gain, eps=eps0, params=p)


def stand_system(fmu_dir, coil: dict, mode: str, stand_start: dict | None = None) -> System:
    """The stand of ``coil`` in ``mode`` (a key of :data:`orchestrator.mill.coil.MODES`)."""
    if mode not in coils.MODES:
        raise CosimError(f"unknown mode {mode!r}; known: {', '.join(coils.MODES)}")
    fmu_dir = Path(fmu_dir)
    s = setup(coil)
    p = s["params"]
    A_c = 0.113354
    system = System()
    plant_start = {"x_start": s["x"], "p_L_start": s["F"] / A_c}
    stand_start = {**{k: v for k, v in p.items()}, **(stand_start or {})}
    if coils.MODES[mode].get("force"):
        system.add_component("force", fmu_dir / "ForceController.fmu")
        wiring = FORCE_WIRING
    else:
        system.add_component("controller", fmu_dir / "PidController.fmu", dict(PID_START))
        system.add_component("gauge", fmu_dir / "GaugeController.fmu", {
            "mode": coils.MODES[mode]["gauge_mode"], "x_setup": s["x"],
            "h_setup": coil["h_target"], "setup_gain": s["gain"], "M_model": p["M"],
            "gap_offset_model": p["gap_offset"], "gauge_distance_model": p["gauge_distance"],
            "roll_diameter_model": p["roll_diameter"]})
        wiring = FIXED_GAP_WIRING
    system.add_component("stand", fmu_dir / "RollStand.fmu", stand_start)
    system.add_component("plant", fmu_dir / "AgcPlant.fmu", plant_start)
    for source, target in wiring:
        system.connect(source, target)
    return system


def run_inputs(coil: dict, mode: str, stepped_speed: bool = False):
    """``(inputs, events, input_functions)`` of a coil run in ``mode``.

    The strip speed's ramps are events at every step of the ramp (the value an input function
    would give there, without its cost on every other step); ``stepped_speed`` steps it to each
    point's value at once instead (what an SSP host sees without timed events).
    """
    s = setup(coil)
    inputs = {"stand.v_strip": coil["speed"][0][1]}
    events = []
    if coils.MODES[mode].get("force"):
        inputs["force.F_ref"] = s["F"]
    else:
        inputs["gauge.h_ref"] = coil["h_target"]
        events.append((coil["t_change"], "gauge.h_ref", coil["h_change"]))
    h = coil["step_size"]
    for (t0, v0), (t1, v1) in zip(coil["speed"], coil["speed"][1:]):
        if stepped_speed or v0 == v1:
            events.append((t1, "stand.v_strip", v1))
            continue
        for k in range(int(round(t0 / h)), int(round(t1 / h)) + 1):
            events.append((k * h, "stand.v_strip", coils.speed_at(coil, k * h)))
    return inputs, events, {}


def run_coil(fmu_dir, coil: dict, mode: str, coupling: str = "gauss-seidel",
             stand_start: dict | None = None, stop_time: float | None = None, **options):
    """Run ``coil`` in ``mode`` through the project's master; the Result."""
    system = stand_system(fmu_dir, coil, mode, stand_start)
    inputs, events, functions = run_inputs(coil, mode, options.pop("stepped_speed", False))
    return system.run(stop_time or coil["stop_time"], coil["step_size"], inputs=inputs,
                      events=events, input_functions=functions, coupling=coupling,
                      order=[c for c in ("controller", "force", "gauge", "stand", "plant")
                             if c in system.components], **options)


def target_at(coil: dict, t):
    """The thickness target at the times ``t``."""
    t = np.asarray(t, dtype=float)
    return np.where(t >= coil["t_change"] - 1e-9, coil["h_change"], coil["h_target"])


def metrics(result, coil: dict) -> dict:
    """Steady-coil figures of one run (``t_settle <= t < t_change``) in SI and um/pp/%.

    Thickness deviation ``h - h_target`` (2 sigma around its mean, max of the magnitude, mean),
    porosity deviation from the set-up porosity (percentage points), roll-force range relative
    to the set-up force.
    """
    s = setup(coil)
    t = result.time
    window = (t >= coil["t_settle"]) & (t < coil["t_change"])
    d = (result["stand.h"] - target_at(coil, t))[window]
    d_eps = (result["stand.eps"] - s["eps"])[window]
    F = result["stand.F"][window]
    return {
        "h_2sigma_um": 2e6 * float(np.std(d)), "h_max_um": 1e6 * float(np.max(np.abs(d))),
        "h_mean_um": 1e6 * float(np.mean(d)),
        "eps_2sigma_pp": 200.0 * float(np.std(d_eps)),
        "eps_max_pp": 100.0 * float(np.max(np.abs(d_eps))),
        "F_range_pct": 100.0 * float((F.max() - F.min()) / 2.0 / s["F"]),
        "F_max_dev_pct": 100.0 * float(np.max(np.abs(F - s["F"])) / s["F"]),
    }


def step_metrics(result, coil: dict, band: float = 0.1e-6) -> dict:
    """The thickness-target change: time to stay within ``band`` of the new target, overshoot.

    Measured from ``t_change`` on ``stand.h``; the time is ``inf`` if it never settles. The
    transport delay at the change is taken from ``stand.tau_gauge`` there.
    """
    t, h = result.time, result["stand.h"]
    after = t >= coil["t_change"] - 1e-9
    error = h[after] - coil["h_change"]
    outside = np.nonzero(np.abs(error) > band)[0]
    if len(outside) == 0:
        settle = 0.0
    elif outside[-1] == len(error) - 1:
        settle = math.inf
    else:
        settle = float(t[after][outside[-1] + 1] - coil["t_change"])
    direction = math.copysign(1.0, coil["h_change"] - coil["h_target"])
    overshoot = max(0.0, float(np.max(direction * error)))
    tau = float(np.interp(coil["t_change"], t, result["stand.tau_gauge"]))
    return {"settle_s": settle, "overshoot_um": 1e6 * overshoot, "tau_s": tau,
            "limit_s": 2.0 * tau + 0.5}


def quiet(coil: dict) -> dict:
    """``coil`` without the coating-weight variation and the eccentricity (clean step)."""
    stand = {**coil["stand"], "cw_amplitude": 0.0, "ecc_amplitude": 0.0}
    return {**coil, "stand": stand}


def consistent_starts(system: System, coil: dict, mode: str) -> dict:
    """Start values of every connected input: the outputs its source has after initialisation.

    A host that does not pass values during initialisation ("plain init": libcosim, ecos)
    then starts from the same consistent point as the project's master: the stand on the
    set-up position, the plant on the stand's force and stiffness, the PID on the gauge's x_ref.
    """
    inputs, _, _ = run_inputs(coil, mode, stepped_speed=True)
    order = [c for c in ("controller", "force", "gauge", "stand", "plant") if c in system.components]
    first = system.run(coil["step_size"], coil["step_size"], inputs=inputs, order=order,
                       progress=False)
    return {target: float(first[source][0]) for source, target in system.connections}


def export_setup(fmu_dir, coil: dict, mode: str) -> tuple[System, dict]:
    """What an SSP of the stand of ``coil`` in ``mode`` holds: the system and the start values
    of its inputs (the consistent starts and the coil's initial inputs; the target change and
    the speed ramp are left out: the coil runs at its initial speed and target)."""
    system = stand_system(fmu_dir, coil, mode)
    inputs, _, _ = run_inputs(coil, mode, stepped_speed=True)
    return system, {**consistent_starts(system, coil, mode), **inputs}
