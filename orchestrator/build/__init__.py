"""The build: the FMU registry, the FMI 2.0 and 3.0 builders and the compiled model core.

``build_all`` builds every FMU of :data:`~orchestrator.build.registry.FMUS` (``agc-cosim build``);
:func:`ensure_fmus` gives the commands their FMU folder, building what is missing or stale in
the default ``dist/``. Below it only the master's error type (:mod:`orchestrator.master.fmi`).
"""
from __future__ import annotations

import contextlib
import sys
import time
from pathlib import Path

from orchestrator.build.fmi2 import build_fmu
from orchestrator.build.registry import (CONTROLLERS, FMI_VERSIONS, FMUS, PLANT, ROOT, is_stale,
                                         sources)
from orchestrator.master.fmi import CosimError

__all__ = ["CONTROLLERS", "DEFAULT_FMUS", "FMI_VERSIONS", "FMUS", "PLANT", "ROOT", "build_all",
           "build_fmu", "ensure_fmus", "is_stale", "sources"]

#: the FMU folder of the commands when none is given
DEFAULT_FMUS = Path("dist")


def build_all(out: Path | str = "dist", names=None, fmi: str = "2", core=None) -> list[Path]:
    """Build every FMU of :data:`FMUS` (or those in ``names``) into ``out`` as FMI ``fmi`` (a
    key of :data:`FMI_VERSIONS`), with one ``core`` (:class:`~.compile_core.Core`; by default
    compiled if it can be): both FMI versions bundle the same model core."""
    from orchestrator.build.compile_core import Core
    from orchestrator.build.fmi3 import build_fmu3

    if fmi not in FMI_VERSIONS:
        raise ValueError(f"FMI version {fmi!r} is not one of {', '.join(FMI_VERSIONS)}")
    builders = {"2": build_fmu, "3": build_fmu3}
    names = list(names or FMUS)
    with contextlib.ExitStack() as stack:
        core = core or stack.enter_context(Core())
        # every module of every FMU compiled once, in one batch, before any FMU is written
        core.stage(dict.fromkeys(ROOT / p for n in names for p in FMUS[n][1]),
                   [ROOT / s for s, _ in FMUS.values()])
        return [builders[version](name, out, core) for version in FMI_VERSIONS[fmi]
                for name in names]


def ensure_fmus(fmu_dir, names) -> Path:
    """The FMU folder holding the FMUs ``names`` (model identifiers); in the default ``dist/``
    an FMU missing or older than its sources is (re)built, said on stderr; a folder given with
    ``--fmus`` is only checked (stale FMUs there are said, not rebuilt).

    FMUs loaded in one process share one interpreter and with it the bundled packages, so they
    must come from the same sources: a changed source makes every FMU bundling it stale, and
    all of them are rebuilt together.
    """
    needed = list(dict.fromkeys(names))
    if fmu_dir is not None:
        folder = Path(fmu_dir)
        if not folder.is_dir():
            raise CosimError(f"--fmus {folder}: no such folder")
        missing = [f"{n}.fmu" for n in needed if not (folder / f"{n}.fmu").is_file()]
        if missing:
            raise CosimError(f"--fmus {folder}: {', '.join(missing)} not found (build them "
                             f"with: agc-cosim build --out {folder})")
        stale = [f"{n}.fmu" for n in needed if is_stale(n, folder)]
        if stale:  # the user's own folder: said, not rebuilt
            print(f"agc-cosim: warning: {', '.join(stale)} in {folder} older than the sources "
                  f"(rebuild with: agc-cosim build --out {folder})", file=sys.stderr)
        return folder
    folder = DEFAULT_FMUS
    missing = [n for n in needed if is_stale(n, folder)]
    if missing:
        print(f"agc-cosim: {folder}/ lacks {', '.join(missing)} or has them older than the "
              "sources; building them there ...", file=sys.stderr)
        start = time.perf_counter()
        try:
            build_all(folder, names=missing)
        except Exception as error:  # noqa: BLE001 - pythonfmu raises plain exceptions
            raise CosimError(f"building the FMUs into {folder} failed: {error}") from error
        print(f"agc-cosim: built in {time.perf_counter() - start:.1f} s", file=sys.stderr)
    return folder
