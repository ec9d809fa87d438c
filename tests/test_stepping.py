"""orchestrator.master.stepping: the compiled stepping loop against its Python reference: the same FMI
calls in the same order (fake FMUs whose C entry points record every call), the same results
bit for bit on the built FMUs (FMI 2 and FMI 3), both couplings, events and input functions;
its errors; the choice of loop; the progress bar."""
import ctypes
import os
import shutil
import sysconfig
from types import SimpleNamespace

import numpy as np
import pytest

from conftest import require_fmu, require_fmu3
from orchestrator.master import stepping
from orchestrator.master.fmi import HOT_CALLS, CosimError
from orchestrator.master.system import System, _Plan, agc_system

compiled = pytest.mark.skipif(stepping._stepper is None,
                              reason=f"compiled loop not built: {stepping._WHY_NOT}")


def both_loops(monkeypatch, run):
    """``{loop: run()}`` with the master on each loop."""
    results = {}
    for loop in ("python", "compiled"):
        monkeypatch.setenv(stepping.CHOICE_VARIABLE, loop)
        results[loop] = run()
    return results


def assert_same(results):
    python, fast = results["python"], results["compiled"]
    assert python.meta["master_loop"] == "python" and fast.meta["master_loop"] == "compiled"
    assert python.names == fast.names
    assert np.array_equal(python.data, fast.data), "the loops differ"


def test_the_compiled_loop_is_built_where_a_compiler_is(monkeypatch):
    # pip install compiles it when it can and installs without it when it cannot: here, say why
    compiler = (sysconfig.get_config_var("CC") or "cc").split() or ["cc"]
    if not shutil.which(compiler[0]):
        pytest.skip("no C compiler here: the Python loop is the only one")
    assert stepping._stepper is not None, stepping._WHY_NOT
    monkeypatch.delenv(stepping.CHOICE_VARIABLE, raising=False)
    assert stepping.choice() == "compiled"


@compiled
@pytest.mark.parametrize("coupling", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("order", [None, ["plant", "controller"]])
def test_loops_agree_on_the_agc_loop(fmu_dir, monkeypatch, coupling, order):
    system = agc_system(require_fmu(fmu_dir, "AgcPlant"),
                        require_fmu(fmu_dir, "AdaptiveBacksteppingController"),
                        plant_start={"x_noise": 2e-7, "x_quantum": 1e-7, "sensor_seed": 3})
    events = [(0.0, "controller.x_ref", 5e-4), (0.0213, "plant.F_load", 7e5),
              (0.0213, "controller.x_ref", 4e-4), (0.06, "plant.F_load", 2e5)]
    results = both_loops(monkeypatch, lambda: system.run(
        0.08, 1e-3, inputs={"controller.x_ref": 0.0}, events=events, coupling=coupling,
        order=order))
    assert_same(results)
    x = results["compiled"]["plant.x"]
    assert x.max() > 2e-5  # it moved: the loops ran the model, not an empty recording


@compiled
def test_loops_agree_with_input_functions_and_a_subset_recorded(fmu_dir, monkeypatch):
    system = agc_system(require_fmu(fmu_dir, "AgcPlant"), require_fmu(fmu_dir, "PidController"))
    results = both_loops(monkeypatch, lambda: system.run(
        0.05, 1e-3, inputs={"controller.x_ref": 0.0},
        input_functions={"controller.x_ref": lambda t: 5e-4 * min(t / 0.02, 1.0),
                         "plant.F_load": lambda t: 1e5 * t},
        record=["plant.p_L"]))
    assert_same(results)
    assert "plant.p_L" in results["compiled"].names and "plant.z" not in results["compiled"].names


@compiled
def test_loops_agree_on_fmi3(fmu3_dir, monkeypatch):
    system = agc_system(require_fmu3(fmu3_dir, "AgcPlant"),
                        require_fmu3(fmu3_dir, "AdaptiveBacksteppingController"))
    assert_same(both_loops(monkeypatch, lambda: system.run(
        0.03, 1e-3, inputs={"controller.x_ref": 0.0},
        events=[(0.0, "controller.x_ref", 5e-4)], coupling="jacobi")))


@compiled
def test_fmus_called_without_the_gil_give_the_same(fmu_dir, monkeypatch):
    # a non-Python FMU is called with the GIL released: the pythonfmu binary takes it back
    from orchestrator.master.fmi import Fmu

    system = agc_system(require_fmu(fmu_dir, "AgcPlant"), require_fmu(fmu_dir, "PidController"))
    go = dict(inputs={"controller.x_ref": 0.0}, events=[(0.0, "controller.x_ref", 5e-4)])
    monkeypatch.setenv(stepping.CHOICE_VARIABLE, "compiled")
    held = system.run(0.03, 1e-3, **go)
    entry_points = Fmu.entry_points
    monkeypatch.setattr(Fmu, "entry_points",
                        lambda self: {**entry_points(self), "hold_gil": False})
    released = system.run(0.03, 1e-3, **go)
    assert np.array_equal(held.data, released.data)


@compiled
def test_a_refused_step_gives_the_same_error_in_both_loops(fmu_dir, monkeypatch):
    system = agc_system(require_fmu(fmu_dir, "AgcPlant"), require_fmu(fmu_dir, "PidController"))
    messages = {}
    for loop in ("python", "compiled"):
        monkeypatch.setenv(stepping.CHOICE_VARIABLE, loop)
        with pytest.raises(CosimError) as info:  # an input beyond its limit at t = 0.013
            system.run(0.05, 1e-3, inputs={"controller.x_ref": 0.0},
                       events=[(0.013, "plant.F_load", 1e12)])
        messages[loop] = str(info.value).splitlines()[0]
    assert messages["python"] == messages["compiled"]
    assert messages["compiled"].startswith("plant: fmi2DoStep at t = 0.013 s returned")


def test_failure_messages_name_the_call_and_time():
    class Fake:
        name, api = "plant", "fmi3"

        def log_tail(self):
            return "the log"

        def step_error(self, status, t):
            return CosimError(f"step {status} {t}")

    unit = stepping._Unit.__new__(stepping._Unit)
    unit.name, unit.fmu = "plant", Fake()
    unit.calls = HOT_CALLS["fmi3"]
    assert str(unit.failure(0, 3, 0.5, 0.001)) == ("plant: fmi3SetFloat64 at t = 0.5 s failed\n"
                                                   "the log")
    assert str(unit.failure(1, 3, 0.5, 0.001)) == "step 3 0.5"
    assert str(unit.failure(2, 3, 0.5, 0.001)).startswith("plant: fmi3GetFloat64 at t = 0.501 s")


# ---- the calls themselves: fake FMUs whose entry points record them --------------------------
VOID = ctypes.c_void_p
IO2 = ctypes.CFUNCTYPE(ctypes.c_int, VOID, VOID, ctypes.c_size_t, VOID)
STEP2 = ctypes.CFUNCTYPE(ctypes.c_int, VOID, ctypes.c_double, ctypes.c_double, ctypes.c_int)
IO3 = ctypes.CFUNCTYPE(ctypes.c_int, VOID, VOID, ctypes.c_size_t, VOID, ctypes.c_size_t)
STEP3 = ctypes.CFUNCTYPE(ctypes.c_int, VOID, ctypes.c_double, ctypes.c_double, ctypes.c_bool,
                         VOID, VOID, VOID, VOID)


class TracedFmu:
    """A fake FMU with C entry points (ctypes callbacks) that append every call to ``trace``;
    its model: each output ``j`` grows by ``h * (sum of inputs) + (j + 1) * h`` a step. It
    returns Error from ``fail = (call, step count)``."""

    def __init__(self, name, inputs, outputs, trace, fmi3=False, hold_gil=True, fail=None):
        self.name, self.api, self.trace, self.fail = name, "fmi3" if fmi3 else "fmi2", trace, fail
        self.inputs, self.outputs, self.hold_gil = inputs, outputs, hold_gil
        names = inputs + outputs
        self.values = [0.0] * len(names)
        self.variables = {n: SimpleNamespace(name=n, type="Real", start=0.0, causality=(
            "input" if n in inputs else "output")) for n in names}
        self.vr_of = {n: i for i, n in enumerate(names)}
        self.component, self.steps = 1000 + ord(name[0]), 0  # an address to the binary
        self._c = {"set": (IO3 if fmi3 else IO2)(self._set3 if fmi3 else self._set),
                   "step": (STEP3 if fmi3 else STEP2)(self._step3 if fmi3 else self._step),
                   "get": (IO3 if fmi3 else IO2)(self._get3 if fmi3 else self._get)}

    def _status(self, call):
        return 3 if self.fail == (call, self.steps) else 0

    def _set(self, c, vr, n, values):
        vrs, xs = ctypes.cast(vr, ctypes.POINTER(ctypes.c_uint)), ctypes.cast(
            values, ctypes.POINTER(ctypes.c_double))
        pairs = [(vrs[i], xs[i]) for i in range(n)]
        for i, x in pairs:
            self.values[i] = x
        self.trace.append((self.name, "set", c, tuple(pairs)))
        return self._status("set")

    def _step(self, c, t, h, no_prior):
        self.trace.append((self.name, "step", c, t, h, no_prior))
        total = sum(self.values[self.vr_of[n]] for n in self.inputs)
        for j, n in enumerate(self.outputs):
            self.values[self.vr_of[n]] += h * total + (j + 1) * h
        self.steps += 1
        return self._status("step")

    def _get(self, c, vr, n, values):
        vrs, xs = ctypes.cast(vr, ctypes.POINTER(ctypes.c_uint)), ctypes.cast(
            values, ctypes.POINTER(ctypes.c_double))
        for i in range(n):
            xs[i] = self.values[vrs[i]]
        self.trace.append((self.name, "get", c, tuple(vrs[i] for i in range(n))))
        return self._status("get")

    def _set3(self, c, vr, n, values, n_values):
        assert n_values == n
        return self._set(c, vr, n, values)

    def _step3(self, c, t, h, no_prior, event, stop, early, last):
        return self._step(c, t, h, int(no_prior))

    def _get3(self, c, vr, n, values, n_values):
        assert n_values == n
        return self._get(c, vr, n, values)

    # what the master uses of orchestrator.master.fmi.Fmu
    def names(self, causality, type_="Real"):
        return [n for n, v in self.variables.items() if v.causality == causality]

    def variable(self, name):
        return self.variables[name]

    def value_references(self, names):
        return (ctypes.c_uint * max(len(names), 1))(*[self.vr_of[n] for n in names])

    def fast_calls(self):
        c = self._c
        if self.api == "fmi2":
            return c["set"], c["step"], c["get"]
        return (lambda comp, vr, n, a: c["set"](comp, vr, n, a, n),
                lambda comp, t, h, prior: c["step"](comp, t, h, bool(prior), 0, 0, 0, 0),
                lambda comp, vr, n, a: c["get"](comp, vr, n, a, n))

    def entry_points(self):
        address = {k: ctypes.cast(f, VOID).value for k, f in self._c.items()}
        return {**address, "fmi3": self.api == "fmi3", "hold_gil": self.hold_gil}

    def log_tail(self):
        return "(no log)"

    def step_error(self, status, t):
        return CosimError(f"{self.name}: {self.api}DoStep at t = {t:.9g} s returned {status}")


def traced_run(loop, jacobi, order, n=1100, functions=False, fail=None):
    """``(trace, recording)`` of a run of four fake FMUs on ``loop``: ``a`` and ``b`` in a
    loop, ``c`` a source without inputs, ``d`` (FMI 3, GIL released) a sink without outputs
    that an input function drives; events at steps 0, 700 and 1025 (past the chunks of 512)."""
    trace = []
    fakes = {"a": TracedFmu("a", ["u1", "u2"], ["y1", "y2"], trace),
             "b": TracedFmu("b", ["u", "ext"], ["y"], trace, fail=fail),
             "c": TracedFmu("c", [], ["w"], trace),
             "d": TracedFmu("d", ["u", "g"], [], trace, fmi3=True, hold_gil=False)}
    system = System()
    for name in fakes:
        system.add_component(name, f"{name}.fmu")
    for source, target in (("a.y1", "b.u"), ("b.y", "a.u1"), ("c.w", "a.u2"), ("a.y2", "d.u")):
        system.connect(source, target)
    h = 1e-3
    events = [(0.0, "b.ext", 1.0), (700 * h, "b.ext", -2.0), (1025 * h, "b.ext", 0.5)]
    inputs = {"functions": {"d.g": lambda t: 3.0 * t}} if functions else {}
    plan = _Plan(system, fakes, order, {"b.ext": 0.25}, events, inputs.get("functions", {}),
                 0.0, h, n, None)
    data = stepping.run(plan, jacobi, False, loop)
    return trace, data


@compiled
@pytest.mark.parametrize("jacobi", [False, True])
@pytest.mark.parametrize("order", [["a", "b", "c", "d"], ["d", "c", "b", "a"]])
@pytest.mark.parametrize("functions", [False, True])
def test_both_loops_make_the_same_calls_in_the_same_order(jacobi, order, functions):
    python = traced_run("python", jacobi, order, functions=functions)
    fast = traced_run("compiled", jacobi, order, functions=functions)
    assert len(python[0]) == len(fast[0]) > 4 * 1100
    assert python[0] == fast[0]
    assert np.array_equal(python[1], fast[1])
    # the scenario inputs: b.ext (value reference 1) at the three events only, once each, and
    # d.g (value reference 1) at every step from the input function
    set_ext = [call[3] for call in fast[0] if call[:2] == ("b", "set") and call[3][0][0] == 1]
    assert set_ext == [((1, 1.0),), ((1, -2.0),), ((1, 0.5),)]
    set_g = [call[3] for call in fast[0] if call[:2] == ("d", "set") and call[3][0][0] == 1]
    assert [x[0][1] for x in set_g] == (pytest.approx([3e-3 * k for k in range(1100)], abs=1e-12)
                                        if functions else [])


@compiled
@pytest.mark.parametrize("fail", [("set", 600), ("step", 513), ("get", 0)])
def test_both_loops_stop_at_the_same_failed_call(fail):
    outcome = {}
    for loop in ("python", "compiled"):
        with pytest.raises(CosimError) as info:
            traced_run(loop, False, ["a", "b", "c", "d"], fail=fail)
        outcome[loop] = str(info.value)
    assert outcome["python"] == outcome["compiled"]
    assert outcome["compiled"].startswith("b: fmi2")


@compiled
def test_the_stepper_refuses_steps_and_links_outside_its_recording():
    data = np.zeros((11, 3))
    stepper = stepping._stepper.Stepper([], data.ctypes.data, 11, 3, 1e-3, False)
    assert stepper.run(0, 10) is None  # no components: nothing to call
    with pytest.raises(ValueError, match="outside the recording"):
        stepper.run(0, 11)
    with pytest.raises(ValueError, match="outside the recording"):
        stepper.run(-1, 2)
    unit = (0, False, True, 0, 0, 0, 0, 1, 0, [(0, 3, 0)], 0, 0, 1)  # column 3 of 3
    with pytest.raises(ValueError, match="outside the buffers"):
        stepping._stepper.Stepper([unit], data.ctypes.data, 11, 3, 1e-3, False)


def test_the_choice_of_loop(monkeypatch):
    monkeypatch.setenv(stepping.CHOICE_VARIABLE, "python")
    assert stepping.choice() == "python"
    monkeypatch.setenv(stepping.CHOICE_VARIABLE, "fast")
    with pytest.raises(CosimError, match="AGC_COSIM_MASTER_LOOP='fast' is not one of"):
        stepping.choice()
    monkeypatch.setenv(stepping.CHOICE_VARIABLE, "compiled")
    monkeypatch.setattr(stepping, "_stepper", None)
    monkeypatch.setattr(stepping, "_WHY_NOT", "no module")
    with pytest.raises(CosimError, match="not built here"):
        stepping.choice()
    monkeypatch.setenv(stepping.CHOICE_VARIABLE, "auto")
    assert stepping.choice() == "python"
    assert stepping.describe().startswith("python (the compiled loop is not built: no module")


def test_progress_bar_draws_only_after_a_second(capsys):
    bar = stepping.progress_bar(100, enabled=True)
    bar.update(25)
    assert capsys.readouterr().err == ""
    bar.start_t -= 2.0   # as if the run had taken two seconds
    bar.last_print_t -= 2.0
    bar.update(25)
    bar.close()
    err = capsys.readouterr().err
    assert " 50%" in err and "50/100" in err
    assert not err.endswith("\n")  # leave=False: the line is cleared, none is left behind
    quiet = stepping.progress_bar(100)  # default: on a terminal only (capsys is none)
    quiet.update(100)
    quiet.close()
    assert capsys.readouterr().err == ""


@compiled
def test_a_loop_older_than_its_source_is_told(tmp_path, monkeypatch):
    built, source = tmp_path / "_stepper.so", tmp_path / "_stepper.pyx"
    built.write_bytes(b"")
    source.write_text("")
    monkeypatch.setattr(stepping._stepper, "__file__", str(built), raising=False)
    os.utime(built, (1_000_000, 1_000_000))
    assert "newer than the compiled loop" in stepping._stale_warning()
    os.utime(source, (1_000, 1_000))
    assert stepping._stale_warning() == ""
