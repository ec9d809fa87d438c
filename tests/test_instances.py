"""Several instances in one process, 200 instantiate/free cycles, clean process exit (fmpy host).

All FMUs in a process share one interpreter: for fmpy, the host's own. pythonfmu 0.7.0 has two
memory bugs that :mod:`fmu_common.pythonfmu_workarounds` neutralises from the Python side; each
trigger has a test here (fmpy) or in ``test_c_host.py`` (C host), run in a subprocess because the
exit status is what is tested, and a control probe with the workaround disabled shows that the
trigger is real. Probes are small FMUs built from a script written by :func:`build_probe`.
"""
from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from conftest import ROOT, require_fmu
from fmu_harness import Harness

FMUS = ("AgcPlant", "PidController", "BacksteppingController", "AdaptiveBacksteppingController")
CONTROLLERS = FMUS[1:]
X_REF = 0.5e-3

LAG = '''
class {cls}(Fmi2Slave):
    """First-order lag y' = u - y, stepped exactly: y <- u + (y - u) expm(-h)."""

    INPUTS = (Var("u", "1", 0.0, "input"),)
    OUTPUTS = (Var("y", "1", 0.0, "output"),)

    def step(self, current_time, step_size):
{lazy}        decay = {decay}
        self.y = self.u + (self.y - self.u) * decay
'''
EXPM = "float(expm(np.array([[-step_size]]))[0, 0])"


def build_probe(out: Path, numpy_import="module", pin=True, restore=True) -> Path:
    """Build a probe FMU into ``out``; its path.

    ``numpy_import`` ``"module"`` or ``"lazy"``: a lag that imports numpy and scipy at module
    level or in ``step``; ``"no"``: the lag on ``math.exp`` alone; ``None``: a registration-only
    copy of the PID controller script (no function of its own). ``pin`` / ``restore`` False
    disable the workaround for the exit crash / for the lost reference on the script's
    globals, for the control runs.
    """
    flags = f"{numpy_import or 'reg'}_{'pin' if pin else 'nopin'}_" \
            f"{'restore' if restore else 'norestore'}"
    cls = "Probe" + "".join(part.capitalize() for part in flags.split("_"))
    lines = ['"""Probe FMU written by tests/test_instances.py."""']
    if numpy_import == "module":
        lines += ["import numpy as np", "from scipy.linalg import expm"]
    if numpy_import == "no":
        lines += ["import math"]
    lines += ["import fmu_common.slave as _slave"]
    if numpy_import is None:
        lines += ["from fmu_controller import pid",
                  "from fmu_controller.controller_slave import ControllerSlave as Fmi2Slave"]
    else:
        lines += ["from fmu_common.slave import GuardedSlave as Fmi2Slave",
                  "from fmu_common.variables import Var"]
    if not restore:  # a builtin, not a function: a function here would hold the globals
        lines += ["_slave.restore_script_globals = bool"]
    if not pin:
        lines += ["_slave.pin_interpreter_state = ''.join"]  # ''.join(path) is "", no pin
    source = "\n".join(lines) + "\n\n"
    if numpy_import is None:
        source += f"\nclass {cls}(Fmi2Slave):\n    LAW = pid\n"
    else:
        lazy = ("        import numpy as np\n        from scipy.linalg import expm\n"
                if numpy_import == "lazy" else "")
        decay = "math.exp(-step_size)" if numpy_import == "no" else EXPM
        source += LAG.format(cls=cls, lazy=lazy, decay=decay)
    script = out / f"probe_{flags}.py"
    script.write_text(source)
    packages = [ROOT / "fmu_common"] + ([ROOT / "fmu_controller"] if numpy_import is None else [])
    # In a subprocess: the builder imports the script, whose patches must not reach this process.
    proc = run_python(f"""
        import contextlib, io
        from pythonfmu import FmuBuilder
        with contextlib.redirect_stdout(io.StringIO()):
            path = FmuBuilder.build_FMU({str(script)!r}, dest={str(out)!r},
                                        project_files={[str(p) for p in packages]!r})
        print(path)
    """)
    assert proc.returncode == 0, explain(proc)
    return Path(proc.stdout.split()[-1])


def run_python(code: str, timeout=180) -> subprocess.CompletedProcess:
    """Run ``code`` in a fresh interpreter (this one) with the tests' import path."""
    prelude = f"import sys\nsys.path[:0] = [{str(ROOT)!r}, {str(ROOT / 'tests')!r}]\n"
    return subprocess.run([sys.executable, "-c", prelude + textwrap.dedent(code)],
                          capture_output=True, text=True, timeout=timeout)


def explain(proc) -> str:
    return f"exit status {proc.returncode}\nstdout:\n{proc.stdout[-2000:]}\n" \
           f"stderr:\n{proc.stderr[-2000:]}"


# ---- several instances in one process ------------------------------------------------------
class FmpyLoop:
    """Plant + controller instances (own unzip folders), Gauss-Seidel, controller first."""

    def __init__(self, plant, controller, tag, plant_start, controller_start):
        self.plant = Harness(plant, instance_name=f"plant{tag}").start(plant_start)
        self.ctrl = Harness(controller, instance_name=f"ctrl{tag}").start(
            {"x_ref": X_REF, **controller_start})

    def step(self, h=1e-3):
        x, xdot, p_L = self.plant.get("x", "xdot", "p_L")
        self.ctrl.set(x=x, xdot=xdot, p_L=p_L)
        assert self.ctrl.step(h) == 0, self.ctrl.errors()
        self.plant.set(v=self.ctrl.get("v"))
        assert self.plant.step(h) == 0, self.plant.errors()

    def state(self):
        return (*self.plant.get("x", "xdot", "p_L", "z"), self.ctrl.get("v"))

    def close(self):
        self.plant.close()
        self.ctrl.close()


@pytest.mark.parametrize("name", CONTROLLERS)
def test_two_loops_in_one_process_are_independent(fmu_dir, name):
    """Two plants and two controllers with different parameters, stepped in turn in one fmpy
    process, end exactly where each loop ends alone."""
    plant, controller = require_fmu(fmu_dir, "AgcPlant"), require_fmu(fmu_dir, name)
    setups = (({"m_c": 2000.0}, {"ref_omega": 10.0}),
              ({"m_c": 3000.0, "F_c": 3000.0}, {"ref_omega": 20.0, "v_max": 8.0}))
    steps = 300

    def alone(k):
        loop = FmpyLoop(plant, controller, f"alone{k}", *setups[k])
        for _ in range(steps):
            loop.step()
        state = loop.state()
        loop.close()
        return state

    expected = [alone(0), alone(1)]
    loops = [FmpyLoop(plant, controller, f"_{k}", *setups[k]) for k in (0, 1)]
    try:
        for _ in range(steps):
            for loop in loops:
                loop.step()
        together = [loop.state() for loop in loops]
    finally:
        for loop in loops:
            loop.close()
    assert expected[0] != expected[1]  # different parameters, different trajectories
    assert together == expected


# ---- 200 instantiate/free cycles ---------------------------------------------------------
CYCLES = '''
import json
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

def rss():
    for line in open("/proc/self/status"):
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) * 1024

report = {}
for name in NAMES:
    path = f"{FMU_DIR}/{name}.fmu"
    md = read_model_description(path)
    unzipdir = extract(path)  # one folder: every cycle loads the same library
    vr = {v.name: v.valueReference for v in md.modelVariables}
    port = "v" if name == "AgcPlant" else "x_ref"

    def cycle(k):
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir,
                        modelIdentifier=md.coSimulation.modelIdentifier, instanceName=f"i{k}")
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.setReal([vr[port]], [0.5e-3])
        fmu.exitInitializationMode()
        for i in range(5):
            fmu.doStep(currentCommunicationPoint=i * 1e-3, communicationStepSize=1e-3)
        fmu.terminate()
        fmu.freeInstance()

    for k in range(20):  # warm-up: imports, caches, the allocator's pools
        cycle(k)
    before = rss()
    for k in range(200):
        cycle(k)
    report[name] = (before, rss())
print("RSS " + json.dumps(report))
'''


def test_200_instantiate_free_cycles_do_not_crash_or_grow(fmu_dir):
    names = [n for n in FMUS if (fmu_dir / f"{n}.fmu").is_file()]
    for name in FMUS:
        require_fmu(fmu_dir, name)  # fails for an FMU that did not build
    proc = run_python(f"NAMES = {names!r}\nFMU_DIR = {str(fmu_dir)!r}\n" + CYCLES)
    assert proc.returncode == 0, explain(proc)
    report = json.loads(proc.stdout.split("RSS ", 1)[1])
    for name, (before, after) in report.items():
        growth = (after - before) / 2**20
        print(f"{name}: RSS {before / 2**20:.1f} -> {after / 2**20:.1f} MiB over 200 cycles "
              f"({growth:+.2f} MiB)")
        assert growth < 50.0, f"{name}: RSS grew by {growth:.1f} MiB over 200 cycles"


# ---- clean exit of an fmpy process ---------------------------------------------------------
EXIT_SCENARIOS = {
    # plant and controller loaded, stepped, freed (fmpy dlcloses each library), exit
    "two-fmus-freed": '''
        loop = FmpyLoop(PLANT, CTRL, "", {}, {})
        for _ in range(20):
            loop.step()
        loop.close()
    ''',
    # instances and libraries left to the process exit
    "not-freed": '''
        loops = [FmpyLoop(PLANT, CTRL, f"_{k}", {}, {}) for k in range(2)]
        for _ in range(20):
            for loop in loops:
                loop.step()
    ''',
    # a second (and third) instance of every FMU, freed and concurrent, from one unzip folder
    "second-instance": '''
        for path in [PLANT, *CONTROLLER_PATHS]:
            first = Harness(path, "first").start()
            second = Harness(path, "second", unzipdir=first.unzipdir).start()
            for h in (first, second):
                assert h.step(1e-3) == 0, h.errors()
            second.fmu.terminate(); second.fmu.freeInstance()
            third = Harness(path, "third", unzipdir=first.unzipdir).start()
            assert third.step(1e-3) == 0, third.errors()
            first.close(); third.close()
    ''',
}


@pytest.mark.parametrize("scenario", sorted(EXIT_SCENARIOS))
def test_fmpy_process_exits_cleanly(fmu_dir, scenario):
    plant = require_fmu(fmu_dir, "AgcPlant")
    controllers = [require_fmu(fmu_dir, n) for n in CONTROLLERS]
    code = (f"from test_instances import FmpyLoop\nfrom fmu_harness import Harness\n"
            f"PLANT = {str(plant)!r}\nCTRL = {str(controllers[-1])!r}\n"
            f"CONTROLLER_PATHS = {[str(c) for c in controllers]!r}\n"
            + textwrap.dedent(EXIT_SCENARIOS[scenario]) + "print('END')\n")
    proc = run_python(code)
    assert proc.returncode == 0 and "END" in proc.stdout, explain(proc)


@pytest.mark.parametrize("numpy_import", ["module", "lazy"])
def test_numpy_probe_exits_cleanly_in_fmpy(tmp_path, numpy_import):
    probe = build_probe(tmp_path, numpy_import=numpy_import)
    proc = run_python(f'''
        from fmu_harness import Harness
        for k in range(3):
            h = Harness({str(probe)!r}, f"i{{k}}").start({{"u": 1.0}})
            assert h.step(0.5) == 0, h.errors()
            assert abs(h.get("y") - (1 - 2.718281828459045 ** -0.5)) < 1e-9
            h.close()
        print("END")
    ''')
    assert proc.returncode == 0 and "END" in proc.stdout, explain(proc)


SECOND_INSTANCE = '''
    from fmu_harness import Harness
    # a plain host: the master's isolation keeps the script's modules, which hides the bug
    first = Harness(PATH, "first", isolate=False).start({"x_ref": 5e-4})
    assert first.step(1e-3) == 0, first.errors()
    first.close()
    second = Harness(PATH, "second", isolate=False).start({"x_ref": 5e-4})
    assert second.step(1e-3) == 0, second.errors()
    second.close()
    print("END")
'''


@pytest.mark.parametrize("restore", [True, False], ids=["workaround", "control"])
def test_second_instance_of_a_registration_only_script(tmp_path, restore):
    """A script without a function of its own (like the controller scripts): with the lost
    reference given back, a second instance works and the process exits 0; without it (the
    control), the script's module dict is freed at the first instantiation."""
    probe = build_probe(tmp_path, numpy_import=None, restore=restore)
    proc = run_python(f"PATH = {str(probe)!r}\n" + textwrap.dedent(SECOND_INSTANCE))
    if restore:
        assert proc.returncode == 0 and "END" in proc.stdout, explain(proc)
    else:
        assert proc.returncode != 0 and "END" not in proc.stdout, \
            "the lost-reference bug no longer reproduces: " + explain(proc)
