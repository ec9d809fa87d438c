"""The compiled model core: each FMU's model modules compiled by Cython from their own ``.py``.

Cython compiles a plain ``.py`` file in its pure-Python mode, so the source stays the one source
and the fallback: :class:`Core` copies an FMU's bundled packages into a temporary folder (never
the source tree), compiles each module of :data:`COMPILED_PACKAGES` to an extension module and puts
it next to its ``.py``. Python's import system prefers an extension module whose file name
carries its own ABI tag (``physics.cpython-311-x86_64-linux-gnu.so``) and ignores one of another
Python version or platform, where the ``.py`` beside it is imported instead: the FMU needs
nothing at run time that it did not need before.

Speed comes from types, and the ``.py`` files carry none: a module may have a ``.pxd`` beside
it (Cython's "augmenting .pxd") that declares the C types of its hot functions' arguments and
locals. A ``.pxd`` goes stale when its module changes (a renamed local, a new argument): then
that module fails to compile, or its compiled form fails the import check, and it is bundled as
pure Python with a warning naming it and the first line of the error; the other modules stay
compiled. Which modules are compiled, and why not the others, is recorded in each FMU
(:data:`MANIFEST`) and logged by the FMU at its first call (:mod:`fmu_common.model_core`).

Build once, bundle many: a build compiles each module once, whichever FMUs and FMI versions
bundle it, and all of them in one child process: Cython translates one module after the other
(its start-up, about a second of CPU, paid once rather than per module), then setuptools'
``build_ext --parallel`` runs the C compiler on every core, the largest module first, each
extension optional so that a failure costs only its module.

Bit-exact arithmetic: C doubles on x86-64 are IEEE binary64 like Python floats; ``-ffp-contract
=off`` forbids fused multiply-add, which rounds once where Python rounds twice, and nothing here
enables ``-ffast-math``. ``math.exp``, ``**`` and the rest call the same libm as CPython.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

#: The packages whose modules are the model core (plant physics, sensors, stand, controller
#: laws, prefilter); all their modules are compiled but ``__init__``, the FMU scripts and the
#: slave classes (:data:`SLAVE_MODULES`).
#: Of ``fmu_common`` (the FMI layer) only the modules of :data:`COMPILED_ONLY` are: the
#: version-neutral slave core, whose ``doStep``, ``fmi2GetReal`` and ``fmi2SetReal`` run at
#: every step, the float helpers the physics calls, and the material delay line the stand and
#: the gauge controller push to and read at every step. Not the adapters: the FMI 2 one's
#: pythonfmu workaround reads the caller's frame in ``__init_subclass__``, and a compiled
#: function has no frame.
COMPILED_PACKAGES = ("fmu_plant", "fmu_controller", "fmu_common")
#: packages of which only these modules are compiled
COMPILED_ONLY = {"fmu_common": ("calls.py", "core.py", "delay.py", "floats.py")}
#: Modules of those packages that hold slave classes stay source: the FMI 3.0 build derives each
#: FMU's version-neutral model from its FMI 2.0 class (fmu_common.core.model_of) by rebinding
#: the zero-argument ``super()`` of its methods, and a compiled method has no such cell
#: ("super(type, obj): obj must be an instance or subtype of type"). They are glue, not hot.
SLAVE_MODULES = ("controller_slave.py", "plant_slave.py")
#: Cython directives: Python semantics kept (a division by zero raises, integers are inferred
#: only where safe); ``cpow``: ``**`` of C doubles is C ``pow``, which CPython's float power
#: calls too (without it Cython 3 takes a complex power, which rounds differently; a negative
#: base with a fractional exponent, which the models never raise, gives NaN instead of an
#: error). Speed comes from the types of the ``.pxd`` files.
DIRECTIVES = {"language_level": 3, "binding": True, "embedsignature": True,
              "cdivision": False, "infer_types": None, "cpow": True}
#: No fused multiply-add and no fast-math: the compiled core rounds as CPython does.
CFLAGS = ["-O2", "-g0", "-ffp-contract=off", "-fno-fast-math", "-Wno-unused-function",
          "-Wno-unreachable-code"]
#: The file each FMU carries in ``resources/``: what was compiled, what fell back and why.
MANIFEST = "model_core.json"
#: Seconds the compiler may take for one build's core (a hung compiler falls back instead of
#: hanging)
TIMEOUT = 900


@dataclass
class StagedPackage:
    """A package copied for bundling: ``path`` holds its ``.py`` files and its extensions."""

    name: str
    path: Path
    compiled: dict = field(default_factory=dict)   # module -> extension file name
    fallback: dict = field(default_factory=dict)   # module -> why it is pure Python


def compiler_problem() -> str:
    """Why no compiled core can be built here (no Cython, no Python headers, no C compiler), or
    ``""`` when it can."""
    try:
        import Cython  # noqa: F401 - a build-time dependency only
    except ImportError:
        return "Cython is not installed"
    include = Path(sysconfig.get_paths()["include"]) / "Python.h"
    if not include.is_file():
        return f"no Python headers ({include} missing)"
    compiler = (os.environ.get("CC") or sysconfig.get_config_var("CC") or "cc").split()[0]
    if shutil.which(compiler) is None:
        return f"no C compiler ({compiler!r} not found)"
    return ""


def modules(package_dir: Path, scripts=()) -> list[Path]:
    """The modules of ``package_dir`` to compile: every ``.py`` (of :data:`COMPILED_ONLY`, if it
    names the package) but ``__init__``, ``scripts``
    (an FMU script must stay source: the pythonfmu binary reads and re-executes its text) and
    :data:`SLAVE_MODULES`."""
    skip = {Path(s).name for s in scripts} | {"__init__.py"} | set(SLAVE_MODULES)
    only = COMPILED_ONLY.get(Path(package_dir).name)
    return [f for f in sorted(package_dir.glob("*.py")) if f.name not in skip
            and (only is None or f.name in only)]


class Core:
    """The model core of one build of several FMUs: each package staged, and each of its
    modules compiled, once, whichever FMUs and FMI versions bundle it.

    ``pure_python`` forces the fallback; otherwise the core is compiled when
    :func:`compiler_problem` finds nothing missing. :meth:`stage` compiles the modules of
    all the packages it is given in one batch (one Cython process, the C compiler on every
    core); a package asked for again is taken from the cache, which lasts as long as the
    process (keyed by the content of its ``.py`` and ``.pxd`` files), so that a test session
    or a benchmark compiles each module once too.
    """

    def __init__(self, pure_python: bool = False):
        self.reason = "--pure-python" if pure_python else compiler_problem()
        self.compile = not self.reason
        self._dir = tempfile.TemporaryDirectory(prefix="agc-core-")
        self._packages: dict[str, list[StagedPackage]] = {}

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self) -> None:
        self._dir.cleanup()

    def stage(self, packages, scripts) -> list[StagedPackage]:
        """The ``packages`` (folders) staged for bundling, compiling together the modules of
        those not staged before; ``scripts`` are every FMU script (never compiled)."""
        packages = [Path(p) for p in packages]
        names = [p.name for p in packages]
        if len(set(names)) < len(names):  # they would be one package in an FMU's resources
            raise ValueError(f"two packages of one name in {[str(p) for p in packages]}")
        return _staged(packages, scripts, self.compile, self.reason)

    def project_files(self, name: str, packages, scripts) -> list[Path]:
        """The folders and the :data:`MANIFEST` to bundle into the FMU ``name`` in place of its
        source ``packages``; ``scripts`` are every FMU script (never compiled)."""
        staged = self.stage(packages, scripts)
        self._packages[name] = staged
        folder = Path(self._dir.name) / name
        folder.mkdir(parents=True, exist_ok=True)
        return [p.path for p in staged] + [write_manifest(staged, folder / MANIFEST)]

    def summary(self, name: str) -> str:
        """Which core the FMU ``name`` got, in a few words."""
        return summary(self._packages[name])

    def warnings(self, name: str) -> list[str]:
        """One line for each module of ``name`` that could have been compiled and was not,
        because compiling or loading it failed (not for ``--pure-python`` or a missing compiler)."""
        return [f"{module} stays pure Python: {why}" for p in self._packages[name]
                for module, why in sorted(p.fallback.items()) if why != self.reason]


def write_manifest(staged: list[StagedPackage], path: Path) -> Path:
    """Write the FMU's :data:`MANIFEST` (read by :mod:`fmu_common.model_core` in the FMU)."""
    compiled = {m: f for p in staged for m, f in p.compiled.items()}
    cython = None
    if compiled:
        import Cython
        cython = Cython.__version__
    record = {"python": sys.implementation.cache_tag, "platform": sysconfig.get_platform(),
              "cython": cython, "compiled": compiled,
              "fallback": {m: r for p in staged for m, r in p.fallback.items()}}
    Path(path).write_text(json.dumps(record, indent=1, sort_keys=True), encoding="utf-8")
    return Path(path)


def summary(staged: list[StagedPackage]) -> str:
    """One line for the builder: which core an FMU got."""
    compiled = sorted(m for p in staged for m in p.compiled)
    fallback = {m: r for p in staged for m, r in p.fallback.items()}
    if not fallback:
        return f"compiled core ({len(compiled)} modules)"
    reasons = sorted(set(fallback.values()))
    if not compiled:
        return f"pure-Python core ({reasons[0]})" if len(reasons) == 1 else "pure-Python core"
    return (f"partly compiled core ({len(compiled)} modules compiled; pure Python: "
            f"{', '.join(sorted(fallback))})")


#: (package, compiled?, reason, content digest) -> StagedPackage, for the life of the process
_CACHE: dict = {}
_CACHE_DIR: list = []


def _key(package: Path, compile_core: bool, reason: str) -> tuple:
    """The cache key of ``package``: what it is built from and how."""
    import hashlib

    digest = hashlib.sha256()
    for f in sorted(package.glob("*.py")) + sorted(package.glob("*.pxd")):
        digest.update(f.name.encode() + b"\0" + f.read_bytes() + b"\0")
    compiled = compile_core and package.name in COMPILED_PACKAGES
    return package.resolve(), compiled, reason, digest.hexdigest()


def _staged(packages: list[Path], scripts, compile_core: bool, reason: str) -> list:
    """Each of ``packages`` copied for bundling (its ``.py`` files, and its extensions when
    compiled), from :data:`_CACHE` when its sources have not changed; the modules of the
    others are compiled in one batch."""
    keys = [_key(p, compile_core, reason) for p in packages]
    todo: dict = {}  # key -> (package, its StagedPackage, its modules to compile)
    for package, key in zip(packages, keys):
        if key in _CACHE and _CACHE[key].path.is_dir():
            continue
        if not _CACHE_DIR:
            _CACHE_DIR.append(tempfile.TemporaryDirectory(prefix="agc-core-cache-"))
        _, compiled, _, digest = key
        target = Path(_CACHE_DIR[0].name) / f"{package.name}-{digest[:12]}-{compiled:d}" / \
            package.name
        if target.exists():
            shutil.rmtree(target)
        target.mkdir(parents=True)
        for f in sorted(package.glob("*.py")):
            shutil.copy2(f, target)
        entry = StagedPackage(package.name, target)
        modules_ = modules(package, scripts) if package.name in COMPILED_PACKAGES else []
        if not compiled:
            entry.fallback = {f"{package.name}.{m.stem}": reason for m in modules_}
        todo[key] = (package, entry, modules_ if compiled else [])
    batch = [(package, entry, m) for package, entry, todo_ in todo.values() for m in todo_]
    if batch:
        _compile_batch(batch)
    for key, (_, entry, _) in todo.items():
        _CACHE[key] = entry
    return [_CACHE[key] for key in keys]


# ---- compiling ----------------------------------------------------------------------------
def _compile_batch(batch: list[tuple[Path, StagedPackage, Path]]) -> None:
    """Compile each module of ``batch`` (``(package, its staged entry, module)``), each on its
    own so that one failure costs only that module, in one child process: Cython translates
    them one after the other (its start-up, about a second, is paid once), then the C compiler
    builds them in parallel, the largest first. Then check that each extension imports, and
    record the results in the entries."""
    work = Path(tempfile.mkdtemp(prefix="work-", dir=_CACHE_DIR[0].name))
    for package in {package for package, _, _ in batch}:
        shutil.copytree(package, work / package.name,
                        ignore=shutil.ignore_patterns("__pycache__", "*.so", "*.c", "*.pyd"))
    names = [f"{package.name}.{module.stem}" for package, _, module in batch]
    errors = _run_compiler(work, names)
    suffix = sysconfig.get_config_var("EXT_SUFFIX")  # every module not in errors has one
    for (package, entry, module), name in zip(batch, names):
        extension = work / package.name / (module.stem + suffix)
        if name in errors:
            pxd = module.with_suffix(".pxd")
            hint = f" (is {package.name}/{pxd.name} up to date with {module.name}?)" \
                if pxd.is_file() else ""
            entry.fallback[name] = f"compilation failed: {errors[name]}{hint}"
            continue
        shutil.copy2(extension, entry.path / extension.name)
        entry.compiled[name] = extension.name
    shutil.rmtree(work, ignore_errors=True)
    for entry in {id(entry): entry for _, entry, _ in batch if entry.compiled}.values():
        _keep_what_imports(entry)


def _keep_what_imports(entry: StagedPackage) -> None:
    """Drop from ``entry`` each compiled module that does not import (its ``.py`` is
    bundled instead, the error recorded). A module that failed only because it imports one
    that failed (``mill_sensors`` imports ``sensors``, whose record derives from a C type of a
    ``physics`` that did not compile) is checked again on its own once those are Python, and
    kept when it imports then."""
    failed = _import_check(entry, list(entry.compiled))  # each package beside the sources
    if not failed:
        return
    aside = Path(tempfile.mkdtemp(prefix="aside-", dir=_CACHE_DIR[0].name))
    for name in failed:
        shutil.move(entry.path / entry.compiled[name], aside / entry.compiled[name])
    for name, error in failed.items():
        extension = entry.compiled[name]
        shutil.move(aside / extension, entry.path / extension)
        error = _import_check(entry, [name]).get(name)
        if error is None:
            continue
        (entry.path / entry.compiled.pop(name)).unlink()
        entry.fallback[name] = f"compiled module did not import: {error}"
    shutil.rmtree(aside, ignore_errors=True)


def _run_compiler(work: Path, names: list[str]) -> dict:
    """``{module: first error line}`` of the modules ``names`` (``package.module``, their
    ``.py`` under ``work``) that did not compile; the others' extensions are then in place.
    In a child process (distutils keeps global state; a crash costs only this build's core)."""
    code = ("import sys; from orchestrator.build.compile_core import _build_extensions; "
            "_build_extensions(*sys.argv[1:])")
    report = work / "errors.json"
    jobs = max(1, min(len(names), os.cpu_count() or 1))
    try:
        run = subprocess.run([sys.executable, "-c", code, str(work), str(report), str(jobs),
                              *names], capture_output=True, text=True, timeout=TIMEOUT,
                             cwd=str(Path(__file__).resolve().parents[2]))
    except subprocess.TimeoutExpired:
        return {name: f"timed out after {TIMEOUT} s" for name in names}
    output = (run.stdout + run.stderr).splitlines()
    try:
        errors = json.loads(report.read_text(encoding="utf-8"))  # Cython's
    except (OSError, ValueError):  # the child died before its report
        errors = {}
    suffix = sysconfig.get_config_var("EXT_SUFFIX")
    for name in names:  # no extension: the C compiler's error, on the lines of its C file
        package, module = name.split(".")
        if name in errors or (work / package / (module + suffix)).is_file():
            continue
        said = [line for line in output if f"{package}/{module}.c:" in line
                or f'extension "{name}" failed' in line]
        errors[name] = _first_error("\n".join(said or output))
    return errors


def _build_extensions(work: str, report: str, jobs: str, *names: str) -> None:
    """In the child process: translate each module ``package.module`` of ``names`` (its
    ``.py`` under ``work``, with its ``.pxd`` if any) with Cython, then build the extensions
    of those that translated in place, ``jobs`` at a time, each optional (a failure is said
    and skipped). Writes ``{module: Cython's first error line}`` to ``report``."""
    import contextlib
    import io

    from Cython.Build import cythonize
    from setuptools import Extension, setup

    os.chdir(work)
    errors, translated = {}, []
    for name in names:
        package, module = name.split(".")
        extension = Extension(name, [f"{package}/{module}.py"], extra_compile_args=CFLAGS)
        said = io.StringIO()
        try:
            with contextlib.redirect_stderr(said), contextlib.redirect_stdout(said):
                translated += cythonize([extension], compiler_directives=DIRECTIVES,
                                        quiet=True, force=True)
        except Exception as error:  # noqa: BLE001 - Cython's CompileError, or its crash
            errors[name] = _first_error(said.getvalue() or f"{type(error).__name__}: {error}")
    Path(report).write_text(json.dumps(errors), encoding="utf-8")
    translated.sort(key=lambda e: -Path(e.sources[0]).stat().st_size)  # the longest first
    for extension in translated:  # (cythonize's copies do not keep it)
        extension.optional = True
    if translated:
        setup(name="agc-cosim-core", script_args=["-q", "build_ext", "--inplace", "--parallel",
                                                  jobs, "--build-temp", "temp"],
              ext_modules=translated)


def _first_error(output: str) -> str:
    """The line of a compiler's output that says what went wrong: Cython's ``file:line:col:
    message``, else the C compiler's first ``error:``, else the last line."""
    import re

    lines = [line.strip() for line in output.splitlines() if line.strip()]
    for pattern in (r"\.(py|pxd|pyx):\d+:\d+: ", r"\berror\b"):
        found = [line for line in lines if re.search(pattern, line)]
        if found:
            return found[0][:300]
    return (lines[-1] if lines else "no output")[:300]


def _import_check(entry: StagedPackage, names: list) -> dict:
    """``{module: error}`` for each of the compiled modules ``names`` of ``entry`` that does
    not import from the bundle in a fresh interpreter (or imports its ``.py`` instead), else
    ``{}``."""
    root = str(entry.path.parent)
    project = str(Path(__file__).resolve().parents[2])
    code = ("import importlib, json, sys\n"
            "sys.path[:0] = [sys.argv[1], sys.argv[2]]\n"
            "bad = {}\n"
            "for name in sys.argv[3:]:\n"
            "    try:\n"
            "        m = importlib.import_module(name)\n"
            "        if m.__file__.endswith('.py'): bad[name] = 'imported its .py instead'\n"
            "    except Exception as e:\n"
            "        bad[name] = f'{type(e).__name__}: {e}'.splitlines()[0]\n"
            "print(json.dumps(bad))\n")
    with tempfile.TemporaryDirectory() as cwd:  # not the project folder: its packages first
        run = subprocess.run([sys.executable, "-c", code, root, project, *names],
                             capture_output=True, text=True, timeout=TIMEOUT, cwd=cwd)
    try:
        return json.loads(run.stdout.strip().splitlines()[-1])
    except (ValueError, IndexError):
        return {name: _first_error(run.stderr) for name in names}
