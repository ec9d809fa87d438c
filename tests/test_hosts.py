"""orchestrator.archives.hosts: the environment a non-Python host needs, and clear errors without it.
(The ecos runs themselves are in tests/test_interop_ecos.py.)"""
import signal
import sys
from pathlib import Path

import pytest

from orchestrator.archives import hosts
from orchestrator.master.fmi import CosimError


def test_host_environment_preloads_libpython_and_puts_this_python_first():
    env = hosts.host_environment({"PATH": "/usr/bin:/bin", "LD_PRELOAD": "/lib/other.so"})
    preload = env["LD_PRELOAD"].split()
    assert preload[0] == str(hosts.libpython()) and "/lib/other.so" in preload
    assert Path(hosts.libpython()).is_file()
    assert env["PATH"].split(":")[0] == str(Path(sys.executable).parent)
    hosts.check_host_environment(env)
    assert hosts.host_environment(env) == env      # idempotent


def test_missing_preload_or_python_is_refused():
    env = hosts.host_environment({"PATH": "/usr/bin:/bin"})
    with pytest.raises(CosimError, match="LD_PRELOAD names no libpython"):
        hosts.check_host_environment(dict(env, LD_PRELOAD=""))
    with pytest.raises(CosimError, match="no python3 on PATH"):
        hosts.check_host_environment(dict(env, PATH="/nonexistent"))


def test_exit_codes_are_explained():
    for code in (-signal.SIGSEGV, 139):
        assert "SIGSEGV, exit 139" in str(hosts.explain_exit(code, "ecos"))
    assert "exit code 1: bad file" in str(hosts.explain_exit(1, "ecos", "x\nbad file\n"))
