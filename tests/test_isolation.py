"""orchestrator.master.isolation: each FMU the master loads runs its own bundled modules.

This test process has imported the source tree's model packages (pure Python); a compiled FMU
loaded here must still run the compiled modules in its own ``resources/``, and two builds of one
FMU in one process must each run their own.
"""
from __future__ import annotations

import sys

import pytest

from conftest import require_fmu
from orchestrator import build
from orchestrator.master import isolation
from orchestrator.build.compile_core import compiler_problem
from orchestrator.master.fmi import Fmu

needs_compiler = pytest.mark.skipif(bool(compiler_problem()), reason="no compiled core here")


def physics_of(fmu: Fmu):
    return isolation.modules_of(fmu._unzipdir)["fmu_plant.physics"]


def test_bundled_names_are_the_top_level_packages_and_modules(fmu_dir):
    fmu = Fmu(require_fmu(fmu_dir, build.PLANT), "plant")
    try:
        names = isolation.bundled_names(f"{fmu._unzipdir}/resources")
    finally:
        fmu.close()
    assert {"fmu_common", "fmu_plant", "pythonfmu", "agc_plant_fmu"} <= names
    assert "fmu_controller" not in names


@needs_compiler
def test_an_fmu_runs_its_own_compiled_modules_beside_the_source_tree(fmu_dir, pure_fmu_dir):
    import fmu_plant.physics as source_physics  # this process's copy, pure Python

    compiled = Fmu(require_fmu(fmu_dir, build.PLANT), "compiled")
    pure = Fmu(require_fmu(pure_fmu_dir, build.PLANT), "pure")
    try:
        mine, theirs = physics_of(compiled), physics_of(pure)
        assert mine.__file__.startswith(str(compiled._unzipdir)) and mine.__file__.endswith(".so")
        assert theirs.__file__.startswith(str(pure._unzipdir)) and theirs.__file__.endswith(".py")
        assert sys.modules["fmu_plant.physics"] is source_physics  # the process's is untouched
        for fmu in (compiled, pure):
            fmu.set("v", 1.0)
            fmu.setup(0.0, 1.0)
            fmu.exit_initialization()
        steps = [fmu.fast_calls()[1] for fmu in (compiled, pure)]
        for k in range(20):
            for fmu, do_step in zip((compiled, pure), steps):
                assert do_step(fmu.component, k * 1e-3, 1e-3, 1) == 0
        assert compiled.get("x") == pure.get("x") > 0.0          # bit for bit
        assert any("compiled (Cython" in m for m in compiled.recent_log)
    finally:
        compiled.close()
        pure.close()


def test_a_second_instance_and_a_reset_reuse_the_fmus_modules(fmu_dir):
    first = Fmu(require_fmu(fmu_dir, build.PLANT), "first")
    modules = physics_of(first)
    second = Fmu(require_fmu(fmu_dir, build.PLANT), "second")   # the same unzip folder
    try:
        assert second._unzipdir == first._unzipdir and physics_of(second) is modules
        first.reset()
        assert physics_of(first) is modules
        assert "fmu_plant.physics" not in sys.modules or \
            sys.modules["fmu_plant.physics"] is not modules
    finally:
        first.close()
        second.close()


def test_sys_modules_and_path_are_restored_even_when_instantiation_fails(tmp_path):
    resources = tmp_path / "resources" / "somepackage"
    resources.mkdir(parents=True)
    (resources / "__init__.py").write_text("")
    sys.modules["somepackage"] = marker = type(sys)("somepackage")
    path = list(sys.path)
    try:
        with pytest.raises(RuntimeError):
            with isolation.own_modules(tmp_path):
                assert "somepackage" not in sys.modules and sys.path[0].endswith("resources")
                import somepackage  # noqa: F401 - the FMU's own
                raise RuntimeError("instantiation failed")
        assert sys.modules["somepackage"] is marker and sys.path == path
        assert isolation.modules_of(tmp_path)["somepackage"] is not marker
    finally:
        del sys.modules["somepackage"]


def test_standard_library_and_compiled_host_packages_stay_shared(tmp_path):
    # most extension modules (numpy's) cannot be loaded twice in one process
    import json

    import numpy

    resources = tmp_path / "resources"
    for package in ("numpy", "mine"):
        (resources / package).mkdir(parents=True)
        (resources / package / "__init__.py").write_text("")
    (resources / "json.py").write_text("")
    sys.modules["mine"] = marker = type(sys)("mine")
    try:
        with isolation.own_modules(tmp_path):
            assert sys.modules["numpy"] is numpy and sys.modules["json"] is json
            assert "mine" not in sys.modules
        assert sys.modules["mine"] is marker and sys.modules["numpy"] is numpy
    finally:
        del sys.modules["mine"]
