"""The Python-side workarounds for the pythonfmu 0.7.0 binary (fmu_common.pythonfmu_workarounds).

Their effect on whole processes (second instance, clean exit, valgrind) is tested in
test_instances.py and test_c_host.py; here each piece is held to what it claims.
"""
import sys
from pathlib import Path

import pythonfmu
import pytest

from conftest import require_fmu
from fmu_common import pythonfmu_workarounds as w
from fmu_harness import Harness

BINARY = Path(pythonfmu.__file__).parent / "resources" / "binaries" / "linux64" / "libpythonfmu-export.so"


def test_the_interpreter_state_symbol_is_in_the_shipped_binary(tmp_path):
    value, size = w._symbol(str(BINARY), w.PYSTATE_SYMBOL)
    assert value and size == 16          # a std::shared_ptr: object pointer + control block
    assert w._symbol(str(BINARY), b"no_such_symbol_anywhere") == (None, 0)
    text = tmp_path / "not-elf.so"
    text.write_bytes(b"#!/bin/sh\n")
    assert w._symbol(str(text), w.PYSTATE_SYMBOL) == (None, 0)


CLASS_STATEMENT = "class Probe:\n    frame = __import__('sys')._getframe()\n"


def test_restore_script_globals_only_for_the_binarys_re_execution():
    plain = {}
    exec(CLASS_STATEMENT, plain)          # an import: module code, locals are the globals
    before = sys.getrefcount(plain)
    assert not w.restore_script_globals(plain["Probe"].frame.f_back)
    assert sys.getrefcount(plain) == before

    script_globals, fresh_locals = {}, {}
    exec(CLASS_STATEMENT, script_globals, fresh_locals)   # what findClass() does
    frame = fresh_locals["Probe"].frame.f_back
    before = sys.getrefcount(script_globals)
    assert w.restore_script_globals(frame)
    assert sys.getrefcount(script_globals) == before + 1  # the reference findClass() drops


def test_pin_does_nothing_where_there_is_no_library():
    assert w.pin_interpreter_state(None) == ""
    assert w.pin_interpreter_state("/nonexistent/resources") == ""   # e.g. at build time


def test_a_loaded_fmu_library_is_pinned_once(fmu_dir):
    from orchestrator.master.isolation import modules_of

    harness = Harness(require_fmu(fmu_dir, "AgcPlant"), "pinned")
    w = modules_of(harness.unzipdir)["fmu_common.pythonfmu_workarounds"]  # the FMU's own copy
    try:
        binaries = str(Path(harness.unzipdir).resolve() / "binaries")
        pinned = [path for path, _ in w._PINNED if path.startswith(binaries)]
        assert len(pinned) == 1 and pinned[0].endswith("AgcPlant.so")
        library, inode, _ = w._mapped_library(binaries + "/")
        assert (library, inode) in w._PINNED
        assert w.pin_interpreter_state(str(Path(harness.unzipdir) / "resources")) == ""
    finally:
        harness.close()


def test_a_pinned_library_is_recognised_without_reading_the_memory_map(fmu_dir, monkeypatch):
    from orchestrator.master.isolation import modules_of

    harness = Harness(require_fmu(fmu_dir, "AgcPlant"), "pinned-again")
    w = modules_of(harness.unzipdir)["fmu_common.pythonfmu_workarounds"]  # the FMU's own copy
    resources = str(Path(harness.unzipdir) / "resources")
    try:
        binaries = str(Path(harness.unzipdir).resolve() / "binaries") + "/"
        library, identity = w._PINNED_FROM[binaries]
        assert [path for path, _ in w._PINNED if path == library] == [library]

        def no_scan(prefix):
            raise AssertionError("read /proc/self/maps for a library pinned before")

        monkeypatch.setattr(w, "_mapped_library", no_scan)
        assert w.pin_interpreter_state(resources) == ""   # every later instance, every reset
        # a replaced file (another identity) is looked up again
        w._PINNED_FROM[binaries] = (library, (identity[0], identity[1] + 1))
        with pytest.raises(AssertionError, match="pinned before"):
            w.pin_interpreter_state(resources)
    finally:
        w._PINNED_FROM[binaries] = (library, identity)
        harness.close()
