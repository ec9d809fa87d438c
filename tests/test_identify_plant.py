"""orchestrator.identify.plant: the cylinder fitted to logs the plant FMU made with its realistic
sensors, from nominal values 30 % off; honest intervals, undeterminable parameters said, a
held-out closed-loop log predicted; and the command line around it.

One seed here (the benchmark ``benchmarks/bench_identify.py`` runs the seed study and times
the fit)."""
import json
import subprocess
import sys

import numpy as np
import pytest

from conftest import ROOT, require_fmu
from fmu_plant import physics
from orchestrator.identify import model, plant, synthetic

SIGMA_X = float(np.hypot(5e-8, 1e-7 / np.sqrt(12)))   # the realistic encoder, one sample
SIGMA_P = 4e4
#: the issue's tolerances, relative
TOLERANCE = {"b_r": 0.02, "b_l": 0.02, "m_r": 0.02, "m_l": 0.02, "F_c": 0.05, "F_s": 0.05,
             "sigma2": 0.10, "C_t": 0.10, "beta_e": 0.10, "m_c": 0.10}


@pytest.fixture(scope="module")
def machine(fmu_dir):
    """Seed 0's plant, its designed logs (a 1.5 kN load-cell bias on the loaded one) and the
    held-out closed loop."""
    require_fmu(fmu_dir, "AgcPlant")
    require_fmu(fmu_dir, "AdaptiveBacksteppingController")
    truth = synthetic.draw_truth(0)
    logs = synthetic.logs(fmu_dir, truth, 0, load_bias=1500.0)
    return truth, logs, synthetic.held_out(fmu_dir, truth, 0)


@pytest.fixture(scope="module")
def physics_module(fmu_dir):
    return model.plant_physics(require_fmu(fmu_dir, "AgcPlant"))


def test_the_designed_experiments_determine_the_plant(machine, physics_module):
    truth, logs, held = machine
    start = dict(physics.DEFAULTS)
    names = plant.parse_fit([",".join(synthetic.UNKNOWN)], start)
    fitted = plant.identify(physics_module, logs, names, start, SIGMA_X, SIGMA_P, jobs=2)
    r = fitted.result
    print(f"fit: {r.seconds:.1f} s, {r.evaluations} simulations of a log, chi^2 per residual "
          f"{r.chi2 / r.n_residuals:.4f}, model {fitted.physics_origin}")
    for name in synthetic.UNKNOWN:
        i = r.index(name)
        error = r.value[i] / truth[name] - 1
        low, high = r.interval(name)
        print(f"  {name:7s} error {100 * error:+.4f} %, 95 % interval +-"
              f"{100 * 1.96 * r.std[i] / abs(r.value[i]):.4f} %")
        assert r.verdict[name][0] == "identified", (name, r.verdict[name])
        assert abs(error) < TOLERANCE.get(name, 0.10), name
        assert low <= truth[name] <= high, (name, low, truth[name], high)
    hold = r.index("ident-hold.F0")   # the load cell's bias, found
    assert abs(r.value[hold] + 1500.0) < 3 * r.std[hold] + 1.0
    assert 0.97 < r.chi2 / r.n_residuals < 1.03
    predicted = plant.predict(physics_module, fitted, [held])[0]
    print(f"held out {held.name}: {predicted['x_rms'] * 1e6:.3f} um RMS")
    assert predicted["x_rms"] < 2e-6
    nominal = plant.PlantFit(r, dict(physics.DEFAULTS), {}, [], [], sigma_x=SIGMA_X,
                             sigma_p=SIGMA_P)
    assert plant.predict(physics_module, nominal, [held])[0]["x_rms"] > 10e-6  # it matters


def test_parameters_the_data_cannot_separate_are_said_so(machine, physics_module):
    """The bulk modulus and the oil volume enter only as 4 beta_e / V_t; the bristle
    stiffness and damping barely show in slow motion: never silently "fitted"."""
    truth, logs, _ = machine
    start = {**physics.DEFAULTS, **truth}
    prbs = [log for log in logs if log.name == "ident-prbs"][0]
    window = type(prbs)(**{**prbs.__dict__, **{k: getattr(prbs, k)[:2500] for k in
                                                ("t", "v", "x", "p", "load")}})
    names = plant.parse_fit(["beta_e,V_t"], start)
    fitted = plant.identify(physics_module, [window], names, start, SIGMA_X, SIGMA_P,
                            check_excitation=False, max_evaluations=8)
    for name in ("beta_e", "V_t"):
        verdict, why = fitted.result.verdict[name]
        assert verdict == "not identified", (name, why)
    assert any("beta_e is not identified" in w for w in fitted.warnings)
    assert "beta_e" not in fitted.result.identified()
    ramps = [log for log in logs if log.name == "ident-ramps"][0]
    slow = type(ramps)(**{**ramps.__dict__, **{k: getattr(ramps, k)[:3000] for k in
                                                ("t", "v", "x", "p", "load")}})
    fitted = plant.identify(physics_module, [slow], plant.parse_fit(["sigma0,sigma1"], start),
                            start, SIGMA_X, SIGMA_P, max_evaluations=8)
    said = {**fitted.dropped, **{n: v[1] for n, v in fitted.result.verdict.items()
                                 if v[0] != "identified"}}
    assert "sigma1" in said, fitted.result.verdict


def test_identify_plant_on_the_command_line(machine, fmu_dir, tmp_path):
    """Logs as CSV files in, the .ssv, the JSON, the report with its figures out; the .ssv
    then runs the loop; a log without the columns asked for is one line, exit 2."""
    truth, logs, held = machine
    ramps = logs[0]
    csv = tmp_path / "ident-ramps.csv"
    columns = {"time": ramps.t, "plant.v": ramps.v, "plant.x_m": ramps.x, "plant.p_L_m": ramps.p,
               "plant.F_load": ramps.load}
    np.savetxt(csv, np.column_stack(list(columns.values()))[:6001], delimiter=",",
               header=",".join(f'"{n}"' for n in columns), comments="")
    others = [f"--set=plant.{n}={truth[n]!r}" for n in synthetic.UNKNOWN
              if n not in ("b_r", "m_r", "b_l", "m_l")]
    out = tmp_path / "out"
    cli = [sys.executable, "-m", "orchestrator.cli"]
    done = subprocess.run(cli + ["identify", "plant", "--data", str(csv), "--fmus", str(fmu_dir),
                                 "--name", "my-cylinder", "--output-dir", str(out),
                                 "--jobs", "1"] + others,
                          capture_output=True, text=True, cwd=ROOT, timeout=900)
    assert done.returncode == 0, done.stderr
    record = json.loads((out / "my-cylinder.json").read_text())
    for name in ("b_r", "m_r"):           # the first 6 s drive right only
        entry = record["parameters"][name]
        assert entry["status"] == "identified"
        assert abs(entry["value"] / truth[name] - 1) < 0.02
        assert entry["interval"][0] < entry["value"] < entry["interval"][1]
    assert set(record["fit"]["not_fitted"]) == {"b_l", "m_l"}
    assert "b_l is not fitted: these logs do not excite it" in done.stderr
    ssv = (out / "my-cylinder.ssv").read_text()
    assert 'name="b_r"' in ssv and "fitted:" in ssv
    report = (out / "report.md").read_text()
    for heading in ("## Parameters", "## Correlations", "## Measured and fitted",
                    "## The closed loop on the nominal and on the fitted plant"):
        assert heading in report
    assert (out / "figures" / "ident-ramps.png").stat().st_size > 10_000
    assert (out / "figures" / "closed-loop.png").is_file()
    done = subprocess.run(cli + ["run", "--scenario", "step-up", "--controller", "adaptive",
                                 "--fmus", str(fmu_dir), "--stop-time", "0.5", "--parameters",
                                 str(out / "my-cylinder.ssv"), "--controller-nominal"],
                          capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert done.returncode == 0, done.stderr
    done = subprocess.run(cli + ["identify", "plant", "--data", f"{csv}:p=pressure",
                                 "--fmus", str(fmu_dir), "--output-dir", str(out)],
                          capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert done.returncode == 2 and "Traceback" not in done.stderr
    assert "no p column 'pressure'" in done.stderr
