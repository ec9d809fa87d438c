"""The studies' subcommands: ``sweep`` (:mod:`orchestrator.studies.sweep`) and ``report``
(:mod:`orchestrator.studies.report`)."""
from __future__ import annotations

import os
import sys
from pathlib import Path

from orchestrator import build as builder
from orchestrator.cli.loop import ensure_fmus
from orchestrator.cli.options import parameters_argument, sensors_argument, start_values
from orchestrator.cli.registry import command
from orchestrator.experiment import scenario as scenarios
from orchestrator.experiment.loop import sensor_set
from orchestrator.master.fmi import CosimError
from orchestrator.studies import report, sampling, sweep, sweep_report


@command("sweep", "Monte-Carlo robustness campaign: N plant parameter sets on Dask")
def _sweep(args):
    fmu_dir = ensure_fmus(args.fmus, [args.controller])
    out = args.output_dir or Path("results") / f"sweep-{args.scenario}-{args.controller}"
    fixed = start_values(args, args.controller)
    sensors = args.sensors or scenarios.load(args.scenario).sensors
    fixed["plant"] = {**sensor_set(sensors), **fixed.get("plant", {})}   # --set wins
    try:
        summary = sweep.campaign(args.scenario, args.controller, args.samples, seed=args.seed,
                           vary=args.vary, method=args.sampling, fixed=fixed,
                           gains=args.gains, fmu_dir=fmu_dir, output_dir=out,
                           scheduler=args.scheduler, workers=args.workers, step=args.step,
                           stop_time=args.stop_time, coupling=args.coupling,
                           plots=not args.no_plots)
    except KeyboardInterrupt:
        print(f"agc-cosim: interrupted; finished samples are in {out}/", file=sys.stderr)
        return 130
    print(sweep_report.headline(summary))
    tables = ["samples.csv"] + (["samples.parquet"] if (out / "samples.parquet").is_file() else [])
    figures = summary.get("figures", [])
    print(f"wrote {out}/: {', '.join(tables)}, summary.md, summary.json"
          + (f", {len(figures)} figures ({', '.join(figures)})" if figures else ", no figures"),
          file=sys.stderr)


@_sweep.configure
def _(parser):
    parser.add_argument("--scenario", required=True, help="scenario name (see 'scenarios')")
    parser.add_argument("--controller", required=True, choices=tuple(builder.CONTROLLERS))
    parser.add_argument("--samples", type=int, required=True, help="number of parameter sets")
    parser.add_argument("--seed", type=int, default=0, help="seed of the draws (default 0)")
    parser.add_argument("--vary", action="append", default=[], metavar="INSTANCE.NAME=LOW:HIGH",
                        help="range of one parameter, absolute (plant.F_c=2000:3500) or as "
                             "factors of nominal (plant.F_c=x0.7:x1.3); repeatable; default: "
                             "the model-error ranges")
    parser.add_argument("--sampling", choices=sampling.SAMPLINGS, default="lhs")
    parser.add_argument("--set", action="append", default=[], metavar="INSTANCE.NAME=VALUE",
                        help="start value fixed for every sample (repeatable)")
    parameters_argument(parser)
    parser.add_argument("--gains", default=None, help="gain set of the law module")
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS",
                        help="run on this Dask scheduler (default: a local process cluster)")
    parser.add_argument("--workers", type=int, default=None,
                        help="local cluster size (default: one process per core)")
    parser.add_argument("--fmus", type=Path, default=None, help="folder with the FMUs")
    parser.add_argument("--step", type=float, default=None, help="communication step, s")
    parser.add_argument("--stop-time", type=float, default=None, help="stop time, s")
    parser.add_argument("--coupling", choices=("gauss-seidel", "jacobi"), default="gauss-seidel")
    sensors_argument(parser)
    parser.add_argument("--output-dir", type=Path, default=None,
                        help="folder of the results (default results/sweep-SCENARIO-CONTROLLER/)")
    parser.add_argument("--no-plots", action="store_true", help="skip the figures (seconds)")


@command("report", "run every case and write the control-performance report (docs/results.md)")
def _report(args):
    if args.sensors not in (None, "ideal", "realistic"):
        raise CosimError(f"--sensors {args.sensors!r}: the report has ideal and realistic runs")
    fmu_dir = ensure_fmus(args.fmus, list(builder.CONTROLLERS))
    argv = ["report"] + (["--quick"] if args.quick else []) + (
        ["--sensors", args.sensors] if args.sensors else [])
    report.generate(fmu_dir, args.output, args.figures, args.quick, args.csv_dir, args.jobs, argv,
             args.sensors)


@_report.configure
def _(parser):
    parser.add_argument("--fmus", type=Path, default=None,
                        help="folder with the FMUs (default dist/, built if missing)")
    parser.add_argument("--output", type=Path, default=Path("docs/results.md"))
    parser.add_argument("--figures", type=Path, default=Path("docs/figures"))
    parser.add_argument("--quick", action="store_true", help="a small subset (tests)")
    parser.add_argument("--sensors", default=None, metavar="SET",
                        help="only the runs with this sensor set: ideal or realistic (default: "
                             "both, realistic first)")
    parser.add_argument("--csv-dir", type=Path, default=None,
                        help="also write every run's recording as CSV here")
    parser.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1),
                        help="worker processes (default: up to 2)")
