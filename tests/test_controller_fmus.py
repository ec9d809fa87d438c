"""The three controller FMUs as built, driven through fmpy: contract, closed loop, state, bad input.

The adaptive controller's parts are skipped while ``fmu_controller/adaptive.py`` does not exist.
"""
import math
import subprocess
import sys
from types import ModuleType

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from conftest import ROOT, require_fmu
from fmu_controller import backstepping, common, pid
from fmu_controller.pid_fmu import PidController
from orchestrator.experiment.direct import simulate

NAN, INF = float("nan"), float("inf")
ADAPTIVE = "AdaptiveBacksteppingController"
NAMES = ["PidController", "BacksteppingController", ADAPTIVE]
DT = 1e-3


def law_of(name):
    if name == ADAPTIVE:
        from fmu_controller import adaptive
        return adaptive
    return {"PidController": pid, "BacksteppingController": backstepping}[name]


@pytest.fixture(params=NAMES)
def controller(request, fmu_dir):
    """(name, path) of each controller FMU."""
    name = request.param
    if name == ADAPTIVE and not (ROOT / "fmu_controller" / "adaptive.py").is_file():
        pytest.skip("fmu_controller/adaptive.py does not exist yet: adaptive FMU not testable")
    return name, require_fmu(fmu_dir, name)


def test_validates_with_no_problem(controller):
    name, path = controller
    assert validate_fmu(str(path)) == []
    result = subprocess.run([sys.executable, "-m", "fmpy", "validate", str(path)],
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr


def test_variables_are_the_contract_and_the_law(controller):
    name, path = controller
    law = law_of(name)
    md = read_model_description(str(path))
    by_name = {v.name: v for v in md.modelVariables}
    extra = tuple(getattr(law, "EXTRA_INPUTS", ()))   # beyond the contract: 0 unwired
    for spec, causality in ([(s, "input") for s in common.INPUTS + extra]
                            + [(s, "output") for s in common.OUTPUTS + tuple(law.OUTPUTS)]
                            + [(s, "parameter") for s in law.PARAMETERS]
                            + [(s, "local") for s in law.STATES]):
        v = by_name.pop(spec.name)
        assert (v.causality, v.unit) == (causality, spec.unit), spec.name
        assert v.description
        if causality in ("input", "parameter"):
            assert float(v.start) == spec.start, spec.name
    assert not by_name
    assert md.coSimulation.modelIdentifier == name and md.coSimulation.canGetAndSetFMUstate
    assert md.coSimulation.canSerializeFMUstate
    exp = md.defaultExperiment
    assert (float(exp.startTime), float(exp.stopTime), float(exp.stepSize)) == (0.0, 3.0, 1e-3)


CHECK_FMUS = ROOT.parent / "shared" / "tools" / "check_fmus.py"


@pytest.mark.skipif(not CHECK_FMUS.is_file(), reason="the shared check_fmus.py is not here")
def test_shared_check_fmus_passes(controller, fmu_dir):
    name, _ = controller
    result = subprocess.run([sys.executable, str(CHECK_FMUS), str(fmu_dir)],
                            capture_output=True, text=True)
    lines = [line for line in result.stdout.splitlines() if f" {name}: " in line]
    assert lines and all(line.startswith("PASS") for line in lines), "\n".join(lines)


def closed_loop(opened, plant_path, ctrl_path, x_ref, x0=0.0, steps=3000, ctrl_start=None):
    """Plant and controller FMUs wired as INTERFACE.md says; arrays of x, x_d, e, v per step."""
    plant = opened(plant_path, {"x_start": x0}, "plant")
    ctrl = opened(ctrl_path, dict(ctrl_start or {}, x_ref=x0, x=x0), "controller")
    rows = []
    for _ in range(steps):
        x, xdot, p_L = plant.get("x", "xdot", "p_L")
        ctrl.set(x_ref=x_ref, x=x, xdot=xdot, p_L=p_L)
        assert ctrl.step(DT) == 0, ctrl.errors()
        v, x_d, e = ctrl.get("v", "x_d", "e")
        plant.set(v=v)
        assert plant.step(DT) == 0, plant.errors()
        rows.append((x, v, x_d, e))
    return np.array(rows)


# Bounds for the 0.5 mm step through the FMUs, as honestly met on the nominal plant (the pure
# Python loop gives the same numbers, see test_pid.py / test_backstepping.py): the PID settles
# to 0.1 nm; traditional backstepping without integral action stops 94 um (up) and 101 um
# (down) short; the adaptive controller is checked to 1 um here (its own tests hold it to its
# targets).
FINAL_BOUND = {"PidController": 1e-9, "BacksteppingController": 0.105e-3, ADAPTIVE: 1e-6}


@pytest.mark.parametrize("up", [True, False])
def test_closed_loop_with_the_plant_fmu_reaches_the_set_point(controller, fmu_dir, opened, up):
    name, path = controller
    plant = require_fmu(fmu_dir, "AgcPlant")
    x0, x_ref = (0.0, 0.5e-3) if up else (0.5e-3, 0.0)
    rows = closed_loop(opened, plant, path, x_ref, x0)
    x, v = rows[:, 0], rows[:, 1]
    assert abs(x[-1] - x_ref) < FINAL_BOUND[name]
    assert np.max(np.abs(v)) <= 10.0
    # the same loop without FMI gives the same trajectory, to the last bit
    direct = simulate(law_of(name), None, None, lambda t: x_ref, lambda t: 0.0,
                      plant_start=(x0, 0.0, 0.0, 0.0), x_ref0=x0, t_end=2.999)
    assert np.array_equal(direct["x"], x) and np.array_equal(direct["v"], v)
    # e is the error of the sample the command came from; x_d is x_d at the end of the step
    assert np.array_equal(rows[:, 3], x - np.concatenate(([x0], rows[:-1, 2])))


def drive(h, inputs):
    out = []
    for row in inputs:
        h.set(**row)
        assert h.step(DT) == 0, h.errors()
        out.append(h.get(*[v.name for v in h.md.modelVariables
                           if v.causality in ("output", "local")]))
    return out


def test_fmu_state_round_trips_bit_identically(controller, opened):
    name, path = controller
    h = opened(path)
    rng = np.random.default_rng(1)
    inputs = [dict(x_ref=0.5e-3, x=float(a) * 1e-4, xdot=float(b) * 1e-3, p_L=float(c) * 1e5)
              for a, b, c in rng.standard_normal((300, 3))]
    drive(h, inputs[:100])
    t_saved = h.time
    state = h.fmu.getFMUstate()
    serialized = h.fmu.serializeFMUstate(state)
    first = drive(h, inputs[100:])
    h.fmu.setFMUstate(state)
    h.time = t_saved
    assert drive(h, inputs[100:]) == first
    restored = h.fmu.deSerializeFMUstate(serialized)
    h.fmu.setFMUstate(restored)
    h.time = t_saved
    assert drive(h, inputs[100:]) == first
    h.fmu.freeFMUstate(state)
    h.fmu.freeFMUstate(restored)


@pytest.mark.parametrize("port", ["x_ref", "x", "xdot", "p_L"])
@pytest.mark.parametrize("bad", [NAN, INF, -INF])
def test_non_finite_input_is_refused_and_v_keeps_its_last_good_value(controller, opened, port, bad):
    name, path = controller
    h = opened(path)
    h.set(x_ref=0.5e-3)
    for _ in range(50):
        assert h.step(DT) == 0
    v_good = h.get("v")
    assert v_good != 0.0
    h.set(**{port: bad})
    assert h.step(DT) != 0
    assert any(f"input {port} = " in text for text in h.errors())
    assert h.get("v") == v_good
    assert h.step(DT) == 0          # the input kept its last good value: the loop goes on
    assert math.isfinite(h.get("v"))


@pytest.mark.parametrize("h_step", [0.0, -1e-3, NAN])
def test_step_size_not_positive_is_refused(controller, opened, h_step):
    name, path = controller
    h = opened(path)
    h.set(x_ref=0.5e-3)
    for _ in range(20):
        assert h.step(DT) == 0
    v_good = h.get("v")
    assert h.step(h_step) != 0
    assert any("communicationStepSize" in text for text in h.errors())
    assert h.get("v") == v_good


IMPOSSIBLE = {
    "PidController": [("Kp", -1.0), ("Kp", 0.0), ("Ki", -5.0), ("Kd", -1.0)],
    "BacksteppingController": [("k1", -12.0), ("k2", 0.0), ("k3", -41.0)],
    ADAPTIVE: [("k1", -12.0), ("e0", 0.0), ("e0", -1e-3)],
}
COMMON_IMPOSSIBLE = [("v_max", 0.0), ("v_max", -10.0), ("ref_omega", 0.0), ("ref_omega", -10.0),
                     ("A_c", -0.1), ("beta_e", NAN)]


def test_impossible_parameters_are_refused_naming_the_variable(controller, opened):
    name, path = controller
    for i, (param, value) in enumerate(IMPOSSIBLE[name] + COMMON_IMPOSSIBLE):
        h = opened(path, {param: value, "x_ref": 0.0}, f"bad{i}")
        h.set(x_ref=0.5e-3)
        assert h.step(DT) != 0 and h.step(DT) != 0, (param, value)
        assert any(f"{param} = " in text and "impossible parameter" in text
                   for text in h.errors()), (param, value, h.errors())
        assert h.get("v") != h.get("v")   # NaN: a command no one should apply


class _NanLaw(ModuleType):
    """pid, but update writes NaN into v from the 11th sample on."""

    def __init__(self):
        super().__init__("nan_pid")
        for name in ("PARAMETERS", "STATES", "OUTPUTS", "GAIN_SETS", "validate", "reset"):
            setattr(self, name, getattr(pid, name))
        self.samples = 0

    def update(self, s, p, x_ref, x, xdot, p_L, dt):
        pid.update(s, p, x_ref, x, xdot, p_L, dt)
        self.samples += 1
        if self.samples > 10:
            s.v = NAN


class NanPid(PidController):
    LAW = _NanLaw()


def test_a_non_finite_command_is_rolled_back_and_the_last_good_v_kept():
    slave = NanPid(instance_name="test")
    slave.setup_experiment(0.0)
    slave.enter_initialization_mode()
    slave.exit_initialization_mode()
    vr = {name: var.value_reference for name, (_, var) in slave._by_name.items()}
    slave.set_real([vr["x_ref"]], [0.5e-3])
    t = 0.0
    for _ in range(10):
        assert slave.do_step(t, DT) is True
        t += DT
    good = slave._snapshot()
    assert good["v"] != 0.0 and math.isfinite(good["v"])
    assert slave.do_step(t, DT) is False
    assert slave._snapshot() == good and slave._time == pytest.approx(t)
    assert slave.get_real([vr["v"]]) == [good["v"]]
    assert any("produced v = nan" in m.msg for m in slave.log_queue if m.status >= 3)
