"""orchestrator.identify.stand: the mill modulus from a kiss test, the compaction law (Meyer et
al. 2017) from noisy porosity points made by the RollStand FMU, with honest intervals."""
import numpy as np
import pytest

from conftest import require_fmu
from fmu_plant import stand as stand_model
from orchestrator.mill import coil
from orchestrator.identify import stand
from orchestrator.master.fmi import CosimError

START = {**stand_model.DEFAULTS, **coil.electrode("graphite")}


def test_kiss_test_gives_the_mill_modulus_and_the_zero_point():
    rng = np.random.default_rng(4)
    M, offset = 4.3e9, 1.02e-3
    x = np.linspace(offset - 50e-6, offset + 400e-6, 60)
    F = M * np.maximum(0.0, x - offset) + rng.normal(0.0, 2e3, x.size)
    fitted = stand.kiss(x, F, 2e3, START)
    r = fitted.result
    for name, true in (("M", M), ("gap_offset", offset)):
        low, high = r.interval(name)
        assert low <= true <= high, (name, low, true, high)
        assert r.verdict[name][0] == "identified"
    assert abs(r.value[r.index("M")] / M - 1) < 0.005
    with pytest.raises(CosimError, match="does not rise"):
        stand.kiss(x, -F, 2e3, START)


@pytest.fixture(scope="module")
def clean_points(fmu_dir):
    """Ten line loads from 0.5 to 6 times the nominal gamma_c (geometric), through the
    RollStand FMU, with a stand 20 % off the nominal compaction (the truth)."""
    truth = {**START, "eps_min": 0.216, "gamma_c": 0.8e6}
    forces = np.geomspace(0.5, 6.0, 10) * START["gamma_c"] * truth["width"]
    positions = stand.positions_for(forces, truth)
    points = stand.points_from_fmu(require_fmu(fmu_dir, "RollStand"), positions,
                                   {k: v for k, v in truth.items()
                                    if v != stand_model.DEFAULTS[k]})
    np.testing.assert_allclose(points["F"], forces, rtol=1e-9)   # the FMU agrees with positions_for
    return truth, points


def test_compaction_from_ten_noisy_porosity_points(clean_points):
    """Porosity within +-0.5 pp (uniform: a standard deviation of 0.29 pp), 20 seeds:
    eps_min and gamma_c within 5 %, the true values inside their 95 % intervals in at least
    90 % of the cases."""
    truth, points = clean_points
    errors = []
    inside = 0
    sigma = 0.005 / np.sqrt(3.0)
    for seed in range(20):
        rng = np.random.default_rng(seed)
        eps = points["eps"] + rng.uniform(-0.005, 0.005, points["eps"].size)
        fitted = stand.compaction(points["q"], {"eps": eps}, {"eps": sigma}, START)
        r = fitted.result
        for name in ("eps_min", "gamma_c"):
            errors.append(abs(r.value[r.index(name)] / truth[name] - 1))
            low, high = r.interval(name)
            inside += low <= truth[name] <= high
            assert r.verdict[name][0] == "identified"
        bound = stand.cramer_rao(fitted)
        assert bound["gamma_c"] < 0.08
    print(f"compaction: largest error {100 * max(errors):.2f} %, {inside} of 40 true values "
          f"inside the 95 % interval; Cramer-Rao 95 %: eps_min {100 * bound['eps_min']:.2f} %, "
          f"gamma_c {100 * bound['gamma_c']:.2f} %")
    assert max(errors) < 0.05
    assert inside >= 36


def test_springback_and_eps_min_are_not_separated_by_porosity_alone(clean_points):
    truth, points = clean_points
    rng = np.random.default_rng(1)
    eps = points["eps"] + rng.normal(0.0, 0.005, points["eps"].size)
    fitted = stand.compaction(points["q"], {"eps": eps}, {"eps": 0.005}, START,
                              ("eps_min", "gamma_c", "springback"))
    verdict = fitted.result.verdict
    assert verdict["springback"][0] == "not identified"
    # the thickness in the gap beside the exit's separates them
    with_gap = stand.compaction(points["q"], {"eps": eps, "h_gap": points["h_gap"]
                                              + rng.normal(0.0, 0.5e-6, points["q"].size)},
                                {"eps": 0.005, "h_gap": 0.5e-6}, START,
                                ("eps_min", "gamma_c", "springback"))
    assert with_gap.result.verdict["eps_min"][0] == "identified"


def test_identify_stand_on_the_command_line(clean_points, tmp_path):
    """Kiss test and compaction points as CSV in, the JSON and the report out; a missing
    column is one line, exit 2."""
    import json
    import subprocess
    import sys

    from conftest import ROOT

    truth, points = clean_points
    rng = np.random.default_rng(9)
    csv = tmp_path / "points.csv"
    eps = points["eps"] + rng.uniform(-0.005, 0.005, points["eps"].size)
    np.savetxt(csv, np.column_stack([points["q"], eps]), delimiter=",", header="q,eps",
               comments="")
    cli = [sys.executable, "-m", "orchestrator.cli", "identify", "stand"]
    out = tmp_path / "out"
    done = subprocess.run(cli + ["--points", str(csv), "--q-column", "q", "--eps-column", "eps",
                                 "--eps-noise", str(0.005 / np.sqrt(3)), "--output-dir", str(out)],
                          capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert done.returncode == 0, done.stderr
    record = json.loads((out / "identified-stand.json").read_text())
    assert abs(record["parameters"]["gamma_c"]["value"] / truth["gamma_c"] - 1) < 0.05
    assert "## Parameters" in (out / "report.md").read_text()
    assert (out / "figures" / "compaction.png").is_file()
    kiss = tmp_path / "kiss.csv"
    x = np.linspace(1.0e-3, 1.3e-3, 40)
    np.savetxt(kiss, np.column_stack([x, 5e9 * np.maximum(0, x - 1.05e-3)
                                      + rng.normal(0, 1e3, 40)]), delimiter=",",
               header="plant.x,stand.F", comments="")
    done = subprocess.run(cli + ["--kiss", str(kiss), "--output-dir", str(out)],
                          capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert done.returncode == 0, done.stderr
    assert "M " in done.stdout and "identified" in done.stdout
    done = subprocess.run(cli + ["--kiss", str(kiss), "--force-column", "F",
                                 "--output-dir", str(out)],
                          capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert done.returncode == 2 and "no column 'F'" in done.stderr
    assert "Traceback" not in done.stderr
