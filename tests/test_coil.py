"""orchestrator.mill.coil: coils, electrodes and mills as data files, checked one line a mistake."""
import json

import pytest

from fmu_plant import stand
from orchestrator.experiment import files
from orchestrator.master.fmi import CosimError
from orchestrator.mill import coil

USER_COIL = {
    "kind": "coil", "description": "a user's coil",
    "electrode": {"base": "graphite", "gamma_c": 8.0e5, "coating_thickness": 75e-6},
    "mill": {"base": "pilot-calender", "M": 4.0e9, "cylinder": {"C_t": 1.2e-10}},
    "width": 0.25, "disturbances": {"cw_amplitude": 0.01, "cw_wavelength": 2.0},
    "target": [[0.0, 118e-6], [4.0, 116e-6]], "speed": [[0.0, 0.4], [2.0, 0.6]],
    "stop_time": 6.0, "t_settle": 1.0,
}


def write(tmp_path, data, name="my-coil.json"):
    path = tmp_path / name
    path.write_text(json.dumps(data))
    return path


@pytest.mark.parametrize("name", coil.coil_names())
def test_the_shipped_coils_load_and_their_stand_is_valid(name):
    c = coil.load(name)
    assert stand.validate_parameters(c.stand_params()) == []
    assert 0 < c.t_settle < c.t_change < c.stop_time
    assert c.electrode_name in files.shipped("electrodes")
    assert c.mill_name in files.shipped("mills")


@pytest.mark.parametrize("folder", ["electrodes", "mills"])
def test_every_shipped_value_has_its_source(folder):
    for name in files.shipped(folder):
        data = files.read_json(files.DATA / folder / f"{name}.json", folder)
        schema = coil.electrode_schema() if folder == "electrodes" else coil.mill_schema()
        assert files.problems(data, schema) == []
        values = [k for k in data if k not in ("description", "sources")]
        assert set(values) <= set(data["sources"]), f"{name}: no source for " \
            f"{sorted(set(values) - set(data['sources']))}"


def test_a_users_coil_by_path_with_inline_variants(tmp_path):
    c = coil.load(write(tmp_path, USER_COIL))
    assert c.name == "my-coil" and c.electrode_name == "graphite, modified"
    p = c.stand_params()
    assert (p["gamma_c"], p["coating_thickness"], p["eps_0"]) == (8.0e5, 75e-6, 0.50)
    assert (p["M"], p["gauge_distance"], p["width"]) == (4.0e9, 1.0, 0.25)
    assert c.cylinder == {"C_t": 1.2e-10}
    assert (c.h_target, c.t_change, c.h_change) == (118e-6, 4.0, 116e-6)
    assert c.speed_at(1.0) == pytest.approx(0.5) and c.speed_at(9.0) == 0.6
    assert c.target_at(3.9) == 118e-6 and c.target_at(4.0) == 116e-6


@pytest.mark.parametrize("change, fragment", [
    ({"sped": []}, "unknown key 'sped' (did you mean speed?)"),
    ({"mill": {"base": "pilot-calender", "M": -5e9}}, "mill.M = -5000000000.0 must be > 0"),
    ({"mill": "pilot-calendar"}, "unknown mill 'pilot-calendar' (did you mean pilot-calender?)"),
    ({"electrode": {"base": "graphite", "gama_c": 1e6}}, "unknown key 'gama_c' (did you mean "
                                                         "gamma_c?)"),
    ({"speed": [[0.0, 0.5], [3.0, 0.6], [2.0, 0.7]]}, "speed[2] at t = 2 s comes after t = 3 s"),
    ({"target": [[1.0, 118e-6]]}, "target[0] at t = 1 s: the timeline starts at t = 0"),
    ({"target": [[0.0, 50e-6]]}, "target[0] = 50 um: thinner than the strip at infinite line"),
    ({"target": [[0.0, 200e-6]]}, "target[0] = 200 um: thicker than the entry strip"),
    ({"disturbances": {"cw_amplitude": 1.0}}, "cw_amplitude = 1.0 must be < 1"),
    ({"electrode": {"base": "nmc", "eps_min": 0.6}}, "eps_min = 0.6 must be >= 0 and < eps_0"),
    ({"step_size": 0.0007}, "step size 0.0007 does not divide the run length 6.0"),
    ({"stop_time": 3.0}, "target[1:] at t = 4 s: the stop time 3 s ends before it"),
    ({"sensors": "perfect"}, "sensors = 'perfect' is not one of ideal, realistic"),
    ({"start_values": {"pump": {}}}, "unknown key 'pump'"),
    ({"width": float("nan")}, "width = nan is not finite"),
])
def test_each_mistake_is_one_line_saying_where(tmp_path, change, fragment):
    path = write(tmp_path, {**USER_COIL, **change})
    with pytest.raises(CosimError) as error:
        coil.load(path)
    lines = str(error.value).splitlines()
    assert all(line.startswith("coil my-coil: ") for line in lines), lines
    assert any(fragment in line for line in lines), lines


def test_several_mistakes_give_one_line_each(tmp_path):
    path = write(tmp_path, {**USER_COIL, "width": -1.0, "t_setle": 1.0, "stop_time": "6"})
    lines = str(pytest.raises(CosimError, coil.load, path).value).splitlines()
    assert len(lines) == 3
    assert {line.split(": ", 1)[1].split(" ")[0] for line in lines} == \
        {"stop_time", "unknown", "width"}


def test_a_loop_scenario_is_not_a_coil_and_a_coil_is_not_a_loop():
    from orchestrator.experiment import scenario

    with pytest.raises(CosimError, match="step-up is a loop scenario, not a coil"):
        coil.load("step-up")
    with pytest.raises(CosimError, match="coil-30 is a coil scenario, not a loop"):
        scenario.load("coil-30")
    assert set(coil.coil_names()) == {"coil-30", "coil-nmc"}
    assert {"coil-30", "step-up"} <= {name for name, *_ in scenario.catalog()}


def test_options_are_checked_as_the_file_is():
    c = coil.load("coil-30")
    assert c.with_options(step_size=5e-4).step_size == 5e-4
    with pytest.raises(CosimError, match="--stop-time 6 s ends before them"):
        c.with_options(stop_time=6.0)
    with pytest.raises(CosimError, match="--sensors 'bogus': no such sensor set"):
        c.with_options(sensors="bogus")
    with pytest.raises(CosimError, match="does not divide"):
        c.with_options(step_size=3e-3)
    assert c.with_options(sensors="realistic").plant_sensor_values()["x_quantum"] == 1e-7
    assert c.plant_sensor_values() == {} and c.stand_sensor_values() == {}


def test_the_mills_own_sensors_win_when_realistic(tmp_path):
    data = {**USER_COIL, "mill": {"base": "pilot-calender", "sensors": {"gauge_noise": 0.1e-6,
                                                                        "x_quantum": 5e-8}}}
    c = coil.load(write(tmp_path, data)).with_options(sensors="realistic")
    assert c.stand_sensor_values()["gauge_noise"] == 0.1e-6
    assert c.stand_sensor_values()["load_cell_noise"] == 1e-3     # the realistic set's
    assert c.plant_sensor_values()["x_quantum"] == 5e-8


def test_quiet_keeps_everything_but_the_disturbances():
    c = coil.load("coil-30")
    q = c.quiet()
    assert q.stand_params()["cw_amplitude"] == 0.0 and q.stand_params()["ecc_amplitude"] == 0.0
    assert q.stand_params()["cw_wavelength"] == c.stand_params()["cw_wavelength"]
    assert (q.target, q.speed) == (c.target, c.speed)


def test_every_mode_is_either_a_gauge_mode_or_the_force_loop():
    for mode, spec in coil.MODES.items():
        assert spec.get("force") or spec["gauge_mode"] in (0.0, 1.0, 2.0), mode
