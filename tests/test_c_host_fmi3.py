"""The FMI 3.0 FMUs in a non-Python host: ``tests/c_host/fmi3_host.c``, compiled with gcc.

The host is the FMI 3 twin of ``fmi2_host.c`` (same options, plus ``-r``, a state round trip
through the serialised bytes, and ``-2`` for an FMI 2.0 FMU in the same process: a mixed
system with both embedded-interpreter binaries). The environment is the recipe of ``docs/fmi3.md`` and nothing
else: libpython preloaded and ``PYTHONPATH`` naming the venv's ``site-packages``. Unlike the
pythonfmu 0.7.0 binary, pythonfmu3's embedded interpreter does not find the venv through
``PATH``: a probe FMU that imports a package installed only in the venv shows both.
"""
from __future__ import annotations

import contextlib
import io
import subprocess
import sys
import sysconfig
import textwrap
from pathlib import Path

import pytest

from conftest import ROOT, require_fmu, require_fmu3
from fmu_plant import physics
from test_c_host import HERE, X_REF, Unzipped, compile_host, explain, libpython, unzipper
from test_c_host import run_host as run_c_host

SOURCE = HERE / "c_host" / "fmi3_host.c"
CONTROLLERS = ("PidController", "BacksteppingController", "AdaptiveBacksteppingController")


def host_env(pythonpath: bool = True) -> dict:
    """The whole environment of a host process: the documented recipe, nothing inherited
    (``pythonpath=False``: the FMI 2 recipe, the venv's ``bin`` first on ``PATH`` instead)."""
    env = {"PATH": "/usr/bin:/bin", "LD_PRELOAD": str(libpython())}
    if pythonpath:
        env["PYTHONPATH"] = sysconfig.get_paths()["purelib"]
    else:
        env["PATH"] = f"{Path(sys.executable).parent}:{env['PATH']}"
    return env


@pytest.fixture(scope="module")
def host(tmp_path_factory) -> Path:
    return compile_host(SOURCE, tmp_path_factory)


@pytest.fixture(scope="module")
def unzipped(fmu3_dir, tmp_path_factory):
    return unzipper(lambda name: require_fmu3(fmu3_dir, name),
                    tmp_path_factory.mktemp("unzipped3"))


def run_host(host, fmus, env=None, **kwargs):
    """The FMI 2 test's runner, in the FMI 3 environment by default."""
    return run_c_host(host, fmus, env=env or host_env(), **kwargs)


def test_plant_runs_in_c_host(host, unzipped):
    plant = unzipped("AgcPlant")
    proc, out = run_host(host, [plant], sets=[(0, "v", 1.0)],
                         outs=[(0, n) for n in ("x", "xdot", "u")])
    assert proc.returncode == 0, explain(proc)
    assert "DONE 1000 steps" in proc.stdout
    assert out[(0, "u")] == pytest.approx(physics.DEFAULTS["m_r"] * (1.0 - physics.DEFAULTS["b_r"]))
    assert out[(0, "xdot")] == pytest.approx(physics.steady_velocity(1.0, 0.0, physics.DEFAULTS),
                                             rel=1e-3)


def test_bad_input_is_discard_in_c_host(host, unzipped):
    """A NaN input: the host's next fmi3DoStep gets Discard (status 2), never Fatal."""
    plant = unzipped("AgcPlant")
    proc, _ = run_host(host, [plant], sets=[(0, "v", float("nan"))], stop=0.01)
    assert proc.returncode == 2, explain(proc)
    assert "FAIL fmi3DoStep returned status 2 for AgcPlant" in proc.stdout
    assert "input v = nan refused" in proc.stdout


@pytest.mark.parametrize("name", CONTROLLERS)
def test_closed_loop_in_c_host_matches_the_master_and_restores_its_state(host, unzipped,
                                                                         fmu3_dir, name):
    """Plant and controller (two libraries, one interpreter) in one C process, Jacobi coupling:
    the final state equals the master's, bit for bit, and a state round trip through the
    serialised bytes at half time gives the same second half."""
    from orchestrator.master.system import agc_system

    plant, ctrl = unzipped("AgcPlant"), unzipped(name)
    state = ("x", "xdot", "p_L", "z")
    links = [((0, n), (1, n)) for n in ("x", "xdot", "p_L")] + [((1, "v"), (0, "v"))]
    proc, out = run_host(host, [plant, ctrl], sets=[(1, "x_ref", X_REF)], options=("-r",),
                         outs=[(0, n) for n in state], links=links, stop=0.5)
    assert proc.returncode == 0, explain(proc)
    assert "SAME" in proc.stdout.splitlines()
    result = agc_system(fmu3_dir / "AgcPlant.fmu", fmu3_dir / f"{name}.fmu").run(
        0.5, 1e-3, inputs={"controller.x_ref": X_REF}, coupling="jacobi", progress=False,
        record=[f"plant.{n}" for n in state])
    for n in state:
        assert out[(0, n)] == float(result[f"plant.{n}"][-1]), n


@pytest.mark.parametrize("options", [("-n", "3"), ("-k",), ("-K",)],
                         ids=["third-instance", "exit-without-free", "no-dlclose"])
@pytest.mark.parametrize("name", ["AgcPlant", "AdaptiveBacksteppingController"])
def test_c_host_exits_cleanly(host, unzipped, name, options):
    fmu = unzipped(name)
    port, probe = ("v", "x") if name == "AgcPlant" else ("x_ref", "v")
    sets, outs = [(0, port, 1.0 if name == "AgcPlant" else X_REF)], [(0, probe)]
    proc, out = run_host(host, [fmu], sets=sets, outs=outs, options=options, stop=0.2)
    assert proc.returncode == 0, explain(proc)
    _, single = run_host(host, [fmu], sets=sets, outs=outs, stop=0.2)
    assert out == single


@pytest.mark.parametrize("first", ["fmi2-plant-first", "fmi3-controller-first"])
def test_mixed_system_in_one_c_process(host, unzipped, fmu_dir, fmu3_dir, tmp_path, first):
    """An FMI 2.0 plant (pythonfmu 0.7.0 binary) and an FMI 3.0 controller (pythonfmu3 binary)
    in one C process, whichever library starts the shared interpreter: the final state equals
    the master's on the same pair, bit for bit, and the process exits 0. Environment: both
    recipes (the venv's bin first on PATH, and PYTHONPATH)."""
    from orchestrator.master.system import agc_system

    name = "AdaptiveBacksteppingController"
    plant, ctrl = Unzipped(require_fmu(fmu_dir, "AgcPlant"), tmp_path), unzipped(name)
    plant.flag = "-2"  # fmi3_host's option for an FMI 2.0 FMU
    fmus = [plant, ctrl] if first == "fmi2-plant-first" else [ctrl, plant]
    p, c = fmus.index(plant), fmus.index(ctrl)
    state = ("x", "xdot", "p_L", "z")
    links = [((p, n), (c, n)) for n in ("x", "xdot", "p_L")] + [((c, "v"), (p, "v"))]
    env = {**host_env(), "PATH": host_env(pythonpath=False)["PATH"]}
    proc, out = run_host(host, fmus, sets=[(c, "x_ref", X_REF)], outs=[(p, n) for n in state],
                         links=links, stop=0.5, env=env)
    assert proc.returncode == 0, explain(proc)
    result = agc_system(fmu_dir / "AgcPlant.fmu", fmu3_dir / f"{name}.fmu").run(
        0.5, 1e-3, inputs={"controller.x_ref": X_REF}, coupling="jacobi", progress=False,
        record=[f"plant.{n}" for n in state])
    for n in state:
        assert out[(p, n)] == float(result[f"plant.{n}"][-1]), n


PROBE = textwrap.dedent('''
    """FMI 3 probe written by tests/test_c_host_fmi3.py: imports a package of the venv."""
    from pythonfmu3 import Fmi3Causality, Fmi3Slave, Fmi3Variability, Float64

    from fmu_common.pythonfmu_workarounds import pin_interpreter_state


    class VenvProbe(Fmi3Slave):
        def __init__(self, **kwargs):
            super().__init__(**kwargs)
            # pythonfmu3 frees its interpreter state twice at a C host's exit, a crash that
            # depends on the heap's layout: pinned as in every FMU of the project
            pin_interpreter_state(self.resources, instances_share_it=True)
            import fmpy  # installed in the venv only, not in the base interpreter
            self.found, self.time = 1.0, 0.0
            self.register_variable(Float64("time", causality=Fmi3Causality.independent,
                                           variability=Fmi3Variability.continuous))
            self.register_variable(Float64("found", causality=Fmi3Causality.output))

        def do_step(self, current_time, step_size):
            return True
''')


def test_fmi3_binary_finds_the_venv_through_pythonpath_not_path(host, tmp_path):
    base = subprocess.run([sys.base_prefix + "/bin/python3", "-c", "import fmpy"],
                          capture_output=True)
    if base.returncode == 0:
        pytest.skip("fmpy is importable from the base interpreter too: no venv-only package")
    from pythonfmu3 import FmuBuilder

    script = tmp_path / "venv_probe.py"
    script.write_text(PROBE)
    with contextlib.redirect_stdout(io.StringIO()):
        fmu = Unzipped(Path(FmuBuilder.build_FMU(script, dest=tmp_path,
                                                 project_files=[ROOT / "fmu_common"])), tmp_path)
    proc, out = run_host(host, [fmu], outs=[(0, "found")], stop=0.001)
    assert proc.returncode == 0 and out[(0, "found")] == 1.0, explain(proc)
    proc, _ = run_host(host, [fmu], stop=0.001, env=host_env(pythonpath=False))
    assert proc.returncode == 2 and "No module named 'fmpy'" in proc.stdout, explain(proc)
