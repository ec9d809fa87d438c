"""Shared fixtures: the project's FMUs, built once per test session into a temporary folder."""
from __future__ import annotations

import os
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings

from orchestrator import build

ROOT = Path(__file__).resolve().parent.parent

# Property-based tests (hypothesis): deterministic and bounded in CI; a longer, random hunt with
# AGC_HYPOTHESIS_PROFILE=sweep (AGC_HYPOTHESIS_EXAMPLES sets its number of examples per test).
_SLOW_IS_FINE = [HealthCheck.too_slow, HealthCheck.data_too_large]
settings.register_profile("ci", max_examples=100, derandomize=True, deadline=None,
                          database=None, print_blob=True, suppress_health_check=_SLOW_IS_FINE)
settings.register_profile("sweep", max_examples=int(os.environ.get("AGC_HYPOTHESIS_EXAMPLES", 2000)),
                          deadline=None, database=None, print_blob=True,
                          suppress_health_check=_SLOW_IS_FINE)
settings.load_profile(os.environ.get("AGC_HYPOTHESIS_PROFILE", "ci"))
#: model identifier -> build error text, for FMUs whose script exists but did not build
BUILD_ERRORS: dict[str, str] = {}


def _build_every_fmu(out: Path, core, errors: dict) -> Path:
    for name, (script, _) in build.FMUS.items():
        if not (ROOT / script).is_file():
            continue
        try:
            build.build_fmu(name, out, core)
        except Exception as error:  # noqa: BLE001 - reported by require_fmu
            errors[name] = f"{type(error).__name__}: {error}"
    return out


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory) -> Path:
    """A folder with every FMU whose script exists (AgcPlant.fmu and the controllers), with the
    compiled model core where a C compiler is found (``agc-cosim build``'s default), so that
    every FMU test runs on the core users get; :func:`pure_fmu_dir` has the pure-Python ones.

    Controllers are written in parallel: one whose script is missing is left out, one that fails
    to build is left out with its error kept, so the other FMUs' tests still run. A test that
    needs a given FMU gets its path from :func:`require_fmu`.
    """
    from orchestrator.build.compile_core import Core

    with Core() as core:
        return _build_every_fmu(tmp_path_factory.mktemp("fmus"), core, BUILD_ERRORS)


@pytest.fixture(scope="session")
def pure_fmu_dir(tmp_path_factory) -> Path:
    """The FMUs of :func:`fmu_dir` built with ``--pure-python`` (the fallback core)."""
    from orchestrator.build.compile_core import Core

    errors: dict = {}
    with Core(pure_python=True) as core:
        out = _build_every_fmu(tmp_path_factory.mktemp("pure_fmus"), core, errors)
    assert not errors, errors
    return out


def require_fmu(fmu_dir: Path, name: str) -> Path:
    """The path of ``name``.fmu in ``fmu_dir``: skips when its script does not exist yet, fails
    when it exists but did not build."""
    path = Path(fmu_dir) / f"{name}.fmu"
    if name in BUILD_ERRORS:
        pytest.fail(f"{name}.fmu did not build: {BUILD_ERRORS[name]}")
    if not path.is_file():
        pytest.skip(f"{name}.fmu not built (its script does not exist yet)")
    return path


#: model identifier -> build error text of its FMI 3.0 build
BUILD3_ERRORS: dict[str, str] = {}


@pytest.fixture(scope="session")
def fmu3_dir(tmp_path_factory) -> Path:
    """A folder with every FMU of the registry whose script exists, built as FMI 3.0
    (``orchestrator.build.fmi3``); build errors are kept for :func:`require_fmu3`."""
    from orchestrator.build import fmi3 as build_fmi3

    out = tmp_path_factory.mktemp("fmus")
    for name, (script, _) in build.FMUS.items():
        if not (ROOT / script).is_file():
            continue
        try:
            build_fmi3.build_fmu3(name, out)
        except Exception as error:  # noqa: BLE001 - reported by require_fmu3
            BUILD3_ERRORS[name] = f"{type(error).__name__}: {error}"
    return build_fmi3.output_folder(out)


def require_fmu3(fmu3_dir: Path, name: str) -> Path:
    """The path of the FMI 3.0 ``name``.fmu: skips when its script does not exist yet, fails
    when it exists but did not build as FMI 3.0."""
    path = Path(fmu3_dir) / f"{name}.fmu"
    if name in BUILD3_ERRORS:
        pytest.fail(f"{name}.fmu did not build as FMI 3.0: {BUILD3_ERRORS[name]}")
    if not path.is_file():
        pytest.skip(f"{name}.fmu not built (its script does not exist yet)")
    return path


@pytest.fixture(scope="session")
def p_controller_fmu(tmp_path_factory) -> Path:
    """TestPController.fmu: a proportional controller on plain pythonfmu (tests/fixtures), the
    stand-in for "any FMI 2.0 Co-Simulation FMU" in the orchestrator's tests."""
    import contextlib
    import io

    from pythonfmu import FmuBuilder

    out = tmp_path_factory.mktemp("fixture_fmus")
    with contextlib.redirect_stdout(io.StringIO()):
        path = FmuBuilder.build_FMU(ROOT / "tests" / "fixtures" / "p_controller_fmu.py", dest=out)
    return Path(path)


@pytest.fixture(scope="module")
def client():
    """A campaign's own local Dask cluster of two workers, as ``agc-cosim sweep`` starts it
    (one per test module; a module that needs another cluster overrides this fixture)."""
    pytest.importorskip("distributed")
    from orchestrator.studies import sweep

    client, cluster = sweep.start_client(None, 2)
    yield client
    client.close()
    cluster.close()


@pytest.fixture(scope="module")
def fmus(fmu_dir):
    """The FMUs of the position loop's campaigns: the plant and the adaptive controller (a
    module that runs other FMUs overrides this fixture)."""
    require_fmu(fmu_dir, "AgcPlant")
    require_fmu(fmu_dir, "AdaptiveBacksteppingController")
    return fmu_dir


@pytest.fixture
def opened():
    """``open_(path, start_values=None, name=...)``: a started :class:`fmu_harness.Harness`,
    closed at the end of the test."""
    from fmu_harness import Harness

    harnesses = []

    def open_(path, start_values=None, name="instance"):
        h = Harness(path, name)
        harnesses.append(h)
        return h.start(start_values)

    yield open_
    for h in harnesses:
        h.close()
