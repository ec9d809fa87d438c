"""fmu_common.model_core: which core an FMU says it runs, from the modules really loaded."""
from __future__ import annotations

import json
import sys
import types

import pytest

from fmu_common import model_core

TAG = sys.implementation.cache_tag


@pytest.fixture
def resources(tmp_path, monkeypatch):
    """``write(compiled, fallback, loaded)``: a manifest, and fake modules loaded from
    ``{name: file}``; the resources folder."""
    def write(compiled, fallback, loaded, python=TAG):
        record = {"python": python, "platform": "linux-x86_64", "cython": "3.0",
                  "compiled": compiled, "fallback": fallback}
        (tmp_path / model_core.MANIFEST).write_text(json.dumps(record))
        for name, path in loaded.items():
            module = types.ModuleType(name)
            module.__file__ = path
            monkeypatch.setitem(sys.modules, name, module)
        return str(tmp_path)
    return write


def test_a_compiled_core_is_named_with_its_modules(resources):
    so = f"physics.{TAG}-x86_64-linux-gnu.so"
    folder = resources({"pkg_a.physics": so}, {}, {"pkg_a.physics": f"/r/pkg_a/{so}"})
    if not so.endswith(tuple(model_core.importlib.machinery.EXTENSION_SUFFIXES)):
        pytest.skip("not a Linux extension suffix here")
    assert model_core.describe(folder) == f"model core: compiled (Cython 3.0, {TAG}): pkg_a.physics"


def test_a_pure_core_says_why_per_reason(resources):
    folder = resources({}, {"pkg_a.law": "--pure-python", "pkg_a.other": "compilation failed: x"},
                       {"pkg_a.law": "/r/pkg_a/law.py", "pkg_a.other": "/r/pkg_a/other.py"})
    assert model_core.describe(folder) == ("model core: pure Python (--pure-python): pkg_a.law; "
                                           "pure Python (compilation failed: x): pkg_a.other")


def test_a_compiled_module_running_as_python_names_the_build_s_python(resources):
    folder = resources({"pkg_a.law": "law.cpython-399-x86_64-linux-gnu.so"}, {},
                       {"pkg_a.law": "/r/pkg_a/law.py"}, python="cpython-399")
    assert model_core.describe(folder) == (
        f"model core: pure Python (built for cpython-399 on linux-x86_64, this is {TAG}): "
        "pkg_a.law")


def test_modules_not_loaded_are_left_out_and_no_manifest_means_python(resources, tmp_path):
    folder = resources({}, {"pkg_a.unused": "--pure-python", "pkg_a.law": "--pure-python"},
                       {"pkg_a.law": "/r/pkg_a/law.py"})
    assert model_core.describe(folder) == "model core: pure Python (--pure-python): pkg_a.law"
    assert model_core.describe(str(tmp_path / "none")).startswith(
        "model core: pure Python (this FMU was built without a compiled core)")
    assert model_core.describe(None) == model_core.describe(str(tmp_path / "none"))
