"""The studies' subcommands: ``sweep`` (:mod:`orchestrator.studies.sweep`; a coil's:
:mod:`orchestrator.studies.sweep_coil`) and ``report`` (:mod:`orchestrator.studies.report`)."""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from orchestrator import build as builder
from orchestrator.cli.loop import ensure_fmus
from orchestrator.cli.mill import prepare
from orchestrator.cli.options import parameters_argument, sensors_argument
from orchestrator.cli.registry import command, warn_once
from orchestrator.experiment import scenario as scenarios
from orchestrator.experiment.checks import parse_set
from orchestrator.experiment.loop import sensor_set
from orchestrator.master.fmi import CosimError
from orchestrator.mill import coil as coils
from orchestrator.studies import report, sampling, sweep, sweep_coil, sweep_report
from orchestrator.studies.sweep_cluster import Tls, plain_text_warning


#: the options that say what a campaign is (the rest say where and how it runs)
_WHAT = ("scenario", "mode", "controller", "samples", "seed", "vary", "sampling", "set",
         "sensors", "gains", "step", "stop_time", "coupling")


def _given(args) -> dict:
    given = {name: getattr(args, name) for name in _WHAT if getattr(args, name) is not None}
    if "sampling" in given:
        given["method"] = given.pop("sampling")
    return given


def _kind(args) -> str:
    """The kind of campaign the command starts or continues: ``loop`` or ``coil``."""
    if args.resume:
        if args.output_dir is not None and args.output_dir != args.resume:
            raise CosimError("--resume DIR is the campaign's folder: leave out --output-dir")
        return sweep.read_manifest(args.resume).get("kind")
    if args.scenario is None:
        return sweep.KIND
    return scenarios.kind_of(scenarios.find(args.scenario))


def _sweep_arguments(args) -> dict:
    """The arguments of :func:`orchestrator.studies.sweep.campaign` from the command line; with
    ``--resume``, what the campaign recorded, overridden by any option given again (which the
    resume then refuses if it changes the campaign)."""
    given = _given(args)
    if "mode" in given:
        raise CosimError(f"--mode is for a coil scenario, not "
                         f"{given.get('scenario') or args.resume} (a loop)")
    if args.resume:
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


def _coil_arguments(args) -> tuple[dict, Path]:
    """The arguments of :func:`orchestrator.studies.sweep_coil.campaign` and the FMU folder,
    every option checked as ``agc-cosim run`` checks it on a coil
    (:func:`orchestrator.cli.mill.prepare`), before any cluster starts; with ``--resume``, what
    the campaign recorded, overridden by any option given again."""
    given = _given(args)
    if "scenario" in given:
        given["coil"] = given.pop("scenario")
    if args.resume:
        chosen = {**sweep_coil.recorded(args.resume), **given}
    else:
        missing = [f"--{option}" for option, name in (("scenario", "coil"),
                                                      ("samples", "samples"))
                   if name not in given]
        if missing:
            raise CosimError(f"a new campaign needs {', '.join(missing)} (or --resume DIR to "
                             "continue one)")
        chosen = {"mode": "monitor", "controller": "adaptive", "seed": 0, "vary": [],
                  "method": "lhs", "coupling": "gauss-seidel", "fixed": {}, **given}
    if "set" in chosen:
        chosen["fixed"] = parse_set(chosen.pop("set"), coils.INSTANCES)
    if getattr(args, "parameters", None):   # the fitted cylinder beneath --set
        from orchestrator.experiment.parameters import with_parameters

        nominal = chosen["controller"] if getattr(args, "controller_nominal", False) else None
        chosen["fixed"] = with_parameters(chosen["fixed"], args.parameters, nominal)
    texts = [f"{instance}.{name}={value!r}" for instance, values in chosen["fixed"].items()
             for name, value in values.items()]
    _, _, fmu_dir = prepare(argparse.Namespace(
        scenario=chosen["coil"], step=chosen.get("step"), stop_time=chosen.get("stop_time"),
        sensors=chosen.get("sensors"), controller=chosen["controller"], set=texts,
        gains=chosen.get("gains"), fmus=args.fmus), (chosen["mode"],))
    return chosen, fmu_dir


@command("sweep", "Monte-Carlo robustness campaign: N plant parameter sets of the loop, or of "
                  "the mill and the coil, on Dask")
def _sweep(args):
    kind = _kind(args)
    if kind == sweep_coil.KIND:
        chosen, fmu_dir = _coil_arguments(args)
        default = f"sweep-{Path(chosen['coil']).stem}-{chosen['mode']}"
        run, headline = sweep_coil.campaign, sweep_coil.headline
    else:
        chosen = _sweep_arguments(args)
        default = f"sweep-{chosen['scenario']}-{chosen['controller']}"
        run, headline = sweep.campaign, sweep_report.headline
    if chosen["samples"] < 1:
        raise CosimError(f"--samples {chosen['samples']}: a campaign needs at least one sample")
    if kind != sweep_coil.KIND:
        fmu_dir = ensure_fmus(args.fmus, [chosen["controller"]])
    out = Path(args.resume or args.output_dir or Path("results") / default)
    tls = Tls(args.tls_ca_file, args.tls_cert, args.tls_key)
    if args.scheduler:
        warn_once(plain_text_warning(args.scheduler))
    elif tls.given():
        raise CosimError("--tls-ca-file, --tls-cert and --tls-key are for a tls:// --scheduler")
    try:
        summary = run(**chosen, fmu_dir=fmu_dir, output_dir=out, scheduler=args.scheduler,
                      tls=tls, workers=args.workers, plots=not args.no_plots,
                      resume=bool(args.resume), overwrite=args.overwrite)
    except KeyboardInterrupt:
        print(f"agc-cosim: interrupted; the finished samples are in {out}/: continue with "
              f"agc-cosim sweep --resume {out}", file=sys.stderr)
        return 130
    print(headline(summary))
    figures = summary.get("figures", [])
    print(f"wrote {out}/: samples.csv, samples.parquet, summary.md, summary.json"
          + (f", {len(figures)} figures ({', '.join(figures)})" if figures else ", no figures"),
          file=sys.stderr)


@_sweep.configure
def _(parser):
    parser.add_argument("--scenario", default=None,
                        help="scenario name (see 'scenarios'): a loop scenario, or a coil")
    parser.add_argument("--mode", default=None, choices=tuple(coils.MODES),
                        help="with a coil: the mode of the stand (default monitor)")
    parser.add_argument("--controller", default=None, choices=tuple(builder.CONTROLLERS),
                        help="the position controller (a coil: of the stand's fixed-gap modes, "
                             "adaptive by default, or pid)")
    parser.add_argument("--samples", type=int, default=None, help="number of parameter sets")
    parser.add_argument("--seed", type=int, default=None, help="seed of the draws (default 0)")
    parser.add_argument("--vary", action="append", default=None,
                        metavar="INSTANCE.NAME=LOW:HIGH",
                        help="range of one parameter, absolute (plant.F_c=2000:3500) or as "
                             "factors of nominal (plant.F_c=x0.7:x1.3, stand.M=x0.8:x1.2); "
                             "repeatable; default: the model-error ranges (a coil: and the "
                             "mill's spread)")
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
                        help="folder of the campaign (default results/sweep-SCENARIO-CONTROLLER/; "
                             "a coil: results/sweep-COIL-MODE/)")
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
