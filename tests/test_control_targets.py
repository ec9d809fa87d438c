"""The control targets for the adaptive controller at its defaults, in every master.

Loop of :func:`orchestrator.experiment.direct.simulate` (plant by RK4, controller sampled every 1 ms with
zero-order hold) in its three couplings: Gauss-Seidel controller-then-plant, Gauss-Seidel
plant-then-controller, Jacobi (libcosim, ecos); with ideal sensors and with the realistic set of
:mod:`fmu_plant.sensors` (encoder 0.1 um with 0.05 um noise, velocity from it, 40 kPa pressure
noise), the worst of three noise seeds. ``e = x - x_d`` with the true ``x``. Nothing is set for
the coupling: the controller runs at its defaults everywhere. The FMUs are then held to the
same trajectories in the project's master (to 1e-12 m), so every target holds for them too.

Measures: "drive std at rest" is the standard deviation of ``v`` over the last second before
the load step or the end; "no limit cycle" is the one score of :func:`orchestrator.experiment.metrics.
oscillates` (over the last 0.5 s, the error swinging by more than 2 um or the command by more
than 50 mV, periodically and without decaying: sensor noise is not periodic).
"""
from __future__ import annotations

import itertools
import math
from functools import lru_cache

import numpy as np
import pytest

from conftest import require_fmu
from fmu_controller import adaptive, pid
from fmu_plant import physics, sensors
from orchestrator.experiment import metrics
from orchestrator.experiment.direct import COUPLINGS, simulate

PLANT = physics.DEFAULTS
STEP = 0.5e-3              # m
TOL = 1e-6                 # |e| < 1 um
SEEDS = (1, 2, 3)
LAWS = {"adaptive": adaptive, "pid": pid}
FRICTION = ("sigma0", "sigma1", "sigma2", "F_c", "F_s")
#: the control targets
PEAK, SETTLED_FROM, DRIVE_STD = 2e-6, 1.0, 10e-3
LOAD, F_LOAD, T_LOAD, LOAD_PEAK, LOAD_BACK = "load", 2e5, 2.5, 36e-6, 0.1
SINE_RMS = 1e-6
MODEL_SETTLED_BY = 2.5


def sensor_values(name, seed):
    return dict(sensors.SENSOR_SETS[name], sensor_seed=float(seed))


def x_ref_of(scenario):
    if scenario == "sine":
        return lambda t: 0.2e-3 * math.sin(2.0 * math.pi * 2.0 * t)
    return lambda t: 0.0 if scenario == "down" else STEP


@lru_cache(maxsize=None)
def run(law, scenario, coupling, sensor_set="ideal", seed=1, plant=(), dt=1e-3):
    """One run of ``law`` ("adaptive" or "pid") at its defaults; ``plant``: sorted overrides."""
    load = (lambda t: F_LOAD if t >= T_LOAD else 0.0) if scenario == LOAD else (lambda t: 0.0)
    start = (STEP, 0.0, 0.0, 0.0) if scenario == "down" else (0.0, 0.0, 0.0, 0.0)
    return simulate(LAWS[law], None, dict(plant), x_ref_of(scenario), load, dt=dt,
                    t_end=4.0 if scenario == LOAD else 3.0, plant_start=start,
                    coupling=coupling, sensors=sensor_values(sensor_set, seed))


def measures(r, t_load=None):
    t, e, v = r["time"], r["e"], r["v"]
    before = t < t_load if t_load is not None else np.ones(t.shape, bool)
    t_rest = t_load if t_load is not None else t[-1] + 1e-9
    rest = (t >= t_rest - 1.0) & (t < t_rest)
    out = dict(peak=metrics.peak_abs(e[before]), settled=metrics.settle_time(t[before],
                                                                            e[before], TOL),
               drive_std=float(np.std(v[rest])),
               cycle=metrics.oscillates(t, e, v))
    if t_load is not None:
        out["load_peak"], out["load_back"] = metrics.load_response(t, e, t_load, TOL)
    return out


def worst(law, scenario, coupling, sensor_set, key, dt=1e-3, plant=()):
    seeds = SEEDS if sensor_set == "realistic" else SEEDS[:1]
    t_load = T_LOAD if scenario == LOAD else None
    return max(measures(run(law, scenario, coupling, sensor_set, s, plant, dt), t_load)[key]
               for s in seeds)


def mean(law, scenario, coupling, sensor_set, key, dt=1e-3):
    seeds = SEEDS if sensor_set == "realistic" else SEEDS[:1]
    return float(np.mean([measures(run(law, scenario, coupling, sensor_set, s, (), dt))[key]
                          for s in seeds]))


def sine_rms(r):
    late = r["time"] >= 1.0
    return float(np.sqrt(np.mean(r["e"][late] ** 2)))


CASES = pytest.mark.parametrize("coupling, sensor_set", list(itertools.product(
    COUPLINGS, ("ideal", "realistic"))))


@CASES
@pytest.mark.parametrize("direction", ["up", "down"])
def test_step_targets(direction, coupling, sensor_set):
    seeds = SEEDS if sensor_set == "realistic" else SEEDS[:1]
    for seed in seeds:
        m = measures(run("adaptive", direction, coupling, sensor_set, seed))
        assert m["peak"] <= PEAK, (seed, m)
        assert m["settled"] <= SETTLED_FROM, (seed, m)
        assert m["drive_std"] <= DRIVE_STD, (seed, m)
        assert not m["cycle"], (seed, m)


@CASES
def test_load_step_targets(coupling, sensor_set):
    """200 kN at 2.5 s: peak <= 36 um (physical floor 32.6 um at the samples, 34.2 um when the
    first command after the load comes a sample later), back within 1 um in <= 0.1 s."""
    k_oil = 4.0 * PLANT["beta_e"] * PLANT["A_c"] ** 2 / PLANT["V_t"]
    for seed in SEEDS if sensor_set == "realistic" else SEEDS[:1]:
        m = measures(run("adaptive", LOAD, coupling, sensor_set, seed), T_LOAD)
        assert F_LOAD / k_oil < m["load_peak"] <= LOAD_PEAK, (seed, m)
        assert m["load_back"] <= LOAD_BACK, (seed, m)
        assert m["drive_std"] <= DRIVE_STD and not m["cycle"], (seed, m)


@CASES
def test_sine_tracking_beats_the_pid(coupling, sensor_set):
    seeds = SEEDS if sensor_set == "realistic" else SEEDS[:1]
    ours = max(sine_rms(run("adaptive", "sine", coupling, sensor_set, s)) for s in seeds)
    theirs = min(sine_rms(run("pid", "sine", coupling, sensor_set, s)) for s in seeds)
    assert ours <= SINE_RMS
    assert ours < theirs / 3.0


@CASES
def test_no_worse_than_the_pid(coupling, sensor_set):
    """Beats the PID on the step peak; no worse on the load step (the same feedback gains, both
    at the floor: peak within 1 %, back within 1 um no more than 3 samples later, where the
    noise decides the last crossing) and at rest (drive noise within 15 % on the mean over the
    seeds: the adaptive inverse divides by the slope estimate, 1/0.95 on the left branch; both
    rest at the band's edge, where a noise sample now and then lets the piston creep by a
    fraction of a micrometre, which raises one seed's figure)."""
    for scenario in ("up", "down"):
        assert worst("adaptive", scenario, coupling, sensor_set, "peak") < \
            worst("pid", scenario, coupling, sensor_set, "peak") / 3.0
        assert mean("adaptive", scenario, coupling, sensor_set, "drive_std") <= \
            1.15 * mean("pid", scenario, coupling, sensor_set, "drive_std") + 1e-4
    assert worst("adaptive", LOAD, coupling, sensor_set, "load_peak") <= \
        1.01 * worst("pid", LOAD, coupling, sensor_set, "load_peak")
    assert worst("adaptive", LOAD, coupling, sensor_set, "load_back") <= \
        worst("pid", LOAD, coupling, sensor_set, "load_back") + 3e-3


def plant_with(friction=1.0, break_points=1.0, slopes=1.0, beta_e=1.0):
    p = {name: PLANT[name] * friction for name in FRICTION}
    p.update(b_r=PLANT["b_r"] * break_points, b_l=PLANT["b_l"] * break_points,
             m_r=PLANT["m_r"] * slopes, m_l=PLANT["m_l"] * slopes,
             beta_e=PLANT["beta_e"] * beta_e)
    return tuple(sorted(p.items()))


#: the report's 24 model errors (each group alone at both extremes, then the 16 corners)
SINGLE = [dict(friction=f) for f in (1.3, 0.7)] + [dict(break_points=b) for b in (1.3, 0.7)] \
    + [dict(slopes=s) for s in (0.8, 1.2)] + [dict(beta_e=b) for b in (1.2, 0.8)]
COMBINED = [dict(friction=f, break_points=b, slopes=s, beta_e=k) for f, b, s, k
            in itertools.product((1.3, 0.7), (1.3, 0.7), (0.8, 1.2), (1.2, 0.8))]


@pytest.mark.parametrize("coupling", COUPLINGS)
def test_model_errors_with_realistic_sensors(coupling):
    """The 48 cases (24 errors x step up and down), a different noise seed for each: inside
    1 um by 2.5 s, no limit cycle, drive std <= 10 mV; and no worse than the PID's error at
    2.5 s in any of them (the PID's own 48 runs)."""
    failures, ours, theirs = [], [], []
    for i, (error, direction) in enumerate(itertools.product(SINGLE + COMBINED, ("up", "down"))):
        r = run("adaptive", direction, coupling, "realistic", seed=100 + i,
                plant=plant_with(**error))
        m = measures(r)
        if m["settled"] > MODEL_SETTLED_BY or m["cycle"] or m["drive_std"] > DRIVE_STD:
            failures.append((error, direction, m))
        p = simulate(pid, None, dict(plant_with(**error)), x_ref_of(direction), lambda t: 0.0,
                     plant_start=(STEP, 0.0, 0.0, 0.0) if direction == "down" else None,
                     coupling=coupling, sensors=sensor_values("realistic", 100 + i))
        for out, rr in ((ours, r), (theirs, p)):
            out.append((measures(rr)["settled"], metrics.abs_at(rr["time"], rr["e"], 2.5)))
    assert not failures
    # no worse than the PID: settled no later in the worst case, and at 2.5 s within the
    # noise's 0.05 um of the PID's worst error
    assert max(s for s, _ in ours) <= max(s for s, _ in theirs)
    assert max(a for _, a in ours) <= max(a for _, a in theirs) + 0.05e-6


@pytest.mark.parametrize("coupling", COUPLINGS)
def test_half_millisecond_steps(coupling):
    """The same defaults at a 0.5 ms step (realistic sensors): the step targets hold. (The
    200 kN load step then peaks at 43 um: the column's first peak, 1.47 ms after the load, is
    between 1 ms samples but on a 0.5 ms one; the PID shows the same.)"""
    for direction in ("up", "down"):
        m = measures(run("adaptive", direction, coupling, "realistic", 1, dt=5e-4))
        assert m["peak"] <= PEAK and m["settled"] <= SETTLED_FROM, m
        assert m["drive_std"] <= DRIVE_STD and not m["cycle"], m
    r = run("adaptive", LOAD, coupling, "realistic", 1, dt=5e-4)
    pid_run = run("pid", LOAD, coupling, "realistic", 1, dt=5e-4)
    ours, theirs = measures(r, T_LOAD), measures(pid_run, T_LOAD)
    assert ours["load_peak"] <= 1.02 * theirs["load_peak"] and ours["load_back"] <= LOAD_BACK


def test_estimates_do_not_drift_over_a_minute_of_noise():
    """60 s of 0.5 mm steps every 1.5 s in a Jacobi loop with realistic sensors: the dead-band
    estimates stay within 15 % of the truth (their projection bound is x4), and over its last
    30 s no estimate leaves the range it had over the first 30 s by more than noise (0.03 V)."""
    r = simulate(adaptive, None, None, lambda t: STEP if int(t // 1.5) % 2 == 0 else 0.0,
                 lambda t: 0.0, t_end=60.0, coupling="jacobi",
                 sensors=sensor_values("realistic", 7))
    t = r["time"]
    truth = {"theta1_hat": PLANT["m_r"], "theta2_hat": PLANT["m_r"] * PLANT["b_r"],
             "theta3_hat": PLANT["m_l"], "theta4_hat": PLANT["m_l"] * PLANT["b_l"]}
    first, last = t < 30.0, t >= 30.0
    for name, value in truth.items():
        assert np.max(np.abs(r[name] / value - 1.0)) < 0.15, name
        assert np.min(r[name][last]) > np.min(r[name][first]) - 0.03, name
        assert np.max(r[name][last]) < np.max(r[name][first]) + 0.03, name
    moved = [name for name in truth if np.ptp(r[name]) > 0.0]
    assert moved, "the dead band was never learned"
    assert np.max(np.abs(r["F_load_hat"])) < 2.0 * PLANT["F_s"]   # friction's range at rest
    assert np.sqrt(np.mean(r["e"][last] ** 2)) < 0.1e-6


def test_learning_the_dead_band_pays_off_on_the_next_moves():
    """Break points x0.7: after one move each way the peak of a 0.5 mm step falls by half or
    more; without learning (Gamma_u = 0) every move repeats the first one's error."""
    plant = dict(plant_with(break_points=0.7))

    def peaks(gains):
        r = simulate(adaptive, gains, plant, lambda t: STEP if int(t // 3) % 2 == 0 else 0.0,
                     lambda t: 0.0, t_end=12.0, coupling="jacobi",
                     sensors=sensor_values("realistic", 3))
        t = r["time"]
        return [metrics.peak_abs(r["e"][(t >= 3 * k) & (t < 3 * k + 3)]) for k in range(4)]

    learned, fixed = peaks(None), peaks({"Gamma_u": 0.0})
    assert max(learned[2:]) < 0.5 * min(fixed[1:])
    assert min(fixed[1:]) > 0.8 * max(fixed[1:])    # without learning: no progress


def test_the_full_state_law_fails_in_the_real_loop():
    """Why the default changed: the paper's full-state law (GAIN_SETS["full_state"], the
    previous default) with realistic sensors turns their noise into > 0.1 V of drive noise,
    and limit-cycles in a Jacobi master at its Gauss-Seidel setting."""
    gains = adaptive.GAIN_SETS["full_state"]
    r = simulate(adaptive, dict(gains, sample_delay=0.0), None, x_ref_of("up"), lambda t: 0.0,
                 coupling="gauss-seidel", sensors=sensor_values("realistic", 1))
    assert measures(r)["drive_std"] > 0.1
    r = simulate(adaptive, dict(gains, sample_delay=0.0), None, x_ref_of("up"), lambda t: 0.0,
                 coupling="jacobi")
    assert np.max(np.abs(r["v"])) == 10.0 and measures(r)["peak"] > 100e-6


# ---- the FMUs as built, in the project's master, in each coupling --------------------------
ORDERS = {"gauss-seidel": ("gauss-seidel", None), "plant-first": ("gauss-seidel",
                                                                  ["plant", "controller"]),
          "jacobi": ("jacobi", None)}


@pytest.mark.parametrize("coupling", COUPLINGS)
def test_fmus_at_their_defaults_follow_the_direct_loop(fmu_dir, coupling):
    """AgcPlant.fmu with the realistic sensor set and AdaptiveBacksteppingController.fmu at its
    defaults, a plain initialisation with x_ref = 0.5 mm as a start value (bumpless: approached
    along the prefilter), in the fmpy master: the direct loop's trajectory, to rounding."""
    from orchestrator.master.system import agc_system

    system = agc_system(require_fmu(fmu_dir, "AgcPlant"),
                        require_fmu(fmu_dir, "AdaptiveBacksteppingController"),
                        plant_start=sensor_values("realistic", 2))
    master, order = ORDERS[coupling]
    result = system.run(3.0, 1e-3, inputs={"controller.x_ref": STEP}, coupling=master,
                        order=order, record=["plant.x", "controller.x_d", "controller.v"],
                        progress=False)
    direct = run("adaptive", "up", coupling, "realistic", 2)
    x = np.asarray(result["plant.x"])
    assert np.allclose(x, direct["x"], rtol=0.0, atol=1e-12)
    m = metrics.from_result(result)
    assert m["peak_abs_e_m"] <= PEAK and m["settle_time_s"] <= SETTLED_FROM
    assert np.std(np.asarray(result["controller.v"])[-1000:]) <= DRIVE_STD


@pytest.mark.parametrize("coupling", COUPLINGS)
def test_fmus_meet_the_load_step_target_in_every_coupling(fmu_dir, coupling):
    """The 200 kN load step through the FMUs (realistic sensors, defaults): the direct loop's
    trajectory to 1e-12 m, peak <= 36 um, back within 1 um in <= 0.1 s."""
    from orchestrator.master.system import agc_system

    system = agc_system(require_fmu(fmu_dir, "AgcPlant"),
                        require_fmu(fmu_dir, "AdaptiveBacksteppingController"),
                        plant_start=sensor_values("realistic", 1))
    master, order = ORDERS[coupling]
    result = system.run(4.0, 1e-3, inputs={"controller.x_ref": STEP}, coupling=master,
                        order=order, events=[(T_LOAD, "plant.F_load", F_LOAD)],
                        record=["plant.x", "controller.x_d", "controller.v"], progress=False)
    direct = run("adaptive", LOAD, coupling, "realistic", 1)
    assert np.allclose(np.asarray(result["plant.x"]), direct["x"], rtol=0.0, atol=1e-12)
    m = metrics.from_result(result, t_load=T_LOAD)
    assert m["load_peak_abs_e_m"] <= LOAD_PEAK and m["load_recovery_s"] <= LOAD_BACK
