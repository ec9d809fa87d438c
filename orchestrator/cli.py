"""The ``agc-cosim`` console script: build, run, compare, scenarios, export-ssp.

Subcommands live in :data:`COMMANDS`; a module adds its own with the :func:`command` decorator
and by being listed in :data:`PLUGINS` (imported when present), e.g. ``orchestrator.sweep``::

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
from orchestrator.fmi import CosimError, close_matches

#: modules that register further subcommands; skipped when they do not exist
PLUGINS = ("orchestrator.sweep", "orchestrator.report")
LAW_MODULES = {"adaptive": "fmu_controller.adaptive", "backstepping": "fmu_controller.backstepping",
               "pid": "fmu_controller.pid"}
DEFAULT_FMUS = Path("dist")
log = logging.getLogger("agc-cosim")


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
def parse_set(items) -> dict[str, dict[str, float]]:
    """``["plant.F_c=3250", ...]`` -> ``{"plant": {"F_c": 3250.0}}``."""
    out: dict[str, dict] = {}
    for item in items or ():
        name, eq, text = item.partition("=")
        instance, dot, variable = name.strip().partition(".")
        if not eq or not dot or not instance or not variable:
            raise CosimError(f"--set {item!r}: expected INSTANCE.NAME=VALUE")
        if instance not in ("plant", "controller"):
            raise CosimError(f"--set {item!r}: no instance {instance!r}"
                             f"{close_matches(instance, ['plant', 'controller'])} "
                             "(instances: plant, controller)")
        try:
            value = float(text)
        except ValueError:
            raise CosimError(f"--set {item!r}: {text!r} is not a number") from None
        out.setdefault(instance, {})[variable] = value
    return out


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


def loop_system(fmu_dir: Path, controller: str, sets: dict, gains: str | None,
                coupling: str = "gauss-seidel"):
    """The plant + ``controller`` system; ``--set`` values win over the gain set.

    In a Jacobi master the command reaches the plant one step later; the adaptive controller
    compensates that delay when told so (``sample_delay`` = 1, fmu_controller.adaptive), and a
    mismatch is unstable, so ``coupling="jacobi"`` sets it unless ``--set`` gave a value.
    """
    from orchestrator.system import agc_system

    controller_start = {**gain_set(controller, gains), **sets.get("controller", {})}
    if coupling == "jacobi" and controller == "adaptive":
        controller_start.setdefault("sample_delay", 1.0)
    return agc_system(fmu_dir / f"{builder.PLANT}.fmu",
                      fmu_dir / f"{builder.CONTROLLERS[controller]}.fmu",
                      plant_start=sets.get("plant", {}), controller_start=controller_start)


def simulate(args, controller: str, fmu_dir: Path):
    """Run ``args.scenario`` with ``controller``; ``(scenario, result, metrics)``."""
    from orchestrator import metrics, scenario as scenarios

    scenario = scenarios.load(args.scenario)
    system = loop_system(fmu_dir, controller, parse_set(args.set), args.gains, args.coupling)
    result = scenario.run(system, step_size=args.step, stop_time=args.stop_time,
                          coupling=args.coupling, meta={"controller": controller})
    loads = scenario.event_times("plant.F_load")
    return scenario, result, metrics.from_result(result, t_load=loads[0] if loads else None)


def check_experiment(args, controllers) -> None:
    """Fail fast, before any FMU is built or loaded: scenario, ``--set`` and ``--gains``."""
    from orchestrator import scenario as scenarios

    scenarios.load(args.scenario)
    parse_set(args.set)
    for controller in controllers:
        gain_set(controller, args.gains)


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


# ---- subcommands ----------------------------------------------------------------------------
@command("build", "build AgcPlant.fmu and the three controller FMUs")
def _build(args):
    from orchestrator.compile_core import Core

    start = time.perf_counter()
    with Core(pure_python=args.pure_python) as core:
        if core.reason and not args.pure_python:
            print(f"no compiled core ({core.reason}): building pure-Python FMUs",
                  file=sys.stderr)
        try:
            paths = builder.build_all(args.out, core=core)
        except Exception as error:  # noqa: BLE001
            raise CosimError(f"build failed: {error}") from error
        for path in paths:
            print(path)
            print(f"{path.name}: {core.summary(path.stem)}", file=sys.stderr)
    print(f"built {len(paths)} FMUs in {time.perf_counter() - start:.1f} s", file=sys.stderr)


def _build_options(parser):
    parser.add_argument("--out", type=Path, default=DEFAULT_FMUS,
                        help=f"output folder (default {DEFAULT_FMUS}/)")
    parser.add_argument("--pure-python", action="store_true",
                        help="bundle the model as Python source only, even with a C compiler")


_build.configure(_build_options)


@command("run", "run one scenario with one controller")
def _run(args):
    from orchestrator import metrics, plots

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
    parser.add_argument("--controller", required=True, choices=tuple(builder.CONTROLLERS))
    parser.add_argument("--output", type=Path, default=None, help="CSV of every output")
    parser.add_argument("--plot", type=Path, default=None, help="PNG of the run")


@command("compare", "run a scenario with all three controllers: CSVs, a figure and metrics")
def _compare(args):
    from orchestrator import metrics, plots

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
    from orchestrator import scenario as scenarios, ssp

    s = scenarios.load(args.scenario) if args.scenario else None
    sets = parse_set(args.set)
    gain_set(args.controller, args.gains)
    fmu_dir = ensure_fmus(args.fmus, [args.controller])
    system = loop_system(fmu_dir, args.controller, sets, args.gains, args.coupling)
    stop_time, step, inputs = 3.0, 1e-3, {}
    if s is not None:
        for instance, values in s.start_values.items():
            for variable, value in values.items():
                system.components[instance].start_values.setdefault(variable, value)
        stop_time, step, inputs = s.stop_time, s.step_size, dict(s.inputs)
    path = ssp.export_ssp(system, args.output, stop_time=stop_time, step_size=args.step or step,
                          inputs=inputs)
    print(path)


@_export_ssp.configure
def _(parser):
    parser.add_argument("--controller", required=True, choices=tuple(builder.CONTROLLERS))
    parser.add_argument("--output", type=Path, required=True, help="the .ssp file")
    parser.add_argument("--fmus", type=Path, default=None)
    parser.add_argument("--scenario", default=None,
                        help="take stop time, step and initial values from this scenario")
    parser.add_argument("--step", type=float, default=None)
    parser.add_argument("--set", action="append", default=[], metavar="INSTANCE.NAME=VALUE")
    parser.add_argument("--gains", default=None)
    parser.add_argument("--coupling", choices=("jacobi", "gauss-seidel"), default="jacobi",
                        help="how the tool that loads the SSP exchanges values: jacobi (libcosim "
                             "and most SSP tools; sets the adaptive controller's sample_delay=1) "
                             "or gauss-seidel")


# ---- entry point ----------------------------------------------------------------------------
def _load_plugins():
    for name in PLUGINS:
        try:
            importlib.import_module(name)
        except ModuleNotFoundError as error:
            if error.name != name:  # the plugin exists but something it imports does not
                raise


def make_parser() -> argparse.ArgumentParser:
    _load_plugins()
    parser = argparse.ArgumentParser(
        prog="agc-cosim", description="Co-simulation of the pump-controlled AGC cylinder and its "
        "position controllers (FMI 2.0 Co-Simulation FMUs, fmpy master).")
    parser.add_argument("-v", "--verbose", action="count", default=0,
                        help="log more (-v: info, -vv: FMU debug messages)")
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
    level = (logging.WARNING, logging.INFO, logging.DEBUG)[min(args.verbose, 2)]
    logging.basicConfig(level=level, format="%(name)s: %(levelname)s: %(message)s")
    try:
        return int(args.handler(args) or 0)
    except CosimError as error:
        print(f"agc-cosim: error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("agc-cosim: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
