"""The compiled model core (orchestrator.build.compile_core): built, really loaded, same results.

Every FMU of a process shares one interpreter, so the core an FMU runs is the first copy of its
modules imported in that process; this test process imports the source tree. The cores are
therefore compared in fresh processes (``core_child.py``), each loading its FMUs first.
"""
from __future__ import annotations

import json
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from conftest import ROOT, require_fmu
from orchestrator import build, cli
from orchestrator.build import compile_core

COMPILER = compile_core.compiler_problem()
needs_compiler = pytest.mark.skipif(bool(COMPILER), reason=f"no compiled core here: {COMPILER}")
CHILD = Path(__file__).resolve().parent / "core_child.py"


def candidates(name: str) -> set[str]:
    """The modules of the FMU ``name`` that the compiled core compiles."""
    script, packages = build.FMUS[name]
    scripts = [ROOT / s for s, _ in build.FMUS.values()]
    return {f"{p}.{m.stem}" for p in packages if p in compile_core.COMPILED_PACKAGES
            for m in compile_core.modules(ROOT / p, scripts)}


def manifest(path: Path) -> dict:
    with zipfile.ZipFile(path) as archive:
        return json.loads(archive.read(f"resources/{compile_core.MANIFEST}"))


def run_child(mode: str, fmu_dir: Path, tmp_path: Path):
    """(signals, modules loaded, log messages) of ``core_child.py mode fmu_dir``."""
    out = tmp_path / f"{mode}-{fmu_dir.name}.npz"
    proc = subprocess.run([sys.executable, str(CHILD), mode, str(fmu_dir), str(out)],
                          capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    info = json.loads(proc.stdout.strip().splitlines()[-1])
    with np.load(out) as data:
        return {k: data[k] for k in data.files}, info["modules"], info["messages"]


def model_modules(modules: dict) -> list[str]:
    """The files of the loaded model modules, without the slave modules that stay source
    (compile_core.SLAVE_MODULES)."""
    slaves = {Path(m).stem for m in compile_core.SLAVE_MODULES}
    return [path for name, path in modules.items() if name.rsplit(".", 1)[-1] not in slaves]


@pytest.fixture(scope="module")
def report_runs(fmu_dir, pure_fmu_dir, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("core_runs")
    return run_child("report", fmu_dir, tmp), run_child("report", pure_fmu_dir, tmp)


# ---- what is built --------------------------------------------------------------------------
@needs_compiler
@pytest.mark.parametrize("name", list(build.FMUS))
def test_with_a_compiler_every_model_module_is_compiled(fmu_dir, name):
    record = manifest(require_fmu(fmu_dir, name))
    assert record["fallback"] == {}, f"{name}: fell back to Python: {record['fallback']}"
    assert set(record["compiled"]) == candidates(name)
    with zipfile.ZipFile(fmu_dir / f"{name}.fmu") as archive:
        names = set(archive.namelist())
    for module, extension in record["compiled"].items():
        package = module.split(".")[0]
        assert f"resources/{package}/{extension}" in names
        assert f"resources/{package}/{module.split('.')[1]}.py" in names  # the fallback
        assert not [n for n in names if n.endswith((".c", ".pxd"))]


@pytest.mark.parametrize("name", list(build.FMUS))
def test_pure_python_fmus_bundle_no_extension(pure_fmu_dir, name):
    record = manifest(require_fmu(pure_fmu_dir, name))
    assert record["compiled"] == {}
    assert set(record["fallback"]) == candidates(name)
    assert set(record["fallback"].values()) == {"--pure-python"}
    with zipfile.ZipFile(pure_fmu_dir / f"{name}.fmu") as archive:
        assert not [n for n in archive.namelist() if n.startswith("resources/")
                    and n.endswith((".so", ".pyd"))]


def test_build_leaves_the_source_tree_untouched(fmu_dir):
    # fmu_dir has been compiled: its C files, objects and extensions went to a temporary folder
    made = [p for package in ("fmu_common", *compile_core.COMPILED_PACKAGES)
            for p in (ROOT / package).rglob("*")
            if p.suffix in (".c", ".o", ".so", ".pyd", ".html") or p.name == "build"]
    assert not made and not (ROOT / "build").exists(), made


# ---- which core runs ------------------------------------------------------------------------
@needs_compiler
def test_compiled_fmus_run_the_compiled_core_and_say_so(report_runs):
    (_, modules, messages), _ = report_runs
    assert modules and all(path.endswith(".so") for path in model_modules(modules)), modules
    cores = [m for m in messages if m.startswith("model core:")]
    assert len(cores) == 2 and all("compiled (Cython" in m and "pure Python" not in m
                                   for m in cores), messages


def test_pure_fmus_run_python_and_say_why(report_runs):
    _, (_, modules, messages) = report_runs
    assert modules and all(path.endswith(".py") for path in modules.values()), modules
    cores = [m for m in messages if m.startswith("model core:")]
    assert cores and all(m.startswith("model core: pure Python (--pure-python)") for m in cores)


@needs_compiler
def test_an_extension_for_another_python_is_ignored_and_its_py_runs(fmu_dir, tmp_path, opened):
    # an FMU moved to another Python version: its extension's ABI tag is not this one's
    source, moved = fmu_dir / f"{build.PLANT}.fmu", tmp_path / f"{build.PLANT}.fmu"
    with zipfile.ZipFile(source) as old, zipfile.ZipFile(moved, "w") as new:
        for item in old.infolist():
            name = item.filename.replace(sys.implementation.cache_tag, "cpython-399")
            new.writestr(name, old.read(item))
    from fmu_common import model_core

    with zipfile.ZipFile(moved) as archive:
        archive.extractall(tmp_path / "unzipped")
    resources = tmp_path / "unzipped" / "resources"
    sys.path.insert(0, str(resources))
    try:  # a fresh import from that folder, as the FMU's interpreter would do it
        saved = {k: sys.modules.pop(k) for k in list(sys.modules) if k.startswith("fmu_plant")}
        import fmu_plant.physics as physics
        assert physics.__file__ == str(resources / "fmu_plant" / "physics.py")
        text = model_core.describe(str(resources))
    finally:
        sys.path.remove(str(resources))
        sys.modules.update(saved)
    assert text.startswith(f"model core: pure Python (built for {sys.implementation.cache_tag}")
    assert "fmu_plant.physics" in text
    h = opened(moved)  # and the FMU runs on its .py
    h.set(v=1.0)
    assert h.step(1e-3) == 0 and h.get("x") > 0.0


@needs_compiler
def test_an_extension_that_does_not_load_falls_back_to_its_py(fmu_dir, tmp_path):
    # an extension of this interpreter's tag that cannot load (another C library, say)
    with zipfile.ZipFile(fmu_dir / f"{build.PLANT}.fmu") as archive:
        archive.extractall(tmp_path)
    resources = tmp_path / "resources"
    extension = resources / "fmu_plant" / manifest(fmu_dir / f"{build.PLANT}.fmu")[
        "compiled"]["fmu_plant.physics"]
    extension.write_bytes(b"\x7fELF, but not for this machine\n" * 64)  # dlopen refuses it
    code = ("import sys; sys.path.insert(0, sys.argv[1]); import fmu_plant.physics as m; "
            "from fmu_common import model_core; print(m.__file__); "
            "print(model_core.describe(sys.argv[1])); print(m.advance((0, 0, 0, 0), (1, 0), "
            "1e-3, m.DEFAULTS)[0] > 0)")
    proc = subprocess.run([sys.executable, "-c", code, str(resources)], capture_output=True,
                          text=True, cwd=tmp_path, timeout=60)
    assert proc.returncode == 0, proc.stderr
    path, text, moved = proc.stdout.splitlines()
    assert path == str(resources / "fmu_plant" / "physics.py") and moved == "True"
    # fmu_common.floats, which physics imports, still runs compiled
    fell_back = text.split("pure Python (its extension did not load: ", 1)
    assert len(fell_back) == 2 and fell_back[1].endswith("): fmu_plant.physics"), text


@needs_compiler
def test_a_compiled_slave_core_that_does_not_load_falls_back_and_the_fmu_runs(fmu_dir, tmp_path,
                                                                              opened):
    # the FMI layer's compiled modules (fmu_common.core, .floats) fall back like the model's
    source, broken = fmu_dir / f"{build.PLANT}.fmu", tmp_path / f"{build.PLANT}.fmu"
    extension = manifest(source)["compiled"]["fmu_common.core"]
    with zipfile.ZipFile(source) as old, zipfile.ZipFile(broken, "w") as new:
        for item in old.infolist():
            data = old.read(item)
            if item.filename == f"resources/fmu_common/{extension}":
                data = b"\x7fELF, but not for this machine\n" * 64
            new.writestr(item, data)
    h = opened(broken)
    h.set(v=1.0)
    assert h.step(1e-3) == 0 and h.get("x") > 0.0
    cores = [text for _, text in h.messages if text.startswith("model core:")]
    assert cores and "its extension did not load" in cores[0] and "fmu_common.core" in cores[0]
    assert "fmu_plant.physics" in cores[0].split("pure Python")[0]  # the model stays compiled


# ---- same results ---------------------------------------------------------------------------
@needs_compiler
def test_compiled_and_pure_cores_agree_bit_for_bit_on_the_report_runs(report_runs):
    (compiled, _, _), (pure, _, _) = report_runs
    assert compiled.keys() == pure.keys() and len(compiled) > 20
    differ = [k for k in pure if not np.array_equal(compiled[k], pure[k])]
    assert not differ, f"{len(differ)} signals differ, e.g. {differ[:3]}"
    assert any(np.ptp(v) > 0 for k, v in pure.items() if k.endswith("|plant.x"))


@needs_compiler
def test_compiled_core_in_libcosim_matches_the_pure_core(fmu_dir, pure_fmu_dir, tmp_path):
    compiled, modules, _ = run_child("libcosim", fmu_dir, tmp_path)
    pure, _, _ = run_child("libcosim", pure_fmu_dir, tmp_path)
    assert all(path.endswith(".so") for path in model_modules(modules))
    assert compiled.keys() == pure.keys() and len(compiled) == 12
    assert all(np.array_equal(compiled[k], pure[k]) for k in pure), (compiled, pure)


# ---- when it cannot compile -----------------------------------------------------------------
@needs_compiler
def test_a_stale_pxd_falls_back_to_python_with_a_warning(tmp_path):
    package = tmp_path / "fmu_plant"
    shutil.copytree(ROOT / "fmu_plant", package, ignore=shutil.ignore_patterns("__pycache__"))
    pxd = package / "physics.pxd"  # as after someone added an argument to advance()
    pxd.write_text(pxd.read_text().replace("cpdef tuple advance(x, u, double dt, params)",
                                           "cpdef tuple advance(x, u, double dt, params, extra)"))
    with compile_core.Core() as core:
        files = core.project_files("Stale", [package],
                                   [ROOT / script for script, _ in build.FMUS.values()])
        warnings = core.warnings("Stale")
        # sensors, whose record derives from physics' C type, goes with it; the package's
        # other modules (mill_sensors, which imports sensors, stand, ...) stay compiled
        assert core.summary("Stale").endswith(
            "pure Python: fmu_plant.physics, fmu_plant.sensors)"), core.summary("Stale")
        bundled = {f.name for f in files[0].iterdir()}
    assert len(warnings) == 2 and warnings[0].startswith(
        "fmu_plant.physics stays pure Python: compilation failed: ")
    assert "fmu_plant/physics.py:" in warnings[0]  # where, as Cython says it
    assert warnings[0].endswith("(is fmu_plant/physics.pxd up to date with physics.py?)")
    assert warnings[1].startswith("fmu_plant.sensors stays pure Python: compiled module did "
                                  "not import: ") and "PlantVariables" in warnings[1]
    assert "physics.py" in bundled and "sensors.py" in bundled
    assert not [n for n in bundled if n.startswith(("physics", "sensors")) and n.endswith(".so")]
    assert [n for n in bundled if n.startswith("mill_sensors") and n.endswith(".so")]


@pytest.fixture
def compiler_runs(monkeypatch):
    """The module lists of every compiler run from now on, with an empty cache and only a few
    small modules compiled (a whole core takes a minute; the bookkeeping is the same)."""
    runs = []
    real = compile_core._run_compiler

    def spy(work, names):
        runs.append(list(names))
        return real(work, names)

    monkeypatch.setattr(compile_core, "_CACHE", {})
    monkeypatch.setattr(compile_core, "_run_compiler", spy)
    monkeypatch.setattr(compile_core, "COMPILED_ONLY", {
        "fmu_common": ("floats.py",), "fmu_plant": ("mill_sensors.py",),
        "fmu_controller": ("pid.py",)})
    return runs


@needs_compiler
def test_a_build_compiles_each_module_once_for_every_fmu_and_both_fmi_versions(compiler_runs,
                                                                               tmp_path):
    with compile_core.Core() as core:
        paths = build.build_all(tmp_path, fmi="both", core=core)
    assert compiler_runs == [["fmu_common.floats", "fmu_plant.mill_sensors",
                              "fmu_controller.pid"]]  # one run, each module once
    assert len(paths) == 2 * len(build.FMUS)
    bundled = {}  # module -> the bytes of its extension in each FMU
    for path in paths:
        record = manifest(path)
        assert record["fallback"] == {}
        with zipfile.ZipFile(path) as archive:
            for module, extension in record["compiled"].items():
                member = f"resources/{module.split('.')[0]}/{extension}"
                bundled.setdefault(module, set()).add(archive.read(member))
    assert sorted(bundled) == sorted(compiler_runs[0])
    assert all(len(copies) == 1 for copies in bundled.values())  # the same extension in all
    with compile_core.Core() as again:  # a second build in this process: nothing to compile
        build.build_all(tmp_path / "again", names=[build.PLANT], core=again)
    assert len(compiler_runs) == 1


@needs_compiler
def test_a_module_that_fails_costs_only_that_module(compiler_runs, monkeypatch, tmp_path):
    package = tmp_path / "fmu_common"
    shutil.copytree(ROOT / "fmu_common", package, ignore=shutil.ignore_patterns("__pycache__"))
    # compiles, but refuses to load once compiled
    (package / "probe_load.py").write_text(
        "import cython\n\nif cython.compiled:\n    raise ImportError('not when compiled')\n")
    # Cython translates it; the C compiler finds no such header
    (package / "probe_c.py").write_text("def f(x):\n    return x\n")
    (package / "probe_c.pxd").write_text('cdef extern from "no_such_header_here.h":\n    pass\n')
    monkeypatch.setitem(compile_core.COMPILED_ONLY, "fmu_common",
                        ("floats.py", "probe_load.py", "probe_c.py"))
    with compile_core.Core() as core:
        core.project_files("Probe", [package], [])
        warnings = dict(w.split(" stays pure Python: ", 1) for w in core.warnings("Probe"))
        summary = core.summary("Probe")
    assert compiler_runs == [["fmu_common.floats", "fmu_common.probe_c",
                              "fmu_common.probe_load"]]
    assert sorted(warnings) == ["fmu_common.probe_c", "fmu_common.probe_load"]
    assert warnings["fmu_common.probe_load"] == ("compiled module did not import: "
                                                 "ImportError: not when compiled")
    assert warnings["fmu_common.probe_c"].startswith("compilation failed: ")
    assert "no_such_header_here.h" in warnings["fmu_common.probe_c"]
    assert warnings["fmu_common.probe_c"].endswith("(is fmu_common/probe_c.pxd up to date "
                                                   "with probe_c.py?)")
    assert summary == ("partly compiled core (1 modules compiled; pure Python: "
                       "fmu_common.probe_c, fmu_common.probe_load)")


def test_no_compiler_is_detected_and_the_build_says_so(monkeypatch, capsys, tmp_path):
    monkeypatch.setenv("CC", "no-such-cc")
    assert compile_core.compiler_problem() == "no C compiler ('no-such-cc' not found)"
    assert cli.main(["build", "--out", str(tmp_path)]) in (0, None)
    err = capsys.readouterr().err
    assert "no compiled core (no C compiler ('no-such-cc' not found)): building pure-Python" in err
    for name in build.FMUS:
        assert f"{name}.fmu: pure-Python core (no C compiler" in err
        assert manifest(tmp_path / f"{name}.fmu")["compiled"] == {}


def test_pure_python_flag_is_reported_per_fmu(capsys, tmp_path):
    assert cli.main(["build", "--out", str(tmp_path), "--pure-python"]) in (0, None)
    err = capsys.readouterr().err
    assert "no compiled core" not in err and "warning" not in err
    assert all(f"{name}.fmu: pure-Python core (--pure-python)" in err for name in build.FMUS)
