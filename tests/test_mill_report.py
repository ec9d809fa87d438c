"""orchestrator.studies.mill_report: ``agc-cosim compare --scenario coil-...`` and its files."""
import json

import pytest

from conftest import require_fmu
from orchestrator import cli
from orchestrator.mill import coil, stand as mill


@pytest.fixture
def short_coil(monkeypatch):
    short = {**coil.COILS["coil-30"], "stop_time": 3.0, "t_change": 2.5, "t_settle": 1.0,
             "speed": [(0.0, 0.5)]}
    monkeypatch.setitem(coil.COILS, "coil-short", short)
    return "coil-short"


def test_compare_shows_the_four_modes_side_by_side(fmu_dir, short_coil, tmp_path, capsys):
    for name in mill.STAND_FMUS:
        require_fmu(fmu_dir, name)
    code = cli.main(["compare", "--scenario", short_coil, "--fmus", str(fmu_dir),
                     "--output-dir", str(tmp_path)])
    assert code == 0
    table = capsys.readouterr().out
    for mode in coil.MODES:
        assert f"| {mode} |" in table
        assert (tmp_path / f"{short_coil}-{mode}.csv").is_file()
    figures = json.loads((tmp_path / "metrics.json").read_text())
    assert figures["force"]["F_max_dev_pct"] < figures["position"]["F_max_dev_pct"]
    assert (tmp_path / f"{short_coil}.png").stat().st_size > 10_000


def test_export_ssp_of_an_unknown_coil_is_one_line(capsys):
    assert cli.main(["export-ssp", "--stand", "coil-3O", "--output", "x.ssp"]) == 2
    err = capsys.readouterr().err
    assert "unknown coil" in err and "coil-30" in err and "Traceback" not in err


def test_export_ssp_needs_a_controller_or_a_stand(capsys):
    assert cli.main(["export-ssp", "--output", "x.ssp"]) == 2
    assert "--controller" in capsys.readouterr().err


def test_run_one_mode_of_a_coil_equals_its_column_in_compare(fmu_dir, short_coil, tmp_path,
                                                              capsys):
    """``run --scenario COIL --mode MODE`` is the same run as that mode in ``compare``."""
    from orchestrator.master.results import read_csv

    code = cli.main(["run", "--scenario", short_coil, "--mode", "force", "--fmus", str(fmu_dir),
                     "--output", str(tmp_path / "force.csv"), "--plot", str(tmp_path / "f.png")])
    assert code == 0
    out = capsys.readouterr().out
    assert "| force |" in out and "| monitor |" not in out
    assert cli.main(["compare", "--scenario", short_coil, "--fmus", str(fmu_dir),
                     "--output-dir", str(tmp_path / "all")]) == 0
    capsys.readouterr()
    one, both = read_csv(tmp_path / "force.csv"), read_csv(tmp_path / "all" / f"{short_coil}-force.csv")
    assert one.names == both.names and (one.data == both.data).all()
    assert (tmp_path / "f.png").stat().st_size > 10_000


def test_run_without_a_controller_is_one_line(capsys):
    assert cli.main(["run", "--scenario", "step-up"]) == 2
    err = capsys.readouterr().err
    assert "run needs --controller" in err and "Traceback" not in err
    assert cli.main(["run", "--scenario", "step-up", "--controller", "pid", "--mode", "force"]) == 2
    assert "--mode is for a coil scenario" in capsys.readouterr().err
