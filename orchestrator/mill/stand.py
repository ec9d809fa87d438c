"""The whole roll stand as a system of FMUs, run through a coil in each mode, and its metrics.

Components (:func:`stand_system`): ``plant`` (AgcPlant), ``stand`` (RollStand) and either
``controller`` (the position controller: the adaptive one by default, or the PID) with ``gauge``
(GaugeController) for fixed-gap rolling, or ``force`` (ForceController) for fixed-force rolling.
Coupling order ``controller, gauge, stand, plant`` (the master initialises in the reverse order:
the plant first, so the stand starts on the set-up position, the gauge controller on the
stand's force and the position controller on x_ref).

Wiring (the gap closes as the piston extends; the plant applies ``F + k_F (x - x_F)``)::

    plant.x_m -> controller.x       stand.F   -> plant.F_load    stand.F_m -> gauge.F_m
    plant.xdot_m -> controller.xdot stand.k_F -> plant.k_load    plant.x_m -> gauge.x
    plant.p_L_m -> controller.p_L   stand.x_F -> plant.x_load    stand.h_gauge_m -> gauge.h_gauge
    controller.v -> plant.v         plant.x -> stand.x           stand.s_strip -> gauge.s_strip
    gauge.x_ref -> controller.x_ref                              (adaptive: stand.F_m ->
                                                                  controller.F_load)
    (force mode: stand.F_m -> force.F_m, plant.p_L_m -> force.p_L, force.v -> plant.v)

The controllers see the measured signals: the plant's encoder and transducer (``x_m``,
``xdot_m``, ``p_L_m``), the stand's load cell (``F_m``) and thickness gauge (``h_gauge_m``),
all exact with ideal sensors and modelled with realistic ones; the stand and the plant are
coupled by the true position and force.

The stand's position controller and the gauge loop it allows (:data:`TUNING`):

* ``pid``: the PID with its reference prefilter at 100 rad/s (10 rad/s by default is too slow
  for a gauge loop) under the gauge controller's own gain, ``Ki_gm = 12 1/s``;
* ``adaptive``: the adaptive controller told the load it works against (its step 7): the load
  cell's force on ``F_load`` and the gap's stiffness ``k_load = M (1 + G)`` of the pass set-up
  (``G = dh/dx``), its prefilter at 300 rad/s, and in the monitor mode a gauge loop of
  ``Ki_gm = 25 1/s``.

Why those numbers. The gauge loop is an integrator ``Ki_gm/s`` around the position loop
``T(s)`` (x_ref to x); at its crossover ``Ki_gm`` it keeps a phase margin of ``90 degrees - arg
T(j Ki_gm)``. The prefilter ``omega^4/(s + omega)^4`` lags by ``4 atan(Ki_gm/omega)``. The PID
adds its own loop's lag (crossover 67 1/s): 27 + 10 degrees at 12 1/s and 100 rad/s, a margin
of 53 degrees (25 1/s overshoots a target change, 40 1/s is unstable: fmu_controller.gauge).
The adaptive controller's feedforward tracks its reference to a fraction of a micrometre, so
its prefilter is the lag that is left: at 300 rad/s, 30 degrees at 40 1/s (a margin of 60
degrees), 19 degrees at 25 1/s. Faster than about 500 rad/s the reference's derivatives reach
the stand's hydraulic mode (about 2.5 krad/s with the gap's stiffness beside the oil column),
which the feedforward then excites. The margin allows 40 1/s; the sensors ask for less: the
gaugemeter passes the load cell's error on to the gap below its bandwidth (it cannot tell it
from a change of the gap), a noise that grows as the square root of ``Ki_gm``, and against a
realistic load cell (0.1 % of 1 MN) 25 1/s balances the coating weight the loop rejects with
the noise it lets through on the shipped coils (docs/mill.md has the result and the noise
transfer; tests/test_mill_targets.py holds it). The gaugemeter mode keeps 12 1/s for both: it
cannot see the eccentricity, and a faster loop passes it on to the strip more fully (the
classic trap); the monitor mode takes the eccentricity out first, and there the faster gauge
loop is what the paper's controller is worth for thickness.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fmu_plant import physics, stand as stand_physics
from orchestrator.experiment.loop import gain_set
from orchestrator.master.fmi import CosimError, close_matches
from orchestrator.master.system import System
from orchestrator.mill import coil as coils
from orchestrator.mill.coil import Coil

#: the stand's position controllers and their FMUs
POSITION_CONTROLLERS = {"adaptive": "AdaptiveBacksteppingController", "pid": "PidController"}
#: the stand's tuning of each position controller (module docstring): its own start values
#: and the gauge controller's in each mode that changes them
TUNING = {"adaptive": {"controller": {"ref_omega": 300.0}, "monitor": {"Ki_gm": 25.0}},
          "pid": {"controller": {"ref_omega": 100.0}}}
ORDER = ("controller", "force", "gauge", "stand", "plant")
FIXED_GAP_WIRING = (
    ("plant.x_m", "controller.x"), ("plant.xdot_m", "controller.xdot"),
    ("plant.p_L_m", "controller.p_L"), ("controller.v", "plant.v"),
    ("plant.x", "stand.x"), ("stand.F", "plant.F_load"), ("stand.k_F", "plant.k_load"),
    ("stand.x_F", "plant.x_load"),
    ("stand.F_m", "gauge.F_m"), ("plant.x_m", "gauge.x"), ("stand.h_gauge_m", "gauge.h_gauge"),
    ("stand.s_strip", "gauge.s_strip"), ("gauge.x_ref", "controller.x_ref"),
)
LOAD_WIRING = (("stand.F_m", "controller.F_load"),)   # the adaptive controller's step 7
FORCE_WIRING = (
    ("plant.x", "stand.x"), ("stand.F", "plant.F_load"), ("stand.k_F", "plant.k_load"),
    ("stand.x_F", "plant.x_load"),
    ("stand.F_m", "force.F_m"), ("plant.p_L_m", "force.p_L"), ("force.v", "plant.v"),
)
#: the controllers' parameters that take the mill's cylinder (their nominal plant)
NOMINAL = ("A_c", "m_c", "V_t", "beta_e", "C_t", "K_m", "D_p", "sigma0", "sigma1", "sigma2",
           "F_c", "F_s", "v_s", "stribeck_exponent", "m_r", "m_l", "b_r", "b_l")
#: the force controller's nominal plant parameters (its own subset)
FORCE_NOMINAL = ("A_c", "C_t", "D_p", "K_m", "m_r", "m_l", "b_r", "b_l")


@dataclass(frozen=True)
class Options:
    """How a coil is run: the options a user gives ``run``/``compare``/``export-ssp``."""

    controller: str = "adaptive"   # the position controller of the fixed-gap modes
    sets: dict = field(default_factory=dict)   # --set: {instance: {name: value}}, wins
    gains: str | None = None       # --gains: a gain set of the position controller's law
    seed: int | None = None        # the sensors' seed (plant and stand), for noise studies

    def check(self) -> None:
        if self.controller not in POSITION_CONTROLLERS:
            why = (": it has no integral action, so it cannot hold the leakage of the roll "
                   "force's pressure" if self.controller == "backstepping" else "")
            raise CosimError(f"--controller {self.controller!r} cannot run the stand{why}; the "
                             f"stand takes {' or '.join(POSITION_CONTROLLERS)}"
                             f"{close_matches(self.controller, POSITION_CONTROLLERS)}")
        gain_set(self.controller, self.gains)


def stand_fmus(mode: str | None = None, controller: str = "adaptive") -> tuple[str, ...]:
    """The FMUs of the stand in ``mode`` (every mode's for None) with ``controller``."""
    fixed = (POSITION_CONTROLLERS[controller], "GaugeController")
    force = ("ForceController",)
    middle = force if mode == "force" else fixed if mode else fixed + force
    return ("AgcPlant",) + middle + ("RollStand",)


def setup(coil: Coil, h_target: float | None = None) -> dict:
    """The pass set-up on the nominal strip: position, force, sensitivity ``dh/dx``, the gap's
    stiffness, the exit porosity and the stand's parameters."""
    p = coil.stand_params()
    h = coil.h_target if h_target is None else h_target
    x0, F0, gain = stand_physics.setup_point(h, p)
    _, eps0, _ = stand_physics.exit_state(F0, h, stand_physics.solid_thickness(p), p)
    return dict(x=x0, F=F0, gain=gain, k_F=p["M"] * (1.0 + gain), eps=eps0, params=p)


def cylinder(coil: Coil, options: Options) -> dict:
    """The plant's parameters: the defaults, the mill's cylinder, the coil's and ``--set``'s."""
    return {**physics.DEFAULTS, **coil.cylinder, **coil.start_values.get("plant", {}),
            **options.sets.get("plant", {})}


def stand_system(fmu_dir, coil: Coil, mode: str, options: Options = Options()) -> System:
    """The stand of ``coil`` in ``mode`` (a key of :data:`orchestrator.mill.coil.MODES`)."""
    if mode not in coils.MODES:
        raise CosimError(f"unknown mode {mode!r}{close_matches(mode, coils.MODES)}; known: "
                         f"{', '.join(coils.MODES)}")
    options.check()
    fmu_dir = Path(fmu_dir)
    s = setup(coil)
    p = s["params"]
    plant = cylinder(coil, options)
    nominal = {k: v for k, v in coil.cylinder.items() if k in NOMINAL}
    seeds = {} if options.seed is None else {"plant": {"sensor_seed": float(options.seed)},
                                             "stand": {"mill_sensor_seed": float(options.seed)}}

    def starts(instance: str, *layers) -> dict:
        # the model's set-up, then the coil's start values, then --set: the user's word wins
        out = {}
        for layer in layers + (seeds.get(instance, {}), coil.start_values.get(instance, {}),
                               options.sets.get(instance, {})):
            out.update(layer)
        return out

    system = System()
    if coils.MODES[mode].get("force"):
        system.add_component("force", fmu_dir / "ForceController.fmu",
                             starts("force", {k: v for k, v in nominal.items()
                                              if k in FORCE_NOMINAL}))
        wiring = FORCE_WIRING
    else:
        controller = options.controller
        tuning = {**TUNING[controller]["controller"], **gain_set(controller, options.gains)}
        load = {"k_load": s["k_F"]} if controller == "adaptive" else {}
        system.add_component("controller", fmu_dir / f"{POSITION_CONTROLLERS[controller]}.fmu",
                             starts("controller", nominal, tuning, load))
        system.add_component("gauge", fmu_dir / "GaugeController.fmu", starts("gauge", {
            "mode": coils.MODES[mode]["gauge_mode"], "x_setup": s["x"],
            "h_setup": coil.h_target, "setup_gain": s["gain"], "M_model": p["M"],
            "gap_offset_model": p["gap_offset"], "gauge_distance_model": p["gauge_distance"],
            "roll_diameter_model": p["roll_diameter"]}, TUNING[controller].get(mode, {})))
        wiring = FIXED_GAP_WIRING + (LOAD_WIRING if controller == "adaptive" else ())
    stand_values = {k: v for k, v in p.items() if k != "s_start" or v != 0.0}
    system.add_component("stand", fmu_dir / "RollStand.fmu",
                         starts("stand", stand_values, coil.stand_sensor_values()))
    system.add_component("plant", fmu_dir / "AgcPlant.fmu", starts(
        "plant", coil.cylinder, coil.plant_sensor_values(),
        {"x_start": s["x"], "p_L_start": s["F"] / plant["A_c"]}))
    for source, target in wiring:
        system.connect(source, target)
    return system



def run_inputs(coil: Coil, mode: str, stepped_speed: bool = False):
    """``(inputs, events, input_functions)`` of a coil run in ``mode``.

    The strip speed's ramps are events at every step of the ramp (the value an input function
    would give there, without its cost on every other step); ``stepped_speed`` steps it to each
    point's value at once instead (what an SSP host sees without timed events). Each change of
    the target is an event on the gauge's ``h_ref`` (fixed gap) or on the force controller's
    ``F_ref``, the set-up force of the new target (fixed force).
    """
    inputs = {"stand.v_strip": coil.speed[0][1]}
    events = []
    if coils.MODES[mode].get("force"):
        inputs["force.F_ref"] = setup(coil)["F"]
        events += [(t, "force.F_ref", setup(coil, h)["F"]) for t, h in coil.target[1:]]
    else:
        inputs["gauge.h_ref"] = coil.h_target
        events += [(t, "gauge.h_ref", h) for t, h in coil.target[1:]]
    h = coil.step_size
    for (t0, v0), (t1, v1) in zip(coil.speed, coil.speed[1:]):
        if stepped_speed or v0 == v1:
            events.append((t1, "stand.v_strip", v1))
            continue
        for k in range(int(round(t0 / h)), int(round(t1 / h)) + 1):
            events.append((k * h, "stand.v_strip", coil.speed_at(k * h)))
    return inputs, [e for e in events if e[0] <= coil.stop_time], {}


def order_of(system: System) -> list[str]:
    return [c for c in ORDER if c in system.components]


def run_coil(fmu_dir, coil: Coil, mode: str, coupling: str = "gauss-seidel",
             options: Options = Options(), **run_options):
    """Run ``coil`` in ``mode`` through the project's master; the Result."""
    system = stand_system(fmu_dir, coil, mode, options)
    inputs, events, functions = run_inputs(coil, mode, run_options.pop("stepped_speed", False))
    meta = {"scenario": coil.name, "mode": mode, "controller": options.controller}
    return system.run(coil.stop_time, coil.step_size, inputs=inputs, events=events,
                      input_functions=functions, coupling=coupling, order=order_of(system),
                      meta=meta, **run_options)


def target_at(coil: Coil, t):
    """The thickness target at the times ``t``."""
    return np.array([coil.target_at(float(v)) for v in np.atleast_1d(t)])


def window(coil: Coil, t) -> np.ndarray:
    """The steady-coil samples: from ``t_settle`` to the first target change (or the end)."""
    return (t >= coil.t_settle) & (t < coil.t_change)


def metrics(result, coil: Coil) -> dict:
    """Steady-coil figures of one run (``t_settle <= t < t_change``) in SI and um/pp/%.

    Thickness deviation ``h - h_target`` (2 sigma around its mean, max of the magnitude, mean),
    porosity deviation from the set-up porosity (percentage points), roll-force range relative
    to the set-up force.
    """
    s = setup(coil)
    t = result.time
    inside = window(coil, t)
    if not inside.any():
        raise CosimError(f"coil {coil.name}: no sample between t_settle = {coil.t_settle:g} s "
                         f"and the first target change at {coil.t_change:g} s")
    d = (result["stand.h"] - coil.h_target)[inside]
    d_eps = (result["stand.eps"] - s["eps"])[inside]
    F = result["stand.F"][inside]
    return {
        "h_2sigma_um": 2e6 * float(np.std(d)), "h_max_um": 1e6 * float(np.max(np.abs(d))),
        "h_mean_um": 1e6 * float(np.mean(d)),
        "eps_2sigma_pp": 200.0 * float(np.std(d_eps)),
        "eps_max_pp": 100.0 * float(np.max(np.abs(d_eps))),
        "F_range_pct": 100.0 * float((F.max() - F.min()) / 2.0 / s["F"]),
        "F_max_dev_pct": 100.0 * float(np.max(np.abs(F - s["F"])) / s["F"]),
    }


#: the target change is judged on the thickness averaged over this long a piece of strip [s]
#: (centred: the mean thickness of the strip rolled within +-0.05 s), as well as on the
#: thickness itself: with realistic sensors the exit thickness jitters by 0.1-0.2 um
STEP_AVERAGE = 0.1


def _settle(t, error, band: float) -> float:
    """The time from ``t[0]`` after which ``|error| <= band`` for good (inf if never)."""
    outside = np.nonzero(np.abs(error) > band)[0]
    if len(outside) == 0:
        return 0.0
    if outside[-1] == len(error) - 1:
        return math.inf
    return float(t[outside[-1] + 1] - t[0])


def step_metrics(result, coil: Coil, band: float = 0.1e-6,
                 average: float = STEP_AVERAGE) -> dict:
    """The first thickness-target change: time to stay within ``band`` of the new target, and
    the overshoot, measured from ``t_change`` on ``stand.h`` and on ``stand.h`` averaged over
    ``average`` seconds (``settle_avg_s``; the overshoot is the averaged one's); a time is
    ``inf`` if it never settles. The transport delay at the change is ``stand.tau_gauge``
    there; the limit is two of them plus 0.3 s."""
    t, h = result.time, np.asarray(result["stand.h"])
    n = max(1, int(round(average / coil.step_size)))
    kernel = np.ones(n) / n
    padded = np.concatenate([np.full(n // 2, h[0]), h, np.full(n - 1 - n // 2, h[-1])])
    smooth = np.convolve(padded, kernel, mode="valid")
    after = t >= coil.t_change - 1e-9
    direction = math.copysign(1.0, coil.h_change - coil.h_target)
    tau = float(np.interp(coil.t_change, t, result["stand.tau_gauge"]))
    limit = 2.0 * tau + 0.3
    # what is left from the limit on: the mean deviation of the averaged thickness, and its
    # RMS against the same length of strip before the change (the noise floor the sensors
    # leave; a step that has not settled leaves more)
    late = t >= coil.t_change + limit
    span = float(t[-1] - coil.t_change - limit)
    early = (t >= coil.t_change - span) & (t < coil.t_change) & (t >= coil.t_settle)
    rms = (lambda d: 1e6 * float(np.sqrt(np.mean(d ** 2))) if d.size else math.nan)
    return {"settle_s": _settle(t[after], h[after] - coil.h_change, band),
            "settle_avg_s": _settle(t[after], smooth[after] - coil.h_change, band),
            "overshoot_um": 1e6 * max(0.0, float(np.max(direction * (smooth[after]
                                                                    - coil.h_change)))),
            "tau_s": tau, "limit_s": limit,
            "mean_after_um": 1e6 * float(np.mean(smooth[late] - coil.h_change))
            if late.any() else math.nan,
            "rms_after_um": rms(smooth[late] - coil.h_change),
            "rms_before_um": rms(smooth[early] - coil.h_target)}


def consistent_starts(system: System, coil: Coil, mode: str) -> dict:
    """Start values of every connected input: the outputs its source has after initialisation.

    A host that does not pass values during initialisation then starts from the same
    consistent point as the project's master: the stand on the set-up position, the plant on
    the stand's force and stiffness, the position controller on the gauge's x_ref.
    """
    inputs, _, _ = run_inputs(coil, mode, stepped_speed=True)
    first = system.run(coil.step_size, coil.step_size, inputs=inputs, order=order_of(system),
                       progress=False)
    return {target: float(first[source][0]) for source, target in system.connections}


def export_setup(fmu_dir, coil: Coil, mode: str, options: Options = Options()):
    """What an SSP of the stand of ``coil`` in ``mode`` holds: ``(system, inputs, events)``,
    the start values of the inputs (the consistent starts and the coil's initial inputs) and
    the coil's timed events (its target changes, its speed steps)."""
    system = stand_system(fmu_dir, coil, mode, options)
    inputs, events, _ = run_inputs(coil, mode)   # the speed's ramps step by step, as run does
    return system, {**consistent_starts(system, coil, mode), **inputs}, events
