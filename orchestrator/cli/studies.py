"""The studies' subcommands: ``sweep`` (:mod:`orchestrator.studies.sweep`) and ``report``
(:mod:`orchestrator.studies.report`)."""
from __future__ import annotations

import os
import sys
from pathlib import Path

from orchestrator import build as builder
from orchestrator.cli.loop import ensure_fmus
from orchestrator.cli.options import parameters_argument, sensors_argument
from orchestrator.cli.registry import command, warn_once
from orchestrator.experiment import scenario as scenarios
from orchestrator.experiment.checks import parse_set
from orchestrator.experiment.loop import sensor_set
from orchestrator.master.fmi import CosimError
from orchestrator.studies import report, sampling, sweep, sweep_report
from orchestrator.studies.sweep_cluster import Tls, plain_text_warning


#: the options that say what a campaign is (the rest say where and how it runs)
_WHAT = ("scenario", "controller", "samples", "seed", "vary", "sampling", "set", "sensors",
         "gains", "step", "stop_time", "coupling")


def _sweep_arguments(args) -> dict:
    """The arguments of :func:`orchestrator.studies.sweep.campaign` from the command line; with
    ``--resume``, what the campaign recorded, overridden by any option given again (which the
    resume then refuses if it changes the campaign)."""
    given = {name: getattr(args, name) for name in _WHAT if getattr(args, name) is not None}
    if "sampling" in given:
        given["method"] = given.pop("sampling")
    if args.resume:
        if args.output_dir is not None and args.output_dir != args.resume:
            raise CosimError("--resume DIR is the campaign's folder: leave out --output-dir")
        chosen = {**sweep.recorded(args.resume), **given}
        if "set" not in given and "sensors" not in given:
            return {k: v for k, v in chosen.items() if k not in ("set", "sensors")}
    else:
        missing = [f"--{name}" for name in ("scenario", "controller", "samples")
                   if name not in given]
        if missing:
            raise CosimError(f"a new campaign needs {', '.join(missing)} (or --resume DIR to "
                             "continue one)")
        chosen = {"seed": 0, "vary": [], "method": "lhs", "coupling": "gauss-seidel", **given}
    fixed = parse_set(chosen.pop("set", None) or [])
    if getattr(args, "parameters", None):   # a parameter file beneath --set (docs/commissioning.md)
        from orchestrator.experiment.parameters import with_parameters

        nominal = chosen["controller"] if getattr(args, "controller_nominal", False) else None
        fixed = with_parameters(fixed, args.parameters, nominal)
    sensors = chosen.pop("sensors", None) or scenarios.load(chosen["scenario"]).sensors
    fixed["plant"] = {**sensor_set(sensors), **fixed.get("plant", {})}   # --set wins
    return {**chosen, "fixed": fixed}


@command("sweep", "Monte-Carlo robustness campaign: N plant parameter sets on Dask")
def _sweep(args):
    chosen = _sweep_arguments(args)
    if chosen["samples"] < 1:
        raise CosimError(f"--samples {chosen['samples']}: a campaign needs at least one sample")
    fmu_dir = ensure_fmus(args.fmus, [chosen["controller"]])
    out = Path(args.resume or args.output_dir
               or Path("results") / f"sweep-{chosen['scenario']}-{chosen['controller']}")
    tls = Tls(args.tls_ca_file, args.tls_cert, args.tls_key)
    if args.scheduler:
        warn_once(plain_text_warning(args.scheduler))
    elif tls.given():
        raise CosimError("--tls-ca-file, --tls-cert and --tls-key are for a tls:// --scheduler")
    try:
        summary = sweep.campaign(**chosen, fmu_dir=fmu_dir, output_dir=out,
                                 scheduler=args.scheduler, tls=tls, workers=args.workers,
                                 plots=not args.no_plots, resume=bool(args.resume),
                                 overwrite=args.overwrite)
    except KeyboardInterrupt:
        print(f"agc-cosim: interrupted; the finished samples are in {out}/: continue with "
              f"agc-cosim sweep --resume {out}", file=sys.stderr)
        return 130
    print(sweep_report.headline(summary))
    figures = summary.get("figures", [])
    print(f"wrote {out}/: samples.csv, samples.parquet, summary.md, summary.json"
          + (f", {len(figures)} figures ({', '.join(figures)})" if figures else ", no figures"),
          file=sys.stderr)


@_sweep.configure
def _(parser):
    parser.add_argument("--scenario", default=None, help="scenario name (see 'scenarios')")
    parser.add_argument("--controller", default=None, choices=tuple(builder.CONTROLLERS))
    parser.add_argument("--samples", type=int, default=None, help="number of parameter sets")
    parser.add_argument("--seed", type=int, default=None, help="seed of the draws (default 0)")
    parser.add_argument("--vary", action="append", default=None,
                        metavar="INSTANCE.NAME=LOW:HIGH",
                        help="range of one parameter, absolute (plant.F_c=2000:3500) or as "
                             "factors of nominal (plant.F_c=x0.7:x1.3); repeatable; default: "
                             "the model-error ranges")
    parser.add_argument("--sampling", choices=sampling.SAMPLINGS, default=None,
                        help="lhs (default) or uniform")
    parser.add_argument("--set", action="append", default=None, metavar="INSTANCE.NAME=VALUE",
                        help="start value fixed for every sample (repeatable)")
    parameters_argument(parser)
    parser.add_argument("--gains", default=None, help="gain set of the law module")
    parser.add_argument("--step", type=float, default=None, help="communication step, s")
    parser.add_argument("--stop-time", type=float, default=None, help="stop time, s")
    parser.add_argument("--coupling", choices=("gauss-seidel", "jacobi"), default=None)
    sensors_argument(parser)
    parser.add_argument("--output-dir", type=Path, default=None,
                        help="folder of the campaign (default results/sweep-SCENARIO-CONTROLLER/)")
    parser.add_argument("--resume", type=Path, default=None, metavar="DIR",
                        help="continue the campaign in DIR: run only the samples without a row "
                             "(refused if its scenario, FMUs or sampling changed)")
    parser.add_argument("--overwrite", action="store_true",
                        help="start again in a folder that holds a campaign")
    parser.add_argument("--fmus", type=Path, default=None, help="folder with the FMUs")
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS",
                        help="run on this Dask scheduler, tls://HOST:PORT (or tcp://); default: "
                             "a local cluster")
    parser.add_argument("--tls-ca-file", type=Path, default=None, metavar="PEM",
                        help="the cluster's CA certificate (tls:// scheduler)")
    parser.add_argument("--tls-cert", type=Path, default=None, metavar="PEM",
                        help="this client's certificate, signed by that CA")
    parser.add_argument("--tls-key", type=Path, default=None, metavar="PEM",
                        help="this client's private key (unless in the certificate file)")
    parser.add_argument("--workers", type=int, default=None,
                        help="local cluster size (default: one process per core)")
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
