"""Running an exported ``.ssp`` in OpenModelica's OMSimulator: its Python API and its program.

OMSimulator is not a pip install here (its package downloads its binary at install time); it is
built from source (docs/openmodelica.md) into a prefix, :func:`home` (``OMSIMULATOR_HOME``),
which holds ``bin/OMSimulator`` and, under ``lib/<triplet>/``, ``libOMSimulator.so`` and the
``OMSimulator`` Python package. Nothing of the project needs it: these runners are for checking
an archive by hand (``tests/test_interop_omsimulator.py`` runs them when ``OMSIMULATOR_HOME`` is
set, and is skipped otherwise).

* :func:`run_api`: the Python API (``OMSimulator.SSP(path).instantiate()``) in a subprocess of
  this interpreter with the package on ``PYTHONPATH``; the API reads the SSD with lxml, takes the
  stop time from the ``DefaultExperiment`` but not the step from the SSD (default 1 ms): both
  are set. A Python process has libpython loaded already: no preload.
* :func:`run_program`: the ``OMSimulator`` program with libpython preloaded and this
  interpreter's ``bin`` first on ``PATH`` (:func:`orchestrator.archives.hosts.host_environment`),
  in a scratch working directory (it creates its temporary folders there); it takes
  ``--stopTime`` (default 1 s, not the ``DefaultExperiment``'s) and the step from the System's
  ``org.openmodelica`` annotation, and exits 0 even when it logged errors: the log is returned.
  ``--tempDir``/``--workingDir`` are never passed: OMSimulator stores them in
  ``~/.omsimulator/settings.json`` for every later run.
"""
from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from orchestrator.archives.hosts import explain_exit, host_environment
from orchestrator.master.fmi import CosimError

VARIABLE = "OMSIMULATOR_HOME"


def home() -> Path | None:
    """The OMSimulator install prefix named by ``OMSIMULATOR_HOME``, or None."""
    value = os.environ.get(VARIABLE, "").strip()
    return Path(value) if value else None


def package_folder(prefix: Path) -> Path:
    """The folder holding the ``OMSimulator`` Python package of the install ``prefix``."""
    found = sorted(prefix.glob("lib*/**/OMSimulator/capi.py"))
    if not found:
        raise CosimError(f"no OMSimulator Python package under {prefix}/lib (is {VARIABLE} "
                         "the install prefix of an OMSimulator build?)")
    return found[0].parent.parent


def run_api(ssp, stop_time: float, step_size: float | None, names, prefix: Path | None = None,
            result: Path | None = None, timeout: float = 600) -> dict:
    """The archive ``ssp`` through OMSimulator's Python API; the final value of each
    ``"instance.variable"`` of ``names``, ``"time"`` and ``"log"`` (OMSimulator's messages).
    ``step_size`` None leaves the API's own; ``result`` names a result file to write."""
    prefix = prefix or home()
    if prefix is None:
        raise CosimError(f"set {VARIABLE} to the install prefix of OMSimulator")
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(
        [str(package_folder(prefix))] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep)
                                         if p])
    done = subprocess.run([sys.executable, "-m", "orchestrator.archives.omsimulator",
                           str(Path(ssp).resolve()), repr(float(stop_time)),
                           "-" if step_size is None else repr(float(step_size)),
                           str(Path(result).resolve()) if result else "-", *names],
                          capture_output=True, text=True, env=env, timeout=timeout)
    if done.returncode != 0:
        raise explain_exit(done.returncode, f"OMSimulator's Python API on {ssp}", done.stderr)
    values = json.loads(done.stdout.strip().splitlines()[-1])
    values["log"] = [line for line in done.stderr.splitlines() if line.strip()]
    return values


def run_program(ssp, stop_time: float, names, prefix: Path | None = None,
                timeout: float = 600) -> dict:
    """The archive ``ssp`` through the ``OMSimulator`` program; the value of each name in the
    last row of its result file (``%.12g``), ``"time"``, ``"rows"``, ``"exit"`` (its status)
    and ``"log"``."""
    prefix = prefix or home()
    if prefix is None:
        raise CosimError(f"set {VARIABLE} to the install prefix of OMSimulator")
    program = prefix / "bin" / "OMSimulator"
    with tempfile.TemporaryDirectory(prefix="agc-oms-") as scratch:
        result = Path(scratch) / "result.csv"
        done = subprocess.run([str(program), f"--stopTime={float(stop_time)!r}",
                               f"--resultFile={result}", str(Path(ssp).resolve())],
                              capture_output=True, text=True, env=host_environment(),
                              cwd=scratch, timeout=timeout)
        if not result.is_file():
            raise explain_exit(done.returncode or 1, f"OMSimulator on {ssp}",
                               done.stdout + done.stderr)
        with result.open(newline="") as handle:
            rows = list(csv.reader(handle))
    header = [h.strip() for h in rows[0]]
    last = rows[-1]
    model = _model_name(ssp)
    values = {}
    for name in names:
        column = f"{model}.{model}.{name}"
        if column not in header:
            raise CosimError(f"OMSimulator's result has no column {column}")
        values[name] = float(last[header.index(column)])
    values.update(time=float(last[0]), rows=len(rows) - 1, exit=done.returncode,
                  log=[line for line in (done.stdout + done.stderr).splitlines()
                       if line.strip()])
    return values


def _model_name(ssp) -> str:
    import zipfile
    from xml.etree import ElementTree as ET

    with zipfile.ZipFile(ssp) as archive:
        return ET.fromstring(archive.read("SystemStructure.ssd")).get("name")


def _api_main(argv) -> int:
    """In the subprocess: the API run; OMSimulator's messages (its C++ writes them to file
    descriptor 1) go to stderr, the values as one JSON line to stdout."""
    import ctypes
    import shutil

    path, stop_time, step_size, result, *names = argv
    sys.stdout.flush()
    out = os.fdopen(os.dup(1), "w")
    os.dup2(2, 1)
    scratch = tempfile.mkdtemp(prefix="agc-oms-api-")
    tempfile.tempdir = scratch   # the API's extraction and temporary folders, removed below
    try:
        from OMSimulator import SSP, Capi, CRef

        model = SSP(os.path.abspath(path))
        system = model.activeVariant.system.name
        instance = model.instantiate()
        instance.setStopTime(float(stop_time))
        if step_size != "-":
            instance.setFixedStepSize(float(step_size))
        instance.setResultFile("" if result == "-" else result)
        instance.initialize()
        instance.simulate()
        values = {name: instance.getValue(CRef(system, *name.split(".", 1))) for name in names}
        time = ctypes.c_double()
        Capi.obj.oms_getTime.argtypes = [ctypes.c_char_p, ctypes.POINTER(ctypes.c_double)]
        Capi.obj.oms_getTime(instance.modelName.encode(), ctypes.byref(time))
        values["time"] = time.value
        instance.terminate()
        instance.delete()
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    sys.stdout.flush()
    out.write(json.dumps(values) + "\n")
    out.flush()
    return 0


if __name__ == "__main__":
    sys.exit(_api_main(sys.argv[1:]))
