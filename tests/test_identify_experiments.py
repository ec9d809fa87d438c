"""The designed commissioning experiments: plant scenarios with ramps, chirps and PRBS, run on
the plant FMU into logs whose rows hold the command applied over the next step; what each
excites, checked by the Fisher information of its own log."""
import subprocess
import sys

import numpy as np
import pytest

from conftest import ROOT, require_fmu
from fmu_plant import physics
from orchestrator.experiment import scenario
from orchestrator.identify import experiments, logs as logfiles, model, plant
from orchestrator.master.fmi import CosimError


def test_prbs_is_a_maximum_length_sequence():
    for order in (5, 9, 10):
        bits = scenario.prbs_bits(order, 2 * (2 ** order - 1), seed=3)
        period = 2 ** order - 1
        assert bits[:period] == bits[period:]                     # repeats after 2^n - 1
        assert sum(bits[:period]) == 2 ** (order - 1)             # balanced: one more 1
        assert all(bits[k:k + period] != bits[:period] for k in range(1, min(40, period)))


def test_signals_ramps_jump_and_chirps_sweep():
    ramp = scenario.Signal("ramps", {"variable": "plant.v", "points": [[0, 0], [1, 2], [1, -1],
                                                                        [2, -1]]})
    np.testing.assert_allclose(ramp.at([-1.0, 0.5, 1.0 - 1e-6, 1.0, 1.5, 3.0]),
                               [0.0, 1.0, 2.0, -1.0, -1.0, -1.0], atol=1e-5)
    chirp = scenario.Signal("chirps", {"variable": "plant.v", "offset": 2.0, "amplitude": 1.0,
                                       "f0": 1.0, "f1": 101.0, "start": 1.0, "stop": 2.0})
    t = np.arange(0.0, 3.0, 1e-5)
    v = chirp.at(t)
    assert v[t < 1.0].tolist() == [2.0] * int((t < 1.0).sum()) and v[-1] == 2.0
    inside = (t >= 1.0) & (t < 2.0)
    crossings = np.flatnonzero(np.diff(np.sign(v[inside] - 2.0)) != 0)
    assert abs(len(crossings) / 2 - 51) <= 1                     # mean frequency 51 Hz


@pytest.mark.parametrize("data, message", [
    ({"kind": "plant", "stop_time": 1.0, "inputs": {"controller.x_ref": 0.0}},
     "a variable of the plant"),
    ({"kind": "plant", "stop_time": 1.0, "ramps": [{"variable": "plant.v", "points": [[0, 0]]}],
      "prbs": [{"variable": "plant.v", "amplitude": 1, "period": 0.01, "start": 0, "stop": 1}]},
     "one signal per input"),
    ({"kind": "plant", "stop_time": 1.0, "ramps": [{"variable": "plant.v",
                                                    "points": [[0.5, 0], [0.2, 1]]}]},
     r"ramps\[0\].points\[1\] at t = 0.2 s comes after"),
    ({"kind": "plant", "stop_time": 1.0, "chirps": [{"variable": "plant.v", "amplitude": 1,
                                                     "f0": 1, "f1": 2, "start": 1, "stop": 0.5}]},
     "must be after start"),
    ({"kind": "plant", "stop_time": 1.0, "excites": ["F_cc"]}, "is not one of"),
])
def test_malformed_plant_experiments(data, message):
    with pytest.raises(CosimError, match=message):
        scenario.Scenario.from_dict("bad", data)


def test_each_designed_experiment_is_listed_with_what_it_excites():
    rows = {name: description for name, kind, _, description in scenario.catalog()
            if kind == "plant"}
    assert set(experiments.DESIGNED) <= set(rows)
    assert "[excites b_r, b_l, m_r, m_l]" in rows["ident-ramps"]
    everything = {p for name in experiments.DESIGNED for p in scenario.load(name).excites}
    assert {"b_r", "b_l", "m_r", "m_l", "F_c", "F_s", "sigma2", "C_t", "beta_e",
            "m_c"} <= everything
    assert sum(scenario.load(n).stop_time for n in experiments.DESIGNED) == 60.0
    assert "v_s" in experiments.preset(["ident-speeds"])      # fitted with the friction


@pytest.fixture(scope="module")
def ramps_log(fmu_dir, tmp_path_factory):
    """The first 4 s of ident-ramps on the plant FMU, through the command line, as CSV."""
    require_fmu(fmu_dir, "AgcPlant")
    path = tmp_path_factory.mktemp("logs") / "ident-ramps.csv"
    done = subprocess.run([sys.executable, "-m", "orchestrator.cli", "run", "--scenario",
                           "ident-ramps", "--fmus", str(fmu_dir), "--stop-time", "4",
                           "--output", str(path)], capture_output=True, text=True, cwd=ROOT,
                          timeout=300)
    assert done.returncode == 0, done.stderr
    return path


def test_a_log_holds_the_command_applied_over_the_next_step(ramps_log):
    log = logfiles.read(str(ramps_log))
    assert log.experiment == "ident-ramps" and len(log) == 4001 and log.has_load
    s = scenario.load("ident-ramps")
    np.testing.assert_array_equal(log.v, s.value_at("plant.v", log.t))
    header = ramps_log.read_text().splitlines()[0]
    u = np.loadtxt(ramps_log, delimiter=",", skiprows=1)[:, header.split(",").index('"plant.u"')]
    p = physics.DEFAULTS
    expected = [physics.dead_zone(v, p["m_r"], p["m_l"], p["b_r"], p["b_l"]) for v in log.v]
    np.testing.assert_array_equal(u[1:], expected[:-1])  # row k+1: DZ of the command of row k
    assert np.ptp(log.x) > 1e-3 and 0 < np.std(np.diff(log.p)) < 1e5   # moved; noisy pressure


def test_log_mistakes_are_one_line(ramps_log, tmp_path):
    with pytest.raises(CosimError, match=r"no x column 'plant.xm' \(did you mean plant.x_m"):
        logfiles.read(f"{ramps_log}:x=plant.xm")
    with pytest.raises(CosimError, match="not KEY=VALUE"):
        logfiles.read(f"{ramps_log}:colour=red")
    jumpy = tmp_path / "jumpy.csv"
    lines = ramps_log.read_text().splitlines()
    jumpy.write_text("\n".join(lines[:200] + lines[300:400]) + "\n")
    with pytest.raises(CosimError, match="time does not increase|sample time varies"):
        logfiles.read(str(jumpy))
    assert logfiles.read(f"{ramps_log}:start=1,stop=2").duration == pytest.approx(1.0)


def test_the_ramps_excite_the_dead_zone_and_not_the_bristle_damping(ramps_log):
    """The excitation check: the Fisher information of the ramps' own log pins the dead zone,
    and leaves out, with a reason, the bristle damping (slow motion hardly moves it) and the
    left break point of a log that never drives left."""
    log = logfiles.read(f"{ramps_log}:stop=3.9")
    short = logfiles.read(f"{ramps_log}:stop=1.5")
    physics_module = model.source_physics()
    sx, sp = 5.8e-8, 4e4
    start = dict(physics.DEFAULTS)
    with model.Runner(physics_module.module, [log, short]) as runner:
        names = plant.parse_fit(["b_r,m_r,sigma1,b_l"], start)
        from orchestrator.identify.problem import Problem

        problem = Problem(runner, [log, short], start, plant.unknowns(names, start, [log, short]),
                          sx, sp)
        dropped = plant.excitation(problem)
    assert "sigma1" in dropped and "do not excite" in dropped["sigma1"]
    assert "b_r" not in dropped and "m_r" not in dropped
    # over the first 4 s the ramp goes up only: nothing about the left break point
    assert "b_l" in dropped and "no information" in dropped["b_l"]


def test_the_fit_simulates_what_the_fmu_computes_bit_for_bit(ramps_log, fmu_dir):
    """The model of a fit is the FMU's own physics module, stepped as the FMU steps: on the
    log's inputs it gives the FMU's true position and pressure to the last bit."""
    physics_module = model.plant_physics(require_fmu(fmu_dir, "AgcPlant"))
    assert physics_module.origin.endswith(")") and "AgcPlant.fmu" in physics_module.origin
    log = logfiles.read(str(ramps_log))
    header = [n.strip('"') for n in ramps_log.read_text().splitlines()[0].split(",")]
    data = np.loadtxt(ramps_log, delimiter=",", skiprows=1)
    params = dict(physics.DEFAULTS)
    x, p = model.simulate(physics_module.module, log.v, log.load, model.steady_dt(log), params,
                          model.initial_state(0.0, 0.0, params))
    np.testing.assert_array_equal(x, data[:, header.index("plant.x")])
    np.testing.assert_array_equal(p, data[:, header.index("plant.p_L")])
