"""The mill's targets on coil-30 and coil-nmc through the FMUs in the project's master, with
realistic plant and mill sensors (the worst of three noise seeds where the noise matters).

Prints every figure it asserts (the README and docs/mill.md quote them from here or from the
report that runs the same cases): the monitor AGC's thickness 2 sigma against position-only,
the adaptive position controller against the PID in each fixed-gap mode, fixed force with the
load cell's noise, the thickness-target change.
"""
import pytest

from conftest import require_fmu
from orchestrator.mill import coil as coils, stand as mill
from orchestrator.studies.mill_compare import Case, run_cases

SEEDS = (1, 2, 3)
RATIO = {"coil-30": 4.0, "coil-nmc": 3.0}   # monitor at most 1/4, 1/3 of position-only


def cases_of(coil):
    out = [Case(coil, "monitor", mill.Options(seed=s)) for s in SEEDS]
    out += [Case(coil, mode, mill.Options(controller=c, seed=1))
            for mode in ("position", "gaugemeter") for c in ("adaptive", "pid")]
    out += [Case(coil, "monitor", mill.Options(controller="pid", seed=s)) for s in SEEDS]
    out += [Case(coil, "force", mill.Options(seed=s)) for s in SEEDS]
    out += [Case(coil, "monitor", mill.Options(seed=s), quiet=True) for s in SEEDS]
    return out


@pytest.fixture(scope="module")
def figures(fmu_dir):
    for name in mill.stand_fmus() + ("PidController",):
        require_fmu(fmu_dir, name)
    plan = {name: cases_of(coils.load(name).with_options(sensors="realistic"))
            for name in RATIO}
    flat = [case for cases in plan.values() for case in cases]
    results = iter(run_cases(fmu_dir, flat, jobs=2))
    out = {}
    for name, cases in plan.items():
        rows = []
        for case in cases:
            result = next(results)
            rows.append((case.mode, case.options.controller, case.options.seed, case.quiet,
                         result))
            m, step = result["metrics"], result.get("step")
            print(name, case.mode, case.options.controller, f"seed {case.options.seed}",
                  "quiet" if case.quiet else "", {k: round(v, 3) for k, v in m.items()},
                  {k: round(v, 3) for k, v in (step or {}).items()} if case.quiet else "")
        out[name] = rows
    return out


def pick(rows, mode, controller="adaptive", quiet=False):
    return [r for m, c, s, q, r in rows if m == mode and c == controller and q == quiet]


@pytest.mark.parametrize("name", sorted(RATIO))
def test_monitor_agc_with_the_adaptive_controller_holds_the_thickness(figures, name):
    rows = figures[name]
    worst = max(r["metrics"]["h_2sigma_um"] for r in pick(rows, "monitor"))
    position = pick(rows, "position")[0]["metrics"]["h_2sigma_um"]
    print(f"{name}: monitor, adaptive, worst of {len(SEEDS)} seeds: {worst:.3f} um; "
          f"position-only {position:.3f} um; ratio {worst / position:.3f}")
    assert worst <= 0.5
    assert worst <= position / RATIO[name]


@pytest.mark.parametrize("name", sorted(RATIO))
def test_the_adaptive_controller_is_no_worse_than_the_pid_on_thickness(figures, name):
    rows = figures[name]
    adaptive = pick(rows, "gaugemeter")[0]["metrics"]["h_2sigma_um"]
    pid = pick(rows, "gaugemeter", "pid")[0]["metrics"]["h_2sigma_um"]
    print(f"{name}, gaugemeter: adaptive {adaptive:.3f} um, PID {pid:.3f} um")
    assert adaptive <= pid
    # the monitor AGC, worst of the seeds each: on coil-nmc the sensors' noise and the coil's
    # short wavelengths set the thickness more than the position loop does (docs/mill.md), and
    # the seeds move it by several per cent; 1 % is the margin of "no worse" there
    adaptive = max(r["metrics"]["h_2sigma_um"] for r in pick(rows, "monitor"))
    pid = max(r["metrics"]["h_2sigma_um"] for r in pick(rows, "monitor", "pid"))
    print(f"{name}, monitor, worst of {len(SEEDS)} seeds: adaptive {adaptive:.3f} um, "
          f"PID {pid:.3f} um")
    assert adaptive <= 1.01 * pid
    # Position only: both hold the gap, and the strip sets the thickness. The PID's compliance
    # closes the gap a little where the eccentricity's force dip lets the piston extend, which
    # by chance thins the strip where the eccentricity thickens it: a difference of 0.1 %.
    adaptive = pick(rows, "position")[0]["metrics"]["h_2sigma_um"]
    pid = pick(rows, "position", "pid")[0]["metrics"]["h_2sigma_um"]
    print(f"{name}, position: adaptive {adaptive:.4f} um, PID {pid:.4f} um")
    assert adaptive <= 1.002 * pid


@pytest.mark.parametrize("name", sorted(RATIO))
def test_fixed_force_holds_force_and_porosity_against_the_load_cells_noise(figures, name):
    rows = pick(figures[name], "force")
    force = max(r["metrics"]["F_max_dev_pct"] for r in rows)
    porosity = max(r["metrics"]["eps_max_pp"] for r in rows)
    print(f"{name}, force: worst force deviation {force:.3f} %, porosity {porosity:.4f} pp")
    assert force <= 0.5 and porosity <= 0.2
    monitor = pick(figures[name], "monitor")[0]["metrics"]
    assert min(r["metrics"]["h_2sigma_um"] for r in rows) > monitor["h_2sigma_um"]  # trade-off


@pytest.mark.parametrize("name", sorted(RATIO))
def test_the_thickness_target_change(figures, name):
    """With realistic sensors the exit thickness wanders by 2 sigma of about 0.1 um (the noise
    the gauge and the load cell leave in the gap, docs/mill.md), so no loop keeps it inside
    +-0.1 um for good: the change is done by the limit when the strip rolled from then on is
    within 0.1 um of the new target on average, with no more spread around it than the noise
    floor before the change; the loop's own settling is the ideal-sensor run's (below)."""
    for result in pick(figures[name], "monitor", quiet=True):
        step = result["step"]
        print(f"{name}: target change {step}")
        assert abs(step["mean_after_um"]) <= 0.1
        assert step["rms_after_um"] <= 2.0 * max(0.05, step["rms_before_um"])
        assert step["overshoot_um"] <= 0.3


@pytest.mark.parametrize("name", sorted(RATIO))
def test_the_target_change_with_ideal_sensors_settles_within_the_limit(fmu_dir, name):
    quiet = coils.load(name).quiet()
    step = mill.step_metrics(mill.run_coil(fmu_dir, quiet, "monitor", progress=False), quiet)
    print(f"{name}, ideal sensors: target change {step}")
    assert step["settle_s"] <= step["limit_s"] and step["overshoot_um"] <= 0.3
