"""The coil commands and the mill report: ``compare``/``run``/``export-ssp`` on a coil, every
option applied or refused in one line, and ``mill-report`` on a short coil."""
import json
import zipfile

import pytest

from conftest import require_fmu
from orchestrator import cli
from orchestrator.master.results import read_csv
from orchestrator.mill import coil, stand as mill
from orchestrator.studies import mill_report

SHORT = {"kind": "coil", "description": "3 s of graphite anode",
         "electrode": "graphite", "mill": "pilot-calender", "width": 0.3,
         "disturbances": {"cw_amplitude": 0.02, "cw_wavelength": 1.0, "ecc_amplitude": 1e-6},
         "target": [[0.0, 124e-6], [2.5, 122e-6]], "speed": [[0.0, 0.5], [1.0, 0.5],
                                                              [1.5, 0.6]],
         "stop_time": 3.0, "t_settle": 1.0}


@pytest.fixture
def short_coil(tmp_path):
    path = tmp_path / "short.json"
    path.write_text(json.dumps(SHORT))
    return str(path)


@pytest.fixture
def stand_fmus(fmu_dir):
    for name in mill.stand_fmus():
        require_fmu(fmu_dir, name)
    require_fmu(fmu_dir, "PidController")
    return str(fmu_dir)


def agc(capsys, *argv):
    code = cli.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_compare_shows_the_four_modes_with_the_adaptive_controller(stand_fmus, short_coil,
                                                                   tmp_path, capsys):
    code, out, _ = agc(capsys, "compare", "--scenario", short_coil, "--fmus", stand_fmus,
                       "--sensors", "realistic", "--output-dir", tmp_path / "out")
    assert code == 0
    for mode in coil.MODES:
        assert f"| {mode} |" in out
        assert (tmp_path / "out" / f"short-{mode}.csv").is_file()
    figures = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert figures["force"]["F_max_dev_pct"] < figures["position"]["F_max_dev_pct"]
    assert (tmp_path / "out" / "short.png").stat().st_size > 10_000
    monitor = read_csv(tmp_path / "out" / "short-monitor.csv")
    assert "controller.F_load" not in monitor.names            # an input, not recorded
    assert (monitor["stand.F_m"] != monitor["stand.F"]).any()    # realistic: a noisy load cell


def test_run_one_mode_equals_its_column_in_compare(stand_fmus, short_coil, tmp_path, capsys):
    assert agc(capsys, "run", "--scenario", short_coil, "--mode", "force", "--fmus", stand_fmus,
               "--output", tmp_path / "force.csv", "--plot", tmp_path / "f.png")[0] == 0
    assert agc(capsys, "compare", "--scenario", short_coil, "--fmus", stand_fmus,
               "--output-dir", tmp_path / "all")[0] == 0
    one, both = read_csv(tmp_path / "force.csv"), read_csv(tmp_path / "all" / "short-force.csv")
    assert one.names == both.names and (one.data == both.data).all()
    assert (tmp_path / "f.png").stat().st_size > 10_000


def test_every_option_applies_to_a_coil(stand_fmus, short_coil, tmp_path, capsys):
    base = ("run", "--scenario", short_coil, "--mode", "monitor", "--fmus", stand_fmus)
    runs = {}
    for label, extra in (("default", ()), ("pid", ("--controller", "pid")),
                         ("sensors", ("--sensors", "realistic")),
                         ("set", ("--set", "stand.M=4.5e9", "--set", "gauge.Ki_gm=20",
                                  "--set", "plant.sensor_seed=5")),
                         ("step", ("--step", "5e-4")), ("stop", ("--stop-time", "2.8")),
                         ("jacobi", ("--coupling", "jacobi")), ("gains", ("--gains", "paper"))):
        path = tmp_path / f"{label}.csv"
        code, _, err = agc(capsys, *base, *extra, "--output", path)
        assert code == 0, err
        runs[label] = read_csv(path)
    default = runs["default"]
    for label in ("pid", "sensors", "set", "jacobi", "gains"):
        assert not (runs[label]["stand.h"] == default["stand.h"]).all(), label
    assert len(runs["step"]) == 2 * len(default) - 1
    assert runs["stop"].time[-1] == pytest.approx(2.8)
    assert (runs["sensors"]["plant.x_m"] != runs["sensors"]["plant.x"]).any()
    assert (runs["set"]["stand.F"] != default["stand.F"]).all()


@pytest.mark.parametrize("extra, fragment", [
    (("--sensors", "bogus"), "--sensors 'bogus': no such sensor set"),
    (("--set", "force.Kp_F=1e-6"), "--set force.*: the monitor mode has no force"),
    (("--set", "pump.x=1"), "--set 'pump.x=1': no instance 'pump'"),
    (("--set", "stand.eps_0=1.2"), "eps_0 = 1.2 must lie in (0, 1)"),
    (("--set", "stand.Mill=1"), "stand has no variable 'Mill'"),
    (("--controller", "backstepping"), "no integral action"),
    (("--gains", "fast"), "--gains 'fast': adaptive has no such gain set"),
    (("--stop-time", "2.0"), "--stop-time 2 s ends before it"),
    (("--stop-time", "0.5"), "ends before the steady-coil figures start"),
    (("--step", "7e-4"), "does not divide"),
])
def test_an_option_that_cannot_apply_is_refused_in_one_line(stand_fmus, short_coil, capsys,
                                                           extra, fragment):
    code, _, err = agc(capsys, "run", "--scenario", short_coil, "--mode", "monitor",
                       "--fmus", stand_fmus, *extra)
    assert code == 2 and "Traceback" not in err
    assert fragment in err, err
    assert all(line.startswith("agc-cosim: error: ") for line in err.strip().splitlines())


def test_export_ssp_of_a_coil_carries_its_events(stand_fmus, short_coil, tmp_path, capsys):
    code, out, err = agc(capsys, "export-ssp", "--scenario", short_coil, "--mode", "monitor",
                         "--fmus", stand_fmus, "--sensors", "realistic", "--output",
                         tmp_path / "stand.ssp")
    assert code == 0, err
    with zipfile.ZipFile(tmp_path / "stand.ssp") as archive:
        ssd = archive.read("SystemStructure.ssd").decode()
    assert "gauge::h_ref" in ssd and "stand::v_strip" in ssd      # ecos' scenario
    scenario = json.loads((tmp_path / "stand-scenario.json").read_text())
    events = {(e["model"], e["variable"]) for e in scenario["events"]}
    assert events == {("gauge", "h_ref"), ("stand", "v_strip")}
    assert any(e["variable"] == "h_ref" and e["time"] == pytest.approx(2.5)
               for e in scenario["events"])
    assert agc(capsys, "export-ssp", "--stand", short_coil, "--coupling", "jacobi", "--fmus",
               stand_fmus, "--output", tmp_path / "x.ssp")[0] == 2


def test_the_loop_commands_refuse_coil_options(capsys):
    code, _, err = agc(capsys, "run", "--scenario", "step-up")
    assert code == 2 and "run needs --controller" in err
    code, _, err = agc(capsys, "run", "--scenario", "step-up", "--controller", "pid", "--mode",
                       "force")
    assert code == 2 and "--mode is for a coil scenario" in err
    code, _, err = agc(capsys, "compare", "--scenario", "step-up", "--controller", "pid")
    assert code == 2 and "compare runs a loop scenario with all three" in err
    code, _, err = agc(capsys, "export-ssp", "--stand", "coil-3O", "--output", "x.ssp")
    assert code == 2 and "unknown scenario 'coil-3O' (did you mean coil-30" in err


def test_the_mill_report_on_a_short_coil(stand_fmus, short_coil, tmp_path, monkeypatch):
    monkeypatch.setattr(mill_report, "SEEDS", (1,))
    short = coil.load(short_coil)
    monkeypatch.setattr(mill_report, "NOISE_FROM", 1.0)
    monkeypatch.setattr(mill_report, "NOISE_STOP", 3.0)
    monkeypatch.setattr(mill_report, "MODULUS_RATIOS", (1.0, 1.3))
    report = mill_report.generate(stand_fmus, tmp_path / "mill.md", jobs=1, coils=[short])
    text = (tmp_path / "mill.md").read_text()
    for fragment in ("## short", "| monitor, adaptive |", "| monitor, pid |", "| force |",
                     "## Noise transfer", "| thickness gauge |", "eccentricity trap",
                     "Fixed-force rolling"):
        assert fragment in text
    assert (tmp_path / "figures" / "mill-short.png").is_file()
    assert (tmp_path / "figures" / "mill-noise-transfer.png").is_file()
    table = report["short"]["table"]
    assert table["force"]["F_max_dev_pct"] < table["monitor, adaptive"]["F_max_dev_pct"]
    gains = report["noise"]["gains"]
    assert 0.0 < gains["thickness gauge"] and 0.0 < gains["load cell"]
    # the modulus section: on the mill as modelled it is the table's own run (seed 1), and its
    # verdict names the first mill whose force ran away in its own rows
    section = text.split("## How exact the mill modulus must be", 1)[1].split("\n## ", 1)[0]
    rows = [[c.strip() for c in line.strip("|").split("|")] for line in section.splitlines()
            if line.startswith("| 1.")]
    assert [r[0] for r in rows] == ["1.00", "1.30"]
    assert rows[0][1] == f"{table['monitor, adaptive']['h_2sigma_um']:.3f}"
    away = [r[0] for r in rows if float(r[3]) > mill_report.RUNAWAY_PCT]
    assert (f"at {away[0]} times its model the loop runs away" in section) if away else \
        ("no loop runs away" in section)
