"""The architecture as a check: the contracts of ``pyproject.toml`` (import-linter) hold, and
they fail when an upward import or a circle is added (on a copy of the packages)."""
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import ROOT

PACKAGES = ("orchestrator", "fmu_common", "fmu_plant", "fmu_controller")
LINT = Path(sys.executable).parent / "lint-imports"


def lint(folder: Path) -> subprocess.CompletedProcess:
    """``lint-imports`` on the packages in ``folder`` with its ``pyproject.toml``."""
    if not LINT.is_file():
        pytest.skip("import-linter is not installed (pip install -e '.[test]')")
    return subprocess.run([str(LINT), "--config", str(folder / "pyproject.toml"), "--no-cache"],
                          cwd=folder, env={"PYTHONPATH": str(folder), "PATH": "/usr/bin:/bin"},
                          capture_output=True, text=True, timeout=120)


@pytest.fixture
def copy(tmp_path):
    """The four packages and the contracts, copied (sources only)."""
    for package in PACKAGES:
        shutil.copytree(ROOT / package, tmp_path / package,
                        ignore=shutil.ignore_patterns("__pycache__", "*.so", "*.c"))
    shutil.copy(ROOT / "pyproject.toml", tmp_path)
    return tmp_path


def add_line(path: Path, line: str) -> None:
    path.write_text(path.read_text() + f"\n{line}\n")


def test_the_contracts_hold():
    done = lint(ROOT)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "3 kept, 0 broken" in done.stdout


def test_an_upward_import_breaks_the_layers(copy):
    add_line(copy / "orchestrator/master/results.py", "from orchestrator.cli import main  # up")
    done = lint(copy)
    assert done.returncode != 0
    assert "orchestrator.master is not allowed to import orchestrator.cli" in done.stdout


def test_a_circle_between_two_modules_breaks_the_acyclic_contract(copy):
    # registry <- fmi2 already; registry -> fmi2 closes a circle inside orchestrator.build
    add_line(copy / "orchestrator/build/registry.py", "from orchestrator.build import fmi2  # circle")
    done = lint(copy)
    assert done.returncode != 0
    assert "no import circles inside a package BROKEN" in done.stdout


def test_the_fmu_packages_may_not_import_the_orchestrator(copy):
    add_line(copy / "fmu_plant/stand.py", "import orchestrator.master  # an FMU bundles no master")
    done = lint(copy)
    assert done.returncode != 0
    assert "the FMUs' packages never import the orchestrator BROKEN" in done.stdout
