"""orchestrator.master.results: the recording and its CSV, which must read back as fmpy's would."""
import numpy as np
import pytest
from fmpy.util import read_csv as fmpy_read_csv

from orchestrator.master.fmi import CosimError
from orchestrator.master.results import Result, read_csv


@pytest.fixture
def result():
    t = np.linspace(0.0, 1.0, 11)
    data = np.column_stack([t, np.sin(t), 1e-7 * t**3, np.full_like(t, np.inf)])
    return Result(["time", "plant.x", "controller.x_d", "plant.q_L"], data)


def test_columns_by_name(result):
    assert result["plant.x"][3] == np.sin(result.time[3])
    assert "plant.x" in result and len(result) == 11
    with pytest.raises(CosimError, match="did you mean plant.x"):
        result["plant.xx"]


def test_first_column_must_be_time():
    with pytest.raises(CosimError, match="'time'"):
        Result(["x"], np.zeros((2, 1)))
    with pytest.raises(CosimError, match="does not match"):
        Result(["time", "x"], np.zeros((2, 3)))


def test_csv_follows_fmpy(result, tmp_path):
    path = result.write_csv(tmp_path / "sub" / "run.csv")
    header = path.read_text().splitlines()[0]
    assert header == '"time","plant.x","controller.x_d","plant.q_L"'
    back = fmpy_read_csv(path)
    assert back.dtype.names == tuple(result.names)
    for name in result.names:  # every value reads back exactly, inf included
        np.testing.assert_array_equal(back[name], result[name])


def test_csv_round_trip_and_structured(result, tmp_path):
    again = read_csv(result.write_csv(tmp_path / "run.csv"))
    np.testing.assert_array_equal(again.data, result.data)
    structured = result.to_structured()
    np.testing.assert_array_equal(structured["controller.x_d"], result["controller.x_d"])
    with pytest.raises(CosimError, match="not found"):
        read_csv(tmp_path / "missing.csv")
