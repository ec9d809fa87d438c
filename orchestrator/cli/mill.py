"""The coil's subcommands: ``run`` and ``compare`` on a coil scenario, and ``mill-report``."""
from __future__ import annotations

import sys
from pathlib import Path

from orchestrator import build as builder
from orchestrator.cli.registry import command
from orchestrator.master.fmi import CosimError
from orchestrator.mill import coil as coils, stand as mill
from orchestrator.studies import mill_report


def stand_fmus(fmu_dir) -> Path:
    """The folder with the stand's FMUs (:func:`orchestrator.build.ensure_fmus`)."""
    return builder.ensure_fmus(fmu_dir, mill.STAND_FMUS)


def compare_coil(args) -> int:
    """``agc-cosim compare --scenario coil-...``: the four modes side by side."""
    fmu_dir = stand_fmus(args.fmus)
    out = Path(args.output_dir or Path("results") / args.scenario)
    table, _, figure = mill_report.compare_coil(fmu_dir, args.scenario, out)
    print(mill_report.markdown(table), end="")
    print(f"wrote {out}/: {len(table)} CSVs, {figure.name}, metrics.md, metrics.json",
          file=sys.stderr)
    return 0


def run_coil(args) -> int:
    """``agc-cosim run --scenario coil-... --mode MODE``: one mode of a coil (CSV, figure,
    metrics), the same run as its column in ``compare``."""
    coil = coils.COILS[args.scenario]
    mode = args.mode or "monitor"
    if mode not in coils.MODES:
        raise CosimError(f"--mode {mode!r} is not one of {', '.join(coils.MODES)}")
    fmu_dir = stand_fmus(args.fmus)
    result = mill.run_coil(fmu_dir, coil, mode, coupling=args.coupling)
    table = {mode: mill.metrics(result, coil)}
    if args.output:
        print(f"wrote {result.write_csv(args.output)}", file=sys.stderr)
    if args.plot:
        mill_report.plot_coil({mode: result}, coil, args.plot,
                              f"{args.scenario}, {mode}: thickness, porosity and force along "
                              "the coil")
        print(f"wrote {args.plot}", file=sys.stderr)
    print(mill_report.markdown(table), end="")
    return 0


@command("mill-report", "run the coils in every mode and write docs/mill.md with its figures")
def _mill_report(args):
    mill_report.generate(stand_fmus(args.fmus), Path(args.output))
    print(args.output)


@_mill_report.configure
def _(parser):
    parser.add_argument("--output", default="docs/mill.md")
    parser.add_argument("--fmus", type=Path, default=None)
