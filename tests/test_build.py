"""The builder (orchestrator.build) and what it bundles."""
import zipfile
from pathlib import Path

import pytest

from conftest import require_fmu
from orchestrator import build


def test_script_module_names_are_unique():
    # all FMUs in one process share one interpreter: two scripts with one name cannot both load
    stems = [Path(script).stem for script, _ in build.FMUS.values()]
    assert len(set(stems)) == len(stems)
    packages = {p for _, pkgs in build.FMUS.values() for p in pkgs}
    assert not set(stems) & packages


def test_unknown_fmu_is_a_clear_error(tmp_path):
    with pytest.raises(KeyError, match="unknown FMU 'Nope'"):
        build.build_fmu("Nope", tmp_path)


@pytest.mark.parametrize("name", list(build.FMUS))
def test_bundled_packages_are_identical_to_the_sources(fmu_dir, name):
    path = require_fmu(fmu_dir, name)
    script, packages = build.FMUS[name]
    with zipfile.ZipFile(path) as archive:
        names = set(archive.namelist())
        assert archive.read("resources/slavemodule.txt").decode() == Path(script).stem
        assert archive.read(f"resources/{Path(script).name}") == (build.ROOT / script).read_bytes()
        for package in packages:
            for source in (build.ROOT / package).glob("*.py"):
                if source.name == Path(script).name:
                    continue
                member = f"resources/{package}/{source.name}"
                assert member in names and archive.read(member) == source.read_bytes()
        assert not [n for n in names if "__pycache__" in n]
        assert f"binaries/linux64/{name}.so" in names


def test_an_fmu_older_than_its_sources_is_stale(fmu_dir, tmp_path):
    import os
    import shutil

    plant = tmp_path / "AgcPlant.fmu"
    assert build.is_stale("AgcPlant", tmp_path)                 # missing
    shutil.copy(require_fmu(fmu_dir, "AgcPlant"), plant)
    newest = max(s.stat().st_mtime for s in build.sources("AgcPlant"))
    os.utime(plant, (newest + 10, newest + 10))
    assert not build.is_stale("AgcPlant", tmp_path)
    os.utime(plant, (newest - 10, newest - 10))
    assert build.is_stale("AgcPlant", tmp_path)
    assert build.ROOT / "fmu_plant" / "physics.py" in build.sources("AgcPlant")
