"""The coil's subcommands: ``run``, ``compare`` and ``export-ssp`` on a coil scenario, and
``mill-report``.

A coil takes the options a loop scenario takes, through the same checks: ``--sensors`` (the
plant's and the mill's sensors), ``--set`` for any instance of the stand's systems (plant,
controller, stand, gauge, force), ``--gains`` (the position controller's law), ``--step``,
``--stop-time``, ``--coupling``; and ``--controller`` chooses the stand's position controller
(adaptive, the default, or pid). What cannot apply is refused with one line: a ``--set`` for
an instance the run has not (``force.*`` in the monitor mode), a stop time before the coil's
settled window, a controller that cannot run the stand.
"""
from __future__ import annotations

import sys
from pathlib import Path

from orchestrator import build as builder
from orchestrator.cli.registry import command
from orchestrator.experiment import checks
from orchestrator.master.fmi import CosimError
from orchestrator.mill import coil as coils, stand as mill
from orchestrator.studies import mill_compare, mill_report


def prepare(args, modes) -> tuple:
    """``(coil, options, fmu_dir)`` of a coil command over ``modes``, every option checked
    before anything runs, then against the FMUs."""
    coil = coils.load(args.scenario).with_options(step_size=args.step, stop_time=args.stop_time,
                                                  sensors=args.sensors)
    controller = getattr(args, "controller", None) or "adaptive"
    sets = checks.parse_set(args.set, coils.INSTANCES)
    if getattr(args, "parameters", None):   # the fitted cylinder beneath --set
        from orchestrator.experiment.parameters import with_parameters

        sets = with_parameters(sets, args.parameters,
                               controller if getattr(args, "controller_nominal", False) else None)
    options = mill.Options(controller=controller, sets=sets, gains=args.gains)
    options.check()
    present = {name for mode in modes for name in _instances(mode)}
    for instance in options.sets:
        if instance not in present:
            raise CosimError(f"--set {instance}.*: the {' and '.join(modes)} "
                             f"mode{'s have' if len(modes) > 1 else ' has'} no {instance} "
                             f"(instances: {', '.join(sorted(present))})")
    names = {n for mode in modes for n in mill.stand_fmus(mode, options.controller)}
    fmu_dir = builder.ensure_fmus(args.fmus, sorted(names))
    for mode in modes:
        system = mill.stand_system(fmu_dir, coil, mode, options)
        for name, component in system.components.items():
            given = options.sets.get(name, {})
            own = {k: v for k, v in component.start_values.items() if k not in given}
            checks.check_start_values(name, component.path, {f"coil {coil.name}": own,
                                                             "--set": given})
    return coil, options, fmu_dir


def _instances(mode: str) -> tuple[str, ...]:
    if coils.MODES[mode].get("force"):
        return ("plant", "force", "stand")
    return ("plant", "controller", "gauge", "stand")


def compare_coil(args) -> int:
    """``agc-cosim compare --scenario COIL``: the four modes side by side."""
    coil, options, fmu_dir = prepare(args, tuple(coils.MODES))
    out = Path(args.output_dir or Path("results") / coil.name)
    table, _, figure = mill_compare.compare_coil(fmu_dir, coil, out, args.coupling, options)
    print(mill_compare.markdown(table), end="")
    print(f"wrote {out}/: {len(table)} CSVs, {figure.name}, metrics.md, metrics.json",
          file=sys.stderr)
    return 0


def run_coil(args) -> int:
    """``agc-cosim run --scenario COIL [--mode MODE]``: one mode of a coil (CSV, figure,
    metrics), the same run as its column in ``compare``."""
    mode = args.mode or "monitor"
    coil, options, fmu_dir = prepare(args, (mode,))
    result = mill.run_coil(fmu_dir, coil, mode, coupling=args.coupling, options=options)
    table = {mode: mill.metrics(result, coil)}
    if args.output:
        print(f"wrote {result.write_csv(args.output)}", file=sys.stderr)
    if args.plot:
        mill_compare.plot_coil({mode: result}, coil, args.plot,
                               f"{coil.name}, {mode}, {options.controller}: thickness, porosity "
                               "and force along the coil")
        print(f"wrote {args.plot}", file=sys.stderr)
    print(mill_compare.markdown(table), end="")
    return 0


def export_coil(args) -> int:
    """``agc-cosim export-ssp --scenario COIL [--mode MODE]``: the whole stand as one SSP, with
    the coil's events (its target changes and speed timeline) where each host reads them."""
    from orchestrator.archives import ssp

    mode = args.mode or "monitor"
    output = checks.output_path(args.output, ".ssp")
    coil, options, fmu_dir = prepare(args, (mode,))
    system, starts, events = mill.export_setup(fmu_dir, coil, mode, options)
    path = ssp.export_ssp(system, output, name=f"RollStand_{mode}", stop_time=coil.stop_time,
                          step_size=coil.step_size, inputs=starts, events=events)
    print(path)
    if events:
        print(f"agc-cosim: {len(events)} coil events (target changes, speed timeline): in the "
              f"SSD for ecos, and in {ssp.scenario_path(path)} for libcosim's scenario manager",
              file=sys.stderr)
    return 0


@command("mill-report", "run the coils in every mode with both position controllers and "
                        "realistic sensors; write docs/mill.md with its figures")
def _mill_report(args):
    names = sorted({n for mode in coils.MODES for c in mill.POSITION_CONTROLLERS
                    for n in mill.stand_fmus(mode, c)})
    mill_report.generate(builder.ensure_fmus(args.fmus, names), Path(args.output), args.jobs)
    print(args.output)


@_mill_report.configure
def _(parser):
    parser.add_argument("--output", default="docs/mill.md")
    parser.add_argument("--fmus", type=Path, default=None)
    parser.add_argument("--jobs", type=int, default=2, help="worker processes (default 2)")
