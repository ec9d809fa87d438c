"""The ``agc-cosim`` console script: build, run, compare, scenarios, export-ssp.

Subcommands live in :data:`COMMANDS`; a module adds its own with the :func:`command` decorator
and by being listed in :data:`PLUGINS` (imported when present), e.g. ``orchestrator.studies.sweep``::

    from orchestrator.cli import command

    @command("sweep", "run a parameter sweep")
    def sweep(args): ...
    @sweep.configure
    def _(parser): parser.add_argument(...)

Every error is a :class:`~orchestrator.fmi.CosimError`, printed as ``agc-cosim: error: ...``
(no traceback) with exit code 2.
"""
from __future__ import annotations

import argparse
import importlib
import logging
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from orchestrator import build as builder
from orchestrator.checks import parse_set
from orchestrator.fmi import CosimError, close_matches
from orchestrator.system import check_grid

#: modules that register further subcommands; skipped when they do not exist
PLUGINS = ("orchestrator.studies.sweep", "orchestrator.studies.report",
           "orchestrator.studies.mill_report")
LAW_MODULES = {"adaptive": "fmu_controller.adaptive", "backstepping": "fmu_controller.backstepping",
               "pid": "fmu_controller.pid"}
DEFAULT_FMUS = Path("dist")
log = logging.getLogger("agc-cosim")
_WARNED: set = set()  # warnings said once per command (compare runs three controllers)


@dataclass
class Command:
    name: str
    help: str
    run: Callable[[argparse.Namespace], int | None]
    configurers: list = field(default_factory=list)

    def configure(self, function):
        """Decorator: ``function(parser)`` adds this command's arguments."""
        self.configurers.append(function)
        return function


COMMANDS: dict[str, Command] = {}


def command(name: str, help: str):
    """Decorator registering ``run(args)`` as the subcommand ``name``; returns the Command."""
    def register(run):
        COMMANDS[name] = Command(name, help, run)
        return COMMANDS[name]
    return register


# ---- shared helpers -------------------------------------------------------------------------
def gain_set(controller: str, name: str | None) -> dict:
    """The start values of the gain set ``name`` of ``controller``'s law module."""
    if not name:
        return {}
    try:
        module = importlib.import_module(LAW_MODULES[controller])
    except ImportError as error:
        raise CosimError(f"--gains: cannot import {LAW_MODULES[controller]} ({error})") from None
    sets = getattr(module, "GAIN_SETS", {})
    if name not in sets:
        raise CosimError(f"--gains {name!r}: {controller} has no such gain set"
                         f"{close_matches(name, sets)}; known: {', '.join(sets) or 'none'}")
    return dict(sets[name])


def ensure_fmus(fmu_dir, controllers) -> Path:
    """The FMU folder; in the default ``dist/`` an FMU missing or older than its sources is
    (re)built, said on stderr; a folder given with ``--fmus`` is only checked."""
    needed = [builder.PLANT] + [builder.CONTROLLERS[c] for c in controllers]
    if fmu_dir is not None:
        folder = Path(fmu_dir)
        if not folder.is_dir():
            raise CosimError(f"--fmus {folder}: no such folder")
        missing = [f"{n}.fmu" for n in needed if not (folder / f"{n}.fmu").is_file()]
        if missing:
            raise CosimError(f"--fmus {folder}: {', '.join(missing)} not found (build them "
                             f"with: agc-cosim build --out {folder})")
        stale = [f"{n}.fmu" for n in needed if builder.is_stale(n, folder)]
        if stale:  # the user's own folder: said, not rebuilt
            print(f"agc-cosim: warning: {', '.join(stale)} in {folder} older than the sources "
                  f"(rebuild with: agc-cosim build --out {folder})", file=sys.stderr)
        return folder
    folder = DEFAULT_FMUS
    missing = [n for n in needed if builder.is_stale(n, folder)]
    if missing:
        print(f"agc-cosim: {folder}/ lacks {', '.join(missing)} or has them older than the "
              "sources; building them there ...", file=sys.stderr)
        start = time.perf_counter()
        try:
            builder.build_all(folder, names=missing)
        except Exception as error:  # noqa: BLE001 - pythonfmu raises plain exceptions
            raise CosimError(f"building the FMUs into {folder} failed: {error}") from error
        print(f"agc-cosim: built in {time.perf_counter() - start:.1f} s", file=sys.stderr)
    return folder


def sensor_set(name: str | None) -> dict:
    """The plant start values of the sensor set ``name`` (fmu_plant.sensors.SENSOR_SETS)."""
    from fmu_plant.sensors import SENSOR_SETS

    if not name:
        return {}
    if name not in SENSOR_SETS:
        raise CosimError(f"--sensors {name!r}: no such sensor set{close_matches(name, SENSOR_SETS)}"
                         f"; known: {', '.join(SENSOR_SETS)}")
    return dict(SENSOR_SETS[name])


def loop_system(fmu_dir: Path, controller: str, sets: dict, gains: str | None,
                coupling: str = "gauss-seidel", sensors: str | None = None):
    """The plant + ``controller`` system; ``--set`` values win over the gain and sensor sets.

    Nothing depends on ``coupling`` (kept for the callers): the controllers' defaults serve
    Gauss-Seidel and Jacobi masters alike (fmu_controller.adaptive, ``sample_delay``).
    """
    from orchestrator.system import agc_system

    controller_start = {**gain_set(controller, gains), **sets.get("controller", {})}
    plant_start = {**sensor_set(sensors), **sets.get("plant", {})}
    return agc_system(fmu_dir / f"{builder.PLANT}.fmu",
                      fmu_dir / f"{builder.CONTROLLERS[controller]}.fmu",
                      plant_start=plant_start, controller_start=controller_start)


def simulate(args, controller: str, fmu_dir: Path):
    """Run ``args.scenario`` with ``controller``; ``(scenario, result, metrics)``."""
    from orchestrator import checks, metrics, scenario as scenarios

    scenario = scenarios.load(args.scenario)
    system = loop_system(fmu_dir, controller, parse_set(args.set), args.gains, args.coupling,
                         getattr(args, "sensors", None) or scenario.sensors)
    checks.check_against_fmus(system, scenario)
    warning = checks.step_warning(system, args.step or scenario.step_size)
    if warning and warning not in _WARNED:
        _WARNED.add(warning)
        print(f"agc-cosim: warning: {warning}", file=sys.stderr)
    result = scenario.run(system, step_size=args.step, stop_time=args.stop_time,
                          coupling=args.coupling, meta={"controller": controller})
    loads = scenario.event_times("plant.F_load")
    return scenario, result, metrics.from_result(result, t_load=loads[0] if loads else None)


def check_experiment(args, controllers) -> tuple[float, float]:
    """Fail fast, before any FMU is built or loaded: scenario, ``--step`` against the stop
    time, ``--set`` syntax and ``--gains``; ``(stop_time, step)`` of the run."""
    from orchestrator import checks, scenario as scenarios

    scenario = scenarios.load(args.scenario)
    times = checks.check_static(scenario, args.step, getattr(args, "stop_time", None))
    parse_set(args.set)
    sensor_set(getattr(args, "sensors", None))
    for controller in controllers:
        gain_set(controller, args.gains)
    return times


def _experiment_arguments(parser):
    parser.add_argument("--scenario", required=True, help="scenario name (see 'scenarios')")
    parser.add_argument("--fmus", type=Path, default=None,
                        help=f"folder with the FMUs (default {DEFAULT_FMUS}/, built if missing)")
    parser.add_argument("--step", type=float, default=None, help="communication step, s")
    parser.add_argument("--stop-time", type=float, default=None, help="stop time, s")
    parser.add_argument("--set", action="append", default=[], metavar="INSTANCE.NAME=VALUE",
                        help="start value of one instance, e.g. plant.F_c=3250 (repeatable)")
    parser.add_argument("--gains", default=None, help="gain set of the law module, e.g. paper")
    parser.add_argument("--coupling", choices=("gauss-seidel", "jacobi"), default="gauss-seidel")
    _sensors_argument(parser)


def _sensors_argument(parser):
    parser.add_argument("--sensors", default=None, metavar="SET",
                        help="measurement model of the plant: ideal or realistic (encoder 0.1 um, "
                             "40 kPa pressure noise; fmu_plant.sensors); default: the scenario's, "
                             "else ideal")


# ---- subcommands ----------------------------------------------------------------------------
@command("build", "build every FMU of the registry (FMI 2.0, 3.0 or both; compiled core if it can)")
def _build(args):
    from orchestrator.compile_core import Core

    start = time.perf_counter()
    with Core(pure_python=args.pure_python) as core:
        if core.reason and not args.pure_python:
            print(f"no compiled core ({core.reason}): building pure-Python FMUs",
                  file=sys.stderr)
        try:
            paths = builder.build_all(args.out, fmi=args.fmi, core=core)
        except Exception as error:  # noqa: BLE001
            raise CosimError(f"build failed: {error}") from error
        for path in paths:
            print(path)
            print(f"{path.parent.name}/{path.name}: {core.summary(path.stem)}", file=sys.stderr)
    print(f"built {len(paths)} FMUs in {time.perf_counter() - start:.1f} s", file=sys.stderr)


@_build.configure
def _build_arguments(p):
    p.add_argument("--out", type=Path, default=DEFAULT_FMUS,
                   help=f"output folder (default {DEFAULT_FMUS}/)")
    p.add_argument("--fmi", choices=tuple(builder.FMI_VERSIONS), default="2",
                   help="FMI version: 2 (default) into OUT/, 3 into OUT/fmi3/, or both")
    p.add_argument("--pure-python", action="store_true",
                   help="bundle the model as Python source only, even with a C compiler")


@command("run", "run one scenario with one controller, or one mode of a coil")
def _run(args):
    from orchestrator import metrics, plots

    if _is_coil(args.scenario):
        from orchestrator.studies.mill_report import run_command

        return run_command(args)
    if not args.controller:
        raise CosimError("run needs --controller (or a coil scenario with --mode)")
    if args.mode:
        raise CosimError(f"--mode is for a coil scenario (coil-30, ...), not {args.scenario}")
    check_experiment(args, [args.controller])
    fmu_dir = ensure_fmus(args.fmus, [args.controller])
    scenario, result, table = simulate(args, args.controller, fmu_dir)
    if args.output:
        print(f"wrote {result.write_csv(args.output)}", file=sys.stderr)
    if args.plot:
        plots.plot_runs({args.controller: result}, args.plot,
                        title=f"{scenario.name}: {scenario.description}",
                        x_ref=(result.time, scenario.value_at("controller.x_ref", result.time)))
        print(f"wrote {args.plot}", file=sys.stderr)
    print(metrics.to_markdown({args.controller: table}), end="")


@_run.configure
def _(parser):
    _experiment_arguments(parser)
    parser.add_argument("--controller", default=None, choices=tuple(builder.CONTROLLERS),
                        help="the position controller (not for a coil scenario)")
    parser.add_argument("--mode", default=None, choices=("position", "gaugemeter", "monitor",
                                                         "force"),
                        help="with a coil scenario: the mode of the stand (default monitor)")
    parser.add_argument("--output", type=Path, default=None, help="CSV of every output")
    parser.add_argument("--plot", type=Path, default=None, help="PNG of the run")


@command("compare", "a scenario with all three controllers, or a coil in its four modes: CSVs, a figure, metrics")
def _compare(args):
    from orchestrator import metrics, plots

    if _is_coil(args.scenario):
        return _compare_coil(args)
    check_experiment(args, list(builder.CONTROLLERS))
    fmu_dir = ensure_fmus(args.fmus, list(builder.CONTROLLERS))
    out = Path(args.output_dir or Path("results") / args.scenario)
    out.mkdir(parents=True, exist_ok=True)
    runs, table = {}, {}
    for controller in builder.CONTROLLERS:
        scenario, runs[controller], table[controller] = simulate(args, controller, fmu_dir)
        runs[controller].write_csv(out / f"{args.scenario}-{controller}.csv")
    t = runs["pid"].time
    figure = plots.plot_runs(runs, out / f"{args.scenario}.png",
                             title=f"{scenario.name}: {scenario.description}",
                             x_ref=(t, scenario.value_at("controller.x_ref", t)))
    (out / "metrics.md").write_text(metrics.to_markdown(table))
    (out / "metrics.json").write_text(metrics.to_json(table))
    print(metrics.to_markdown(table), end="")
    print(f"wrote {out}/: 3 CSVs, {figure.name}, metrics.md, metrics.json", file=sys.stderr)


def _is_coil(name) -> bool:
    from orchestrator.coil import COILS

    return name in COILS


def _compare_coil(args):
    """A coil of the roll stand: its four modes side by side (orchestrator.studies.mill_report)."""
    from orchestrator.studies.mill_report import compare_command

    return compare_command(args)


@_compare.configure
def _(parser):
    _experiment_arguments(parser)
    parser.add_argument("--output-dir", type=Path, default=None,
                        help="folder for the results (default results/<scenario>/)")


@command("scenarios", "list the scenarios")
def _scenarios(args):
    from orchestrator import scenario as scenarios

    for s in scenarios.all_scenarios():
        print(f"{s.name:12s} {s.stop_time:g} s  {s.description}")


@command("export-ssp", "write the wired loop as an SSP 1.0 archive")
def _export_ssp(args):
    from orchestrator import checks, scenario as scenarios, ssp

    if args.stand:
        return _export_stand_ssp(args)
    if not args.controller:
        raise CosimError("export-ssp needs --controller (or --stand COIL for the roll stand)")
    output = checks.output_path(args.output, ".ssp")
    s = scenarios.load(args.scenario) if args.scenario else None
    if s is not None:
        stop_time, step = checks.check_static(s, args.step, None)
    else:
        stop_time, step = 3.0, (1e-3 if args.step is None else args.step)
        check_grid(stop_time, step)
    sets = parse_set(args.set)
    gain_set(args.controller, args.gains)
    fmu_dir = ensure_fmus(args.fmus, [args.controller])
    system = loop_system(fmu_dir, args.controller, sets, args.gains, args.coupling,
                         args.sensors or (s.sensors if s is not None else None))
    checks.check_against_fmus(system, s)
    for warning in filter(None, [checks.step_warning(system, step),
                                 ssp.coupling_warning(system, s, step, args.coupling)]):
        print(f"agc-cosim: warning: {warning}", file=sys.stderr)
    path = ssp.export_ssp(s.configured(system) if s else system, output,
                          stop_time=stop_time, step_size=step,
                          inputs=dict(s.inputs) if s else {}, events=s.events if s else ())
    print(path)
    if s is not None and s.events:
        print(f"agc-cosim: {len(s.events)} scenario events: in the SSD for ecos, and in "
              f"{ssp.scenario_path(path)} for libcosim's scenario manager",
              file=sys.stderr)


def _export_stand_ssp(args):
    """The whole roll stand of a coil as one SSP (orchestrator.mill.stand_ssp)."""
    from orchestrator import checks, coil, mill
    from orchestrator.studies.mill_report import ensure_stand_fmus

    if args.stand not in coil.COILS:
        raise CosimError(f"unknown coil {args.stand!r}{close_matches(args.stand, coil.COILS)}; "
                         f"known: {', '.join(coil.COILS)}")
    print(mill.stand_ssp(ensure_stand_fmus(args.fmus), coil.COILS[args.stand], args.mode,
                         checks.output_path(args.output, ".ssp")))


@_export_ssp.configure
def _(parser):
    parser.add_argument("--controller", choices=tuple(builder.CONTROLLERS), default=None,
                        help="the position controller of the plant + controller loop")
    parser.add_argument("--stand", default=None, metavar="COIL",
                        help="export the whole roll stand of this coil instead (plant, PID, "
                             "stand, gauge controller; or the force loop with --mode force)")
    parser.add_argument("--mode", default="monitor", choices=("position", "gaugemeter",
                                                              "monitor", "force"),
                        help="with --stand: the mode of the stand (default monitor)")
    parser.add_argument("--output", type=Path, required=True, help="the .ssp file")
    parser.add_argument("--fmus", type=Path, default=None)
    parser.add_argument("--scenario", default=None,
                        help="take stop time, step, start values and events from this "
                             "scenario (events: in the SSD for ecos, and in "
                             "<output>-scenario.json for libcosim)")
    parser.add_argument("--step", type=float, default=None)
    parser.add_argument("--set", action="append", default=[], metavar="INSTANCE.NAME=VALUE")
    parser.add_argument("--gains", default=None)
    parser.add_argument("--coupling", choices=("jacobi", "gauss-seidel"), default="jacobi",
                        help="how the tool that loads the SSP exchanges values: jacobi (libcosim "
                             "and most SSP tools) or gauss-seidel; the controllers' defaults "
                             "serve both")
    _sensors_argument(parser)


# ---- entry point ----------------------------------------------------------------------------
def _load_plugins():
    for name in PLUGINS:
        try:
            importlib.import_module(name)
        except ModuleNotFoundError as error:
            if error.name != name:  # the plugin exists but something it imports does not
                raise


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("agc-cosim")
    except PackageNotFoundError:  # run from a source tree that is not installed
        return "(not installed)"


def _master_loop() -> str:
    from orchestrator import stepping

    try:
        return stepping.describe()
    except CosimError as error:  # a bad AGC_COSIM_MASTER_LOOP: say so, --version still works
        return str(error)


#: libraries whose debug output is noise to a user of -vv: kept at warnings
QUIET_LOGGERS = ("matplotlib", "PIL", "fsspec", "asyncio", "distributed", "tornado", "bokeh")


def configure_logging(verbose: int) -> None:
    """-v: info, -vv: debug for the project (``agc-cosim``, ``orchestrator.*``) and the FMUs
    (``fmu.<instance>``); third-party libraries stay at warnings."""
    level = (logging.WARNING, logging.INFO, logging.DEBUG)[min(verbose, 2)]
    logging.basicConfig(level=level, format="%(name)s: %(levelname)s: %(message)s")
    for name in QUIET_LOGGERS:
        logging.getLogger(name).setLevel(max(level, logging.WARNING))


def make_parser() -> argparse.ArgumentParser:
    _load_plugins()
    parser = argparse.ArgumentParser(
        prog="agc-cosim", description="Co-simulation of the pump-controlled AGC cylinder and its "
        "position controllers, the roll stand and its gauge and force control (FMI 2.0 and 3.0 "
        "Co-Simulation FMUs, fmpy master).")
    parser.add_argument("-v", "--verbose", action="count", default=0,
                        help="log more (-v: info, -vv: debug, with every FMU message and call "
                             "of the master, the fmu.<instance> loggers)")
    parser.add_argument("--version", action="version",
                        version=f"%(prog)s {_version()}; master loop: {_master_loop()}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for cmd in COMMANDS.values():
        p = sub.add_parser(cmd.name, help=cmd.help, description=cmd.help)
        for configure in cmd.configurers:
            configure(p)
        p.set_defaults(handler=cmd.run)
    return parser


def main(argv=None) -> int:
    parser = make_parser()
    args = parser.parse_args(argv)
    configure_logging(args.verbose)
    _WARNED.clear()
    try:
        return int(args.handler(args) or 0)
    except CosimError as error:
        print(f"agc-cosim: error: {error}", file=sys.stderr)
        return 2
    except OSError as error:  # a file the user named cannot be written or read
        where = f"{error.filename}: " if getattr(error, "filename", None) else ""
        print(f"agc-cosim: error: {where}{error.strerror or error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("agc-cosim: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
