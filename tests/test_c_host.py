"""The FMUs in a non-Python host: ``tests/c_host/fmi2_host.c``, compiled with the system gcc.

The host dlopens ``binaries/linux64/<id>.so`` from the unzipped FMU, instantiates with a logger
that prints every message, sets start values, initialises, steps 1 s at 1 ms, prints outputs,
terminates, frees, closes the libraries and returns 0. The environment is the recipe of
``docs/non-python-hosts.md`` and nothing else: libpython of the interpreter that has numpy and
scipy preloaded, and the venv's ``bin`` first on ``PATH`` (the embedded interpreter finds its
prefix, and the venv's ``site-packages`` through ``pyvenv.cfg``, by searching ``PATH`` for
``python3``). Each run is a subprocess: its exit status is what is tested.
"""
from __future__ import annotations

import math
import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description

from conftest import require_fmu
from fmu_plant import physics
from test_instances import build_probe

HERE = Path(__file__).resolve().parent
SOURCE = HERE / "c_host" / "fmi2_host.c"
FMUS = ("AgcPlant", "PidController", "BacksteppingController", "AdaptiveBacksteppingController")
CONTROLLERS = FMUS[1:]
X_REF = 0.5e-3


def libpython() -> Path:
    """The shared libpython of this interpreter (the one with numpy and scipy)."""
    path = Path(sysconfig.get_config_var("LIBDIR")) / sysconfig.get_config_var("INSTSONAME")
    if not path.is_file():
        pytest.skip(f"no shared libpython at {path} (interpreter built without --enable-shared)")
    return path


def host_env() -> dict:
    """The whole environment of a host process: the documented recipe, nothing inherited."""
    return {"PATH": f"{Path(sys.executable).parent}{os.pathsep}/usr/bin{os.pathsep}/bin",
            "LD_PRELOAD": str(libpython())}


def compile_host(source: Path, tmp_path_factory) -> Path:
    """``source`` compiled with gcc against fmpy's FMI headers (skips without gcc)."""
    gcc = shutil.which("gcc")
    if gcc is None:
        pytest.skip("no gcc on PATH")
    headers = Path(__import__("fmpy").__file__).parent / "c-code"  # fmi2/fmi3FunctionTypes.h
    out = tmp_path_factory.mktemp("c_host") / source.stem
    subprocess.run([gcc, "-std=c99", "-O1", "-Wall", "-Werror", f"-I{headers}", str(source),
                    "-o", str(out), "-ldl"], check=True, capture_output=True, text=True)
    return out


@pytest.fixture(scope="module")
def host(tmp_path_factory) -> Path:
    return compile_host(SOURCE, tmp_path_factory)


class Unzipped:
    """An FMU unzipped for the host: its ``-f`` argument and value references by name."""

    def __init__(self, fmu: Path, root: Path):
        self.dir = root / fmu.stem
        with zipfile.ZipFile(fmu) as archive:
            archive.extractall(self.dir)
        md = read_model_description(str(fmu))
        self.arg = f"{self.dir}:{md.coSimulation.modelIdentifier}:{md.guid}"
        self.vr = {v.name: v.valueReference for v in md.modelVariables}


def unzipper(find, root: Path):
    """``get(name)``: the FMU ``find(name)`` unzipped once into ``root`` (an :class:`Unzipped`)."""
    cache = {}

    def get(name):
        if name not in cache:
            cache[name] = Unzipped(find(name), root)
        return cache[name]
    return get


@pytest.fixture(scope="module")
def unzipped(fmu_dir, tmp_path_factory):
    return unzipper(lambda name: require_fmu(fmu_dir, name), tmp_path_factory.mktemp("unzipped"))


def run_host(host, fmus, sets=(), outs=(), links=(), options=(), stop=1.0, env=None):
    """Run the host on ``fmus`` (Unzipped); ``sets``/``outs``/``links`` name variables as
    ``(fmu index, name[, value])``; ``env`` the whole environment (default :func:`host_env`).
    Returns (completed process, {(index, name): value})."""
    args = [str(host), *options, "-t", repr(stop)]
    for f in fmus:
        args += [getattr(f, "flag", "-f"), f.arg]  # fmi3_host: "-2" for an FMI 2.0 FMU
    for i, name, value in sets:
        args += ["-s", f"{i}:{fmus[i].vr[name]}={value!r}"]
    for i, name in outs:
        args += ["-o", f"{i}:{fmus[i].vr[name]}"]
    for (i, out), (j, inp) in links:
        args += ["-c", f"{i}:{fmus[i].vr[out]}>{j}:{fmus[j].vr[inp]}"]
    proc = subprocess.run(args, env=env or host_env(), capture_output=True, text=True,
                          timeout=120)
    values = {}
    by_vr = {(i, f.vr[n]): n for i, f in enumerate(fmus) for n in f.vr}
    for line in proc.stdout.splitlines():
        if line.startswith("OUT "):
            _, i, vr, value = line.split()
            values[(int(i), by_vr[(int(i), int(vr))])] = float(value)
    return proc, values


def explain(proc) -> str:
    return f"exit status {proc.returncode}\nstdout tail:\n{proc.stdout[-1500:]}\n" \
           f"stderr tail:\n{proc.stderr[-1500:]}"


def test_plant_runs_in_c_host(host, unzipped):
    plant = unzipped("AgcPlant")
    proc, out = run_host(host, [plant], sets=[(0, "v", 1.0)],
                         outs=[(0, n) for n in ("x", "xdot", "u")])
    assert proc.returncode == 0, explain(proc)
    assert "DONE 1000 steps" in proc.stdout
    # a held 1 V: the dead zone passes m_r (v - b_r), the piston slides at its steady speed
    assert out[(0, "u")] == pytest.approx(physics.DEFAULTS["m_r"] * (1.0 - physics.DEFAULTS["b_r"]))
    assert out[(0, "xdot")] == pytest.approx(physics.steady_velocity(1.0, 0.0, physics.DEFAULTS),
                                             rel=1e-3)
    assert 0.0 < out[(0, "x")] < out[(0, "xdot")] * 1.0


@pytest.mark.parametrize("name", CONTROLLERS)
def test_controller_runs_in_c_host(host, unzipped, name):
    ctrl = unzipped(name)
    proc, out = run_host(host, [ctrl], sets=[(0, "x_ref", X_REF)],
                         outs=[(0, n) for n in ("v", "x_d", "e")])
    assert proc.returncode == 0, explain(proc)
    # x_ref set before initialisation: bumpless, the prefilter starts at rest on the measured
    # x = 0 and approaches x_ref along its step response; x stays 0
    from fmu_controller import prefilter

    x_d = X_REF * prefilter.step_response(1.0, 10.0)
    assert out[(0, "x_d")] == pytest.approx(x_d, rel=1e-9)
    assert out[(0, "e")] == pytest.approx(-X_REF * prefilter.step_response(0.999, 10.0),
                                          rel=1e-9)
    assert 0.0 < out[(0, "v")] <= 10.0   # the command extends the piston, within +-v_max


def test_logger_callback_prints_the_fmu_messages(host, unzipped):
    plant = unzipped("AgcPlant")
    proc, out = run_host(host, [plant], sets=[(0, "x", 0.25)], outs=[(0, "x")], stop=0.01)
    assert proc.returncode == 0, explain(proc)  # fmi2SetReal cannot fail in pythonfmu 0.7.0
    assert "fmi2SetReal on output 'x' refused" in proc.stdout
    assert out[(0, "x")] == 0.0  # not obeyed: the piston did not jump


@pytest.mark.parametrize("name", CONTROLLERS)
def test_closed_loop_in_c_host_matches_the_project_master(host, unzipped, fmu_dir, name):
    """Two FMUs (two libraries, one interpreter) in one C process, Jacobi coupling as in the
    host: the final plant state equals the fmpy master's with coupling='jacobi', bit for bit."""
    from orchestrator.master.system import agc_system

    plant, ctrl = unzipped("AgcPlant"), unzipped(name)
    state = ("x", "xdot", "p_L", "z")
    links = [((0, n), (1, n)) for n in ("x", "xdot", "p_L")] + [((1, "v"), (0, "v"))]
    proc, out = run_host(host, [plant, ctrl], sets=[(1, "x_ref", X_REF)],
                         outs=[(0, n) for n in state], links=links)
    assert proc.returncode == 0, explain(proc)
    result = agc_system(fmu_dir / "AgcPlant.fmu", fmu_dir / f"{name}.fmu").run(
        1.0, 1e-3, inputs={"controller.x_ref": X_REF}, coupling="jacobi", progress=False,
        record=[f"plant.{n}" for n in state])
    for n in state:
        assert out[(0, n)] == float(result[f"plant.{n}"][-1]), n


@pytest.mark.parametrize("options", [("-n", "3"), ("-k",), ("-K",)],
                         ids=["third-instance", "exit-without-free", "no-dlclose"])
@pytest.mark.parametrize("name", FMUS)
def test_c_host_exits_cleanly(host, unzipped, name, options):
    """Earlier instances freed before the one that runs, or instances and libraries left for
    the process exit: status 0, and the run is the same as a single instance's."""
    fmu = unzipped(name)
    port = "v" if name == "AgcPlant" else "x_ref"
    probe = "x" if name == "AgcPlant" else "v"
    sets, outs = [(0, port, 1.0 if name == "AgcPlant" else X_REF)], [(0, probe)]
    proc, out = run_host(host, [fmu], sets=sets, outs=outs, options=options, stop=0.2)
    assert proc.returncode == 0, explain(proc)
    _, single = run_host(host, [fmu], sets=sets, outs=outs, stop=0.2)
    assert out == single and math.isfinite(out[(0, probe)])


@pytest.mark.parametrize("numpy_import", ["module", "lazy"])
def test_numpy_fmu_exits_cleanly_in_c_host(host, tmp_path, numpy_import):
    """An FMU importing numpy and scipy (at module level or in a method) exits with status 0:
    the exit crash of pythonfmu 0.7.0 is avoided by fmu_common.pythonfmu_workarounds."""
    fmu = Unzipped(build_probe(tmp_path, numpy_import=numpy_import), tmp_path)
    proc, out = run_host(host, [fmu], sets=[(0, "u", 2.0)], outs=[(0, "y")])
    assert proc.returncode == 0, explain(proc)
    assert out[(0, "y")] == pytest.approx(2.0 * (1.0 - math.exp(-1.0)), rel=1e-6)


def valgrind_errors_at_unload(log: str) -> list[str]:
    """valgrind's invalid-access reports raised from the library's ELF destructor."""
    blocks = [b for b in log.split("\n\n") if "Invalid" in b]
    return [b for b in blocks if "finalizePythonInterpreter" in b or "onLibraryUnload" in b]


def test_double_destruction_at_exit_under_valgrind(host, tmp_path):
    """The trigger of the exit crash, made deterministic: under valgrind, the probe with the
    PyState pin disabled (the control) reads the freed block from the library's ELF destructor
    at exit; with the workaround nothing does. (Whether the stray write then crashes depends on
    the heap layout: always in a C host with numpy in a shell, not under every environment.)"""
    valgrind = shutil.which("valgrind")
    if valgrind is None:
        pytest.skip("no valgrind on PATH")
    env = {**host_env(), "PYTHONMALLOC": "malloc"}  # valgrind sees every Python allocation
    runs = {}
    for pin in (True, False):
        out = tmp_path / ("pinned" if pin else "unpinned")
        out.mkdir()
        fmu = Unzipped(build_probe(out, numpy_import="no", pin=pin), out)
        runs[pin] = subprocess.Popen(  # both at once: each takes about 10 s
            [valgrind, "--error-limit=no", "--leak-check=no", "--undef-value-errors=no",
             str(host), "-t", "0.001", "-f", fmu.arg],
            env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    logs = {pin: proc.communicate(timeout=300)[0] for pin, proc in runs.items()}
    for pin, log in logs.items():
        assert "DONE 1 steps" in log and runs[pin].returncode == 0, log[-3000:]
    assert valgrind_errors_at_unload(logs[True]) == []
    unpinned = valgrind_errors_at_unload(logs[False])
    assert unpinned, "the double destruction no longer reproduces: re-check the workaround"
    assert "free'd" in unpinned[0]
