"""Running the project's FMUs and ``.ssp`` archives in other hosts: ecos, fmpy's SSP runner.

The FMUs embed CPython (pythonfmu), so a host process needs the shared libpython preloaded and
the interpreter with numpy and scipy first on ``PATH`` (docs/non-python-hosts.md). Without the
preload the ecos binary dies of SIGSEGV (exit 139) with no message, so every launch here
checks the environment first and turns a crash into one line that says what is missing.

:func:`run_ecos` runs an archive through ecos' Python binding (ecospy) in a subprocess with
that environment and a plain ``init`` (no parameter set named), and returns the final values.
``python -m orchestrator.archives.hosts SSP STOP STEP SET|- NAME...`` is that subprocess.

:func:`run_fmpy_ssp` runs an archive in fmpy's SSP runner (``fmpy.ssp.simulation.simulate_ssp``,
a Python host: no preload) as a user calls it, with the stop time and the step and nothing
else, in a subprocess (``python -m orchestrator.archives.hosts --fmpy ...``): the FMUs then load
into a clean interpreter, as in a user's. What that runner does (fmpy 0.3.32, its
``simulation.py``): it sets every input connector before each step from the value its source
had after the previous step, starting from 0 (nothing is passed in initialization mode: the
first step's inputs are 0, not the initial outputs); it steps every component from those values
(a Jacobi master) while ``time < stop_time``, with ``time`` summed step by step, so 3 s at 1 ms
takes 3001 steps, the last from 2.9999999999997806 s; and it labels each row with the time the
step *started*. It instantiates every FMU that is not FMI 1.0 as FMI 2.0, so an archive of FMI 3
FMUs does not load; ``fmi3_loading=True`` runs its algorithm with each FMU loaded by its own
version (fmpy's ``FMU3Slave`` behind the FMI 2 names it calls), to check such an archive, and
``initial_exchange=True`` gives the first step the initial outputs, as the other hosts do (to
tell that the first step is all that differs).
"""
from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import sysconfig
import tempfile
from pathlib import Path

from orchestrator.master.fmi import CosimError

#: what ecos' native library needs from Debian (ecospy's wheel does not bundle it)
DEBIAN_PACKAGES = ("libtbb12",)
HELP = "see docs/non-python-hosts.md"


def libpython() -> Path:
    """The shared libpython of this interpreter; a CosimError when it has none."""
    name = sysconfig.get_config_var("INSTSONAME") or ""
    path = Path(sysconfig.get_config_var("LIBDIR") or "") / name
    if ".so" not in name or not path.is_file():
        raise CosimError(f"{sys.executable} has no shared libpython ({path}): a non-Python host "
                         "cannot load these FMUs with it; use a Python built with "
                         f"--enable-shared ({HELP})")
    return path


def host_environment(base: dict | None = None) -> dict:
    """``base`` (default: this process's environment) with libpython preloaded and this
    interpreter's ``bin`` folder first on ``PATH``."""
    env = dict(os.environ if base is None else base)
    preload = [p for p in env.get("LD_PRELOAD", "").split() if p]
    lib = str(libpython())
    if lib not in preload:
        preload.insert(0, lib)
    env["LD_PRELOAD"] = " ".join(preload)
    bin_dir = str(Path(sys.executable).parent)
    env["PATH"] = os.pathsep.join([bin_dir] + [p for p in env.get("PATH", "").split(os.pathsep)
                                               if p and p != bin_dir])
    return env


def check_host_environment(env: dict) -> None:
    """Refuse, with the reason, an environment in which a host would crash or fail to load."""
    preload = env.get("LD_PRELOAD", "").split()
    if not any("libpython" in Path(p).name and Path(p).is_file() for p in preload):
        raise CosimError("LD_PRELOAD names no libpython: a non-Python host (ecos, cosim, a C "
                         "program) then crashes with SIGSEGV (exit 139) and no message when "
                         f"it loads these FMUs; preload {libpython()} ({HELP})")
    first = shutil.which("python3", path=env.get("PATH", ""))
    if first is None:
        raise CosimError(f"no python3 on PATH: the FMUs' embedded interpreter would not find "
                         f"numpy and scipy; put {Path(sys.executable).parent} first ({HELP})")


def ecos_library_problem() -> str | None:
    """Why ecospy cannot be used here (not installed, or its native library does not load),
    or None."""
    try:
        import ecospy  # noqa: F401 - loads libecosc.so
    except ImportError as error:
        return f"ecospy is not installed ({error})"
    except OSError as error:
        return (f"ecos' native library does not load ({error}); on Debian install "
                f"{' '.join(DEBIAN_PACKAGES)}")
    return None


def ecos_binary() -> Path:
    """The ``ecos`` command-line binary of ecospy, executable (the wheel ships it without the
    execute bit: a copy in the temporary folder gets it)."""
    import importlib.util

    spec = importlib.util.find_spec("ecospy")
    if spec is None or not spec.submodule_search_locations:
        raise CosimError("ecospy is not installed: pip install ecospy")
    binary = Path(list(spec.submodule_search_locations)[0]) / "binaries" / "ecos"
    if not binary.is_file():
        raise CosimError(f"ecospy has no ecos binary at {binary}")
    if os.access(binary, os.X_OK):
        return binary
    copy = Path(tempfile.gettempdir()) / f"agc-cosim-ecos-{binary.stat().st_size}"
    if not copy.is_file():
        shutil.copy(binary, copy)
        copy.chmod(0o755)
    return copy


def explain_exit(returncode: int, what: str, stderr: str = "") -> CosimError:
    """The error for a host process that ended with ``returncode``."""
    if returncode in (-signal.SIGSEGV, 128 + signal.SIGSEGV):
        return CosimError(f"{what} crashed (SIGSEGV, exit 139): is libpython preloaded "
                          f"(LD_PRELOAD) and the venv's bin first on PATH? ({HELP})")
    last = stderr.strip().splitlines()[-1] if stderr.strip() else "no message"
    return CosimError(f"{what} failed with exit code {returncode}: {last}")


def run_host(command: list, what: str, env: dict | None = None, check_env: bool = True,
             timeout: float = 300) -> subprocess.CompletedProcess:
    """Run ``command`` (a host process) with :func:`host_environment`; its completed process.
    The environment is checked first (``check_env``); a crash becomes a clear CosimError."""
    env = host_environment() if env is None else env
    if check_env:
        check_host_environment(env)
    done = subprocess.run([str(c) for c in command], env=env, capture_output=True, text=True,
                          timeout=timeout)
    if done.returncode != 0:
        raise explain_exit(done.returncode, what, done.stderr)
    return done


def run_ecos(ssp, stop_time: float, step_size: float, names, env: dict | None = None,
             parameter_set: str | None = None) -> dict:
    """Run the archive ``ssp`` in ecos (ecospy; a plain ``init``, or with the SSP parameter set
    ``parameter_set``) in a subprocess; the final value of each ``"instance.variable"`` of
    ``names``, and ``"time"``."""
    env = host_environment() if env is None else env
    check_host_environment(env)
    problem = ecos_library_problem()
    if problem:
        raise CosimError(problem)
    done = run_host([sys.executable, "-m", "orchestrator.archives.hosts", ssp, repr(float(stop_time)),
                     repr(float(step_size)), parameter_set or "-", *names], f"ecos on {ssp}",
                    env, check_env=False)
    return json.loads(done.stdout.strip().splitlines()[-1])


def run_fmpy_ssp(ssp, stop_time: float, step_size: float, names, fmi3_loading: bool = False,
                 initial_exchange: bool = False, timeout: float = 600) -> dict:
    """Run the archive ``ssp`` in fmpy's SSP runner in a subprocess (module docstring); the
    value of each connector ``"instance.variable"`` of ``names`` at ``stop_time`` (the row of
    the step that ends there), ``"time"`` (that end), ``"steps"`` (how many the runner took)
    and ``"log"`` (the FMUs' messages, as fmpy prints them)."""
    options = ("fmi3" if fmi3_loading else "") + ("+initial" if initial_exchange else "")
    command = [sys.executable, "-m", "orchestrator.archives.hosts", "--fmpy", ssp,
               repr(float(stop_time)), repr(float(step_size)), options or "-", *names]
    done = subprocess.run([str(c) for c in command], capture_output=True, text=True,
                          timeout=timeout)
    if done.returncode != 0:
        raise explain_exit(done.returncode, f"fmpy's SSP runner on {ssp}", done.stderr)
    lines = done.stdout.strip().splitlines()
    values = json.loads(lines[-1])
    values["log"] = lines[:-1]
    return values


def _fmi3_loading() -> None:
    """Let fmpy's SSP runner load FMI 3.0 FMUs (it instantiates everything as FMI 2.0): by the
    version in each FMU's modelDescription, fmpy's FMU3Slave behind the calls it makes."""
    from fmpy import read_model_description
    from fmpy.fmi2 import FMU2Slave
    from fmpy.fmi3 import FMU3Slave
    from fmpy.ssp import simulation

    class Fmi3Component:
        """The FMI 2 calls of fmpy.ssp.simulation on an FMI 3 Co-Simulation FMU."""

        def __init__(self, **kwargs):
            self.fmu, self.start = FMU3Slave(**kwargs), 0.0

        def instantiate(self):
            self.fmu.instantiate()

        def setupExperiment(self, startTime=0.0, **_):
            self.start = startTime

        def enterInitializationMode(self):
            self.fmu.enterInitializationMode(startTime=self.start)

        def exitInitializationMode(self):
            self.fmu.exitInitializationMode()

        def getReal(self, vr):
            return self.fmu.getFloat64(vr)

        def setReal(self, vr, values):
            self.fmu.setFloat64(vr, values)

        def doStep(self, currentCommunicationPoint, communicationStepSize):
            self.fmu.doStep(currentCommunicationPoint, communicationStepSize)

        def terminate(self):
            self.fmu.terminate()

        def freeInstance(self):
            self.fmu.freeInstance()

    def slave(**kwargs):
        md = read_model_description(kwargs["unzipDirectory"], validate=False)
        return (Fmi3Component if md.fmiVersion.startswith("3") else FMU2Slave)(**kwargs)

    def description(filename, **kwargs):
        md = read_model_description(filename, **kwargs)
        for variable in md.modelVariables:   # the runner reads and writes "Real" only
            if variable.type in ("Float64", "Float32"):
                variable.type = "Real"
        return md

    simulation.FMU2Slave = slave
    simulation.read_model_description = description


def _initial_exchange(path) -> None:
    """Give fmpy's SSP runner's first step the initial outputs (it starts every connector at
    0): before the first step, each input connector takes its source's output as read after
    initialisation."""
    from fmpy.ssp import simulation
    from fmpy.ssp.ssd import read_ssd

    sources = {f"{c.endElement}.{c.endConnector}": f"{c.startElement}.{c.startConnector}"
               for c in read_ssd(path).system.connections}
    components, instantiate, do_step = [], simulation.instantiate_fmu, simulation.do_step
    pending = [True]

    def instantiated(component, *args, **kwargs):
        instantiate(component, *args, **kwargs)
        components.append(component)

    def stepped(component, time, step_size):
        if pending:
            pending.clear()
            outputs = {f"{c.name}.{k.name}": simulation.get_value(c, k.name)
                       for c in components for k in c.connectors if k.kind == "output"}
            for c in components:
                for k in c.connectors:
                    source = sources.get(f"{c.name}.{k.name}")
                    if k.kind == "input" and source in outputs:
                        k.value = outputs[source]
        do_step(component, time, step_size)

    simulation.instantiate_fmu, simulation.do_step = instantiated, stepped


def _fmpy_main(argv) -> int:
    """In the subprocess: fmpy's SSP runner on the archive; the values at the stop time."""
    path, stop_time, step_size, options, *names = argv
    stop_time, step_size = float(stop_time), float(step_size)
    if "fmi3" in options:
        _fmi3_loading()
    if "initial" in options:
        _initial_exchange(path)
    from fmpy.ssp.simulation import simulate_ssp

    rows = simulate_ssp(path, stop_time=stop_time, step_size=step_size)
    ends = rows["time"] + step_size          # a row holds the values after its step
    last = int(abs(ends - stop_time).argmin())
    values = {name: float(rows[name][last]) for name in names}
    values.update(time=float(ends[last]), steps=len(rows))
    print(json.dumps(values))
    return 0


def _ecos_main(argv) -> int:
    """In the host subprocess: run the archive, print the final values as one JSON line."""
    from ecospy import EcosSimulation

    path, stop_time, step_size, parameter_set, *names = argv
    stop_time, step_size = float(stop_time), float(step_size)
    sim = EcosSimulation(ssp_path=str(path), step_size=step_size)
    if parameter_set == "-":
        sim.init()   # plain: no parameter set named
    else:
        sim.init(parameter_set=parameter_set)
    sim.step(round(stop_time / step_size))
    values = {name: sim.get_real(name.replace(".", "::", 1)) for name in names}
    values["time"] = sim.get_time()
    sim.terminate()
    print(json.dumps(values))
    return 0


if __name__ == "__main__":
    sys.exit(_fmpy_main(sys.argv[2:]) if sys.argv[1:2] == ["--fmpy"] else _ecos_main(sys.argv[1:]))
