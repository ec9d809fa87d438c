"""The loop's subcommands: ``build``, ``run``, ``compare``, ``scenarios``, ``export-ssp``.

``run`` and ``compare`` on a coil hand over to :mod:`orchestrator.cli.mill`.
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

from orchestrator import build as builder
from orchestrator.cli.options import (experiment_arguments, parameters_argument, sensors_argument,
                                      start_values)
from orchestrator.cli.registry import command, warn_once
from orchestrator.experiment.loop import gain_set, loop_system, sensor_set
from orchestrator.master.fmi import CosimError
from orchestrator.master.system import check_grid


def ensure_fmus(fmu_dir, controllers) -> Path:
    """The FMU folder with the plant and ``controllers`` (:func:`orchestrator.build.ensure_fmus`)."""
    return builder.ensure_fmus(fmu_dir, [builder.PLANT] + [builder.CONTROLLERS[c]
                                                           for c in controllers])


def simulate(args, controller: str, fmu_dir: Path):
    """Run ``args.scenario`` with ``controller``; ``(scenario, result, metrics)``."""
    from orchestrator.experiment import checks, metrics, scenario as scenarios

    scenario = scenarios.load(args.scenario)
    system = loop_system(fmu_dir, controller, start_values(args, controller), args.gains,
                         args.coupling, getattr(args, "sensors", None) or scenario.sensors)
    checks.check_against_fmus(system, scenario)
    warn_once(checks.step_warning(system, args.step or scenario.step_size))
    result = scenario.run(system, step_size=args.step, stop_time=args.stop_time,
                          coupling=args.coupling, meta={"controller": controller})
    loads = scenario.event_times("plant.F_load")
    return scenario, result, metrics.from_result(result, t_load=loads[0] if loads else None)


def check_experiment(args, controllers) -> tuple[float, float]:
    """Fail fast, before any FMU is built or loaded: scenario, ``--step`` against the stop
    time, ``--set`` syntax and ``--gains``; ``(stop_time, step)`` of the run."""
    from orchestrator.experiment import checks, scenario as scenarios

    scenario = scenarios.load(args.scenario)
    if scenario.kind == "plant":
        raise CosimError(f"scenario {scenario.name} drives the plant alone: agc-cosim run "
                         f"--scenario {scenario.name} --output LOG.csv")
    times = checks.check_static(scenario, args.step, getattr(args, "stop_time", None))
    start_values(args)
    sensor_set(getattr(args, "sensors", None))
    for controller in controllers:
        gain_set(controller, args.gains)
    return times


@command("build", "build every FMU of the registry (FMI 2.0, 3.0 or both; compiled core if it can)")
def _build(args):
    from orchestrator.build.compile_core import Core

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
    p.add_argument("--out", type=Path, default=builder.DEFAULT_FMUS,
                   help=f"output folder (default {builder.DEFAULT_FMUS}/)")
    p.add_argument("--fmi", choices=tuple(builder.FMI_VERSIONS), default="2",
                   help="FMI version: 2 (default) into OUT/, 3 into OUT/fmi3/, or both")
    p.add_argument("--pure-python", action="store_true",
                   help="bundle the model as Python source only, even with a C compiler")


@command("run", "run one scenario with one controller, or one mode of a coil")
def _run(args):
    from orchestrator.experiment import metrics, plots

    if _kind(args.scenario) == "coil":
        from orchestrator.cli.mill import run_coil

        return run_coil(args)
    if _kind(args.scenario) == "plant":
        from orchestrator.cli.identify import run_plant

        return run_plant(args)
    if not args.controller:
        raise CosimError("run needs --controller (or a coil scenario, with --mode)")
    if args.mode:
        raise CosimError(f"--mode is for a coil scenario, not {args.scenario} (a loop)")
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
    experiment_arguments(parser)
    parser.add_argument("--controller", default=None, choices=tuple(builder.CONTROLLERS),
                        help="the position controller (a coil: of the stand's fixed-gap modes, "
                             "adaptive by default, or pid)")
    parser.add_argument("--mode", default=None, choices=("position", "gaugemeter", "monitor",
                                                         "force"),
                        help="with a coil scenario: the mode of the stand (default monitor)")
    parser.add_argument("--output", type=Path, default=None, help="CSV of every output")
    parser.add_argument("--plot", type=Path, default=None, help="PNG of the run")


@command("compare", "a scenario with all three controllers, or a coil in its four modes: CSVs, a figure, metrics")
def _compare(args):
    from orchestrator.experiment import metrics, plots

    if _kind(args.scenario) == "coil":
        return _compare_coil(args)
    if args.controller:
        raise CosimError("--controller is for a coil's position controller: compare runs a loop "
                         "scenario with all three controllers")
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


def _kind(name) -> str:
    """The kind of the scenario ``name`` (a shipped name or a path): loop, coil, plant."""
    from orchestrator.experiment import scenario as scenarios

    return scenarios.kind_of(scenarios.find(name))


def _compare_coil(args):
    """A coil of the roll stand: its four modes side by side (:mod:`orchestrator.cli.mill`)."""
    from orchestrator.cli.mill import compare_coil

    return compare_coil(args)


@_compare.configure
def _(parser):
    experiment_arguments(parser)
    parser.add_argument("--controller", default=None, choices=tuple(builder.CONTROLLERS),
                        help="a coil: the stand's position controller in its fixed-gap modes "
                             "(adaptive, the default, or pid); a loop scenario runs all three")
    parser.add_argument("--output-dir", type=Path, default=None,
                        help="folder for the results (default results/<scenario>/)")


@command("scenarios", "list the scenarios of every kind (loop, coil, ...), with what each runs")
def _scenarios(args):
    from orchestrator.experiment import scenario as scenarios

    rows = scenarios.catalog()
    width = max(len(name) for name, *_ in rows)
    for name, kind, length, description in rows:
        print(f"{name:{width}s}  {kind:5s} {length:>5s}  {description}")


@command("export-ssp", "write the wired loop as an SSP 1.0 archive")
def _export_ssp(args):
    from orchestrator.experiment import checks, scenario as scenarios
    from orchestrator.archives import ssp

    if args.stand:
        if args.scenario:
            raise CosimError("--stand COIL is --scenario COIL: give one of them")
        args.scenario = args.stand
    if args.scenario and _kind(args.scenario) == "coil":
        from orchestrator.cli.mill import export_coil

        if args.coupling is not None:
            raise CosimError("--coupling: the stand's archive is the same for either coupling "
                             "(its controllers serve Jacobi and Gauss-Seidel hosts alike)")
        return export_coil(args)
    if args.stand is not None:
        raise CosimError(f"--stand {args.stand}: a loop scenario, not a coil")
    if args.mode is not None:
        raise CosimError(f"--mode is for a coil scenario, not "
                         f"{args.scenario or 'the loop without a scenario'}")
    if not args.controller:
        raise CosimError("export-ssp needs --controller (or a coil scenario for the stand)")
    args.coupling = args.coupling or "jacobi"
    output = checks.output_path(args.output, ".ssp")
    s = scenarios.load(args.scenario) if args.scenario else None
    if s is not None:
        stop_time, step = checks.check_static(s, args.step, args.stop_time)
    else:
        stop_time = 3.0 if args.stop_time is None else args.stop_time
        step = 1e-3 if args.step is None else args.step
        check_grid(stop_time, step)
    sets = start_values(args, args.controller)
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
    print(path)  # (events after t = 0: export_ssp warns which hosts run them)


@_export_ssp.configure
def _(parser):
    parser.add_argument("--controller", choices=tuple(builder.CONTROLLERS), default=None,
                        help="the position controller of the plant + controller loop (a coil: "
                             "of the stand, adaptive by default, or pid)")
    parser.add_argument("--stand", default=None, metavar="COIL",
                        help="the same as --scenario COIL: the whole roll stand of a coil")
    parser.add_argument("--mode", default=None, choices=("position", "gaugemeter",
                                                         "monitor", "force"),
                        help="a coil: the mode of the stand (default monitor)")
    parser.add_argument("--output", type=Path, required=True, help="the .ssp file")
    parser.add_argument("--fmus", type=Path, default=None)
    parser.add_argument("--scenario", default=None,
                        help="take stop time, step, start values and events from this "
                             "scenario (events at t = 0: start values; later ones: in the SSD "
                             "for ecos, and in <output>-scenario.json for libcosim)")
    parser.add_argument("--step", type=float, default=None)
    parser.add_argument("--stop-time", type=float, default=None)
    parser.add_argument("--set", action="append", default=[], metavar="INSTANCE.NAME=VALUE")
    parameters_argument(parser)
    parser.add_argument("--gains", default=None)
    parser.add_argument("--coupling", choices=("jacobi", "gauss-seidel"), default=None,
                        help="how the tool that loads the SSP exchanges values: jacobi (libcosim "
                             "and most SSP tools) or gauss-seidel; the controllers' defaults "
                             "serve both")
    sensors_argument(parser)


