"""``agc-cosim identify plant|stand``: fit the cylinder or the roll stand to a machine's
measurements (:mod:`orchestrator.identify`), and ``run`` on a plant experiment (the logs).

``identify plant`` writes into ``--output-dir``: ``<name>.ssv`` (SSP parameter values of the
identified parameters), ``<name>.json`` (every parameter with its interval and verdict, the
nuisances, the fit's figures), ``report.md`` and ``figures/``.
"""
from __future__ import annotations

import math
import sys
import time
from pathlib import Path

from orchestrator import build as builder
from orchestrator.cli.options import start_values
from orchestrator.cli.registry import command
from orchestrator.master.fmi import CosimError


def run_plant(args):
    """``run`` on a plant experiment: the plant FMU alone, the log as CSV (``--output``)."""
    from orchestrator.identify import experiments

    if args.controller or args.mode:
        raise CosimError(f"scenario {args.scenario} drives the plant alone, open loop: run it "
                         "without --controller and --mode")
    start = start_values(args)
    if start.get("controller"):
        raise CosimError("a plant experiment has no controller: --set plant.NAME=VALUE only")
    fmu_dir = builder.ensure_fmus(args.fmus, [builder.PLANT])
    result = experiments.run(fmu_dir, args.scenario, start.get("plant"), args.sensors,
                             args.step, args.stop_time)
    if args.output:
        print(f"wrote {result.write_csv(args.output)}", file=sys.stderr)
    x, p = result["plant.x_m"], result["plant.p_L_m"]
    print(f"{args.scenario}: {len(result)} samples, position {1e3 * x.min():.4g} ... "
          f"{1e3 * x.max():.4g} mm, pressure {1e-6 * p.min():.3g} ... {1e-6 * p.max():.3g} MPa")


@command("identify", "fit the plant (logs of commissioning tests) or the roll stand (kiss test, "
                     "compaction points) to measurements: parameter file, intervals, report")
def _identify(args):
    return {"plant": identify_plant, "stand": identify_stand}[args.target](args)


def noise(args) -> tuple[float, float]:
    """``(sigma_x, sigma_p)`` of one sample: the sensor set's or the options', quantisation as
    ``q / sqrt(12)``."""
    from orchestrator.experiment.loop import sensor_set

    s = {"x_noise": 0.0, "x_quantum": 0.0, "p_L_noise": 0.0, "p_L_quantum": 0.0,
         **sensor_set(args.sensors or "realistic")}
    for key in ("x_noise", "x_quantum", "p_L_noise", "p_L_quantum"):
        if getattr(args, key) is not None:
            s[key] = getattr(args, key)
    sigma_x = math.hypot(s["x_noise"], s["x_quantum"] / math.sqrt(12.0))
    sigma_p = math.hypot(s["p_L_noise"], s["p_L_quantum"] / math.sqrt(12.0))
    if not (sigma_x > 0 and sigma_p > 0):
        raise CosimError("the position and pressure noise must be > 0 (--sensors, --x-noise, "
                         "--p-noise): they weight the residuals")
    return sigma_x, sigma_p


def identify_plant(args):
    from fmu_plant import physics
    from orchestrator.experiment import parameters
    from orchestrator.identify import closed_loop, experiments, logs as logfiles, model, \
        plant, report

    begin = time.perf_counter()
    defaults = {k: getattr(args, k) for k in ("time", "v", "x", "p", "load")
                if getattr(args, k) is not None}
    if args.v_lag:
        defaults["v_lag"] = args.v_lag
    logs = [logfiles.read(spec, defaults) for spec in args.data]
    held_out = [logfiles.read(spec, defaults) for spec in args.validate]
    sets = start_values(args)
    start = {**physics.DEFAULTS, **sets.get("plant", {})}
    bad = [n for n in sets.get("plant", {}) if n not in physics.DEFAULTS]
    if bad:
        raise CosimError(f"--set plant.{bad[0]}: not a parameter of the plant's physics")
    errors = physics.validate_parameters(start)
    if errors:
        raise CosimError("the start values: " + "; ".join(errors))
    names = args.fit or [",".join(experiments.preset([log.experiment for log in logs]))]
    fit_names = plant.parse_fit([n for n in names if n], start)
    if not fit_names:
        raise CosimError("nothing to fit: name the parameters (--fit F_c,F_s,...) or give logs "
                         "of designed experiments (ident-ramps.csv, or PATH:experiment=NAME)")
    sigma_x, sigma_p = noise(args)
    if args.loop_scenario != "none":
        from orchestrator.experiment import scenario as scenarios

        if scenarios.load(args.loop_scenario).kind != "loop":
            raise CosimError(f"--loop-scenario {args.loop_scenario}: not a loop scenario")
    fmu_dir = builder.ensure_fmus(args.fmus, [builder.PLANT] + (
        [builder.CONTROLLERS[c] for c in closed_loop.CONTROLLERS]
        if args.loop_scenario != "none" else []))
    physics_module = model.plant_physics(Path(fmu_dir) / f"{builder.PLANT}.fmu")
    print(f"agc-cosim: fitting {', '.join(fit_names)} to {len(logs)} logs with the "
          f"{physics_module.origin}", file=sys.stderr)
    fitted = plant.identify(physics_module, logs, fit_names, start, sigma_x, sigma_p,
                            args.load_prior, args.jobs, args.max_evaluations)
    out = Path(args.output_dir)
    out.mkdir(parents=True, exist_ok=True)
    r = fitted.result
    identified = r.identified()
    entries = {}
    for name in r.plant:
        i = r.index(name)
        low, high = r.interval(name)
        verdict, why = r.verdict[name]
        entries[name] = {"std": float(r.std[i]), "interval": [float(low), float(high)],
                         "start": float(r.start[i]), "status": verdict,
                         **({"note": why} if why else {})}
    descriptions = {n: f"fitted: {identified[n]:.6g} +- "
                       f"{100 * (r.interval(n)[1] - identified[n]) / abs(identified[n]):.3g} % "
                       "(95 %)" for n in identified}
    files = {}
    if identified:
        files[f"{args.name}.ssv"] = parameters.write_ssv(out / f"{args.name}.ssv", identified,
                                                          args.name, descriptions)
    else:
        print("agc-cosim: warning: no parameter is identified: no .ssv written",
              file=sys.stderr)
    predictions = plant.predict(physics_module, fitted, held_out, args.jobs) if held_out else []
    record = {"logs": [log.name for log in logs], "model": fitted.physics_origin,
              "sigma_x": sigma_x, "sigma_p": sigma_p, "chi2_per_residual": r.chi2 /
              r.n_residuals, "seconds": r.seconds, "simulations": r.evaluations,
              "not_fitted": fitted.dropped, "warnings": fitted.warnings,
              "nuisance": {n: {"value": float(r.value[i]), "std": float(r.std[i])}
                           for i, n in enumerate(r.names) if n not in r.plant},
              "correlation": {"names": r.plant, "matrix": r.correlation[
                  [r.index(n) for n in r.plant]][:, [r.index(n) for n in r.plant]]},
              "held_out": {p["log"].name: {"x_rms": p["x_rms"], "p_rms": p["p_rms"]}
                           for p in predictions}}
    files[f"{args.name}.json"] = parameters.write_json(
        out / f"{args.name}.json", {n: r.value[r.index(n)] for n in r.plant},
        f"{args.name}: identified from {', '.join(log.name for log in logs)}", entries, record)
    loop = None
    if args.loop_scenario != "none":
        loop = closed_loop.compare(fmu_dir, fitted.params, args.loop_scenario)
    path = report.plant_report(fitted, out, predictions, loop, args.loop_scenario, files)
    for line in fitted.warnings:
        print(f"agc-cosim: warning: {line}", file=sys.stderr)
    for name in r.plant:
        i = r.index(name)
        low, high = r.interval(name)
        print(f"{name:18s} {r.value[i]:12.6g}  95 % [{low:.6g}, {high:.6g}]  "
              f"{r.verdict[name][0]}")
    for p in predictions:
        print(f"held out {p['log'].name}: position {p['x_rms'] * 1e6:.3g} um RMS, pressure "
              f"{p['p_rms'] * 1e-3:.3g} kPa RMS")
    print(f"wrote {out}/: {', '.join(files)}, {path.name}, figures/ "
          f"({time.perf_counter() - begin:.1f} s; the fit {r.seconds:.1f} s)", file=sys.stderr)


def _columns(path, names: dict, where: str) -> dict:
    """``{key: column}`` of the CSV ``path`` for ``names`` ({key: column name or None})."""
    from orchestrator.identify.logs import _read_table
    from orchestrator.master.fmi import close_matches

    header, data = _read_table(Path(path), where)
    out = {}
    for key, column in names.items():
        if column is None:
            continue
        if column not in header:
            raise CosimError(f"{where}: no column {column!r}{close_matches(column, header)}; "
                             f"its columns: {', '.join(header[:12])}")
        out[key] = data[:, header.index(column)]
    return out


def identify_stand(args):
    from fmu_plant import stand as stand_model
    from orchestrator.identify import report, stand
    from orchestrator.mill import coil

    from orchestrator.experiment.checks import parse_set

    start = {**stand_model.DEFAULTS, **coil.electrode(args.electrode)}
    for name, value in parse_set(args.set, instances=("stand",)).get("stand", {}).items():
        if name not in start:
            raise CosimError(f"--set stand.{name}: not a parameter of the stand")
        start[name] = value
    errors = stand_model.validate_parameters(start)
    if errors:
        raise CosimError("the stand's start values: " + "; ".join(errors))
    out = Path(args.output_dir)
    out.mkdir(parents=True, exist_ok=True)
    if bool(args.kiss) == bool(args.points):
        raise CosimError("identify stand needs one of --kiss LOG (the mill modulus) or "
                         "--points CSV (the compaction law)")
    if args.kiss:
        cols = _columns(args.kiss, {"x": args.x_column, "F": args.force_column},
                        f"kiss test {args.kiss}")
        fitted = stand.kiss(cols["x"], cols["F"], args.force_noise, start, args.min_force)
    else:
        names = {"q": args.q_column, "F": args.force_column if args.q_column is None else None,
                 "eps": args.eps_column, "h": args.h_column, "h_gap": args.h_gap_column}
        cols = _columns(args.points, names, f"points {args.points}")
        q = cols.pop("q") if "q" in cols else cols.pop("F") / start["width"]
        measured = {k: v for k, v in cols.items() if k in ("eps", "h", "h_gap")}
        noise_of = {"eps": args.eps_noise, "h": args.h_noise, "h_gap": args.h_noise}
        fit = [n for item in (args.fit or ["eps_min,gamma_c"]) for n in item.split(",") if n]
        fitted = stand.compaction(q, measured, {k: noise_of[k] for k in measured}, start, fit)
    import json

    record = {"kind": "parameters", "component": "stand",
              "parameters": {n: {"value": float(fitted.result.value[i]),
                                 "std": float(fitted.result.std[i]),
                                 "status": fitted.result.verdict[n][0]}
                             for i, n in enumerate(fitted.result.names)},
              "warnings": fitted.result.warnings}
    (out / f"{args.name}.json").write_text(json.dumps(record, indent=1) + "\n")
    path = report.stand_report(fitted, out, {f"{args.name}.json": out / f"{args.name}.json"})
    for line in fitted.result.warnings:
        print(f"agc-cosim: warning: {line}", file=sys.stderr)
    r = fitted.result
    for i, name in enumerate(r.names):
        low, high = r.interval(name)
        print(f"{name:12s} {r.value[i]:12.6g}  95 % [{low:.6g}, {high:.6g}]  {r.verdict[name][0]}")
    print(f"wrote {path.parent}/: {args.name}.json, report.md, figures/", file=sys.stderr)


@_identify.configure
def _arguments(parser):
    from orchestrator.mill import coil

    sub = parser.add_subparsers(dest="target", required=True, metavar="WHAT")
    p = sub.add_parser("plant", help="the cylinder from logs of commissioning tests",
                       description="Fit the cylinder's parameters to logged drive voltage, "
                       "position and pressure (output-error least squares on the plant FMU's "
                       "own physics).")
    p.add_argument("--data", action="append", required=True, metavar="LOG[:KEY=VALUE,...]",
                   help="a CSV log (repeatable); per-log keys: experiment, time, v, x, p, load, "
                        "v_lag, start, stop")
    p.add_argument("--fit", action="append", default=[], metavar="NAME[=LOW:HIGH],...",
                   help="parameters to fit, with bounds (absolute or xF of the start); default: "
                        "what the logs' designed experiments excite")
    p.add_argument("--validate", action="append", default=[], metavar="LOG[:KEY=VALUE,...]",
                   help="a held-out log the fitted plant must predict (repeatable)")
    for key, default in (("time", "time"), ("v", "plant.v"), ("x", "plant.x_m"),
                         ("p", "plant.p_L_m"), ("load", "plant.F_load")):
        p.add_argument(f"--{key}", default=None, metavar="COLUMN",
                       help=f"the {key} column of every log (default {default})")
    p.add_argument("--v-lag", type=int, default=0, metavar="ROWS",
                   help="rows by which the command column lags the sample it is applied from "
                        "(1 for controller.v in the master's CSV of a Gauss-Seidel loop)")
    p.add_argument("--sensors", default=None, metavar="SET",
                   help="the noise of the logs' sensors as a sensor set (default realistic)")
    for key, unit in (("x_noise", "m"), ("x_quantum", "m"), ("p_L_noise", "Pa"),
                      ("p_L_quantum", "Pa")):
        p.add_argument(f"--{key.replace('_', '-').replace('p-L', 'p')}", dest=key, type=float,
                       default=None, help=f"{key} of the logs' sensors [{unit}] (overrides "
                                          "--sensors)")
    p.add_argument("--load-prior", type=float, default=None, metavar="N",
                   help="standard deviation of the load column's bias [N]: a prior on each "
                        "loaded log's force offset (default: no prior)")
    p.add_argument("--set", action="append", default=[], metavar="plant.NAME=VALUE",
                   help="start (or fixed) value of a plant parameter")
    p.add_argument("--parameters", type=Path, default=None, metavar="FILE",
                   help="start (or fixed) values from an .ssv or .json file; --set wins")
    p.add_argument("--fmus", type=Path, default=None, help="folder with AgcPlant.fmu")
    p.add_argument("--jobs", type=int, default=2, help="simulations in parallel (default 2)")
    p.add_argument("--max-evaluations", type=int, default=60)
    p.add_argument("--loop-scenario", default="load-step",
                   help="loop scenario run on the nominal and the fitted plant ('none': skip)")
    p.add_argument("--name", default="identified-plant", help="name of the parameter files")
    p.add_argument("--output-dir", type=Path, default=Path("results/identify-plant"))

    s = sub.add_parser("stand", help="the mill modulus (kiss test) or the compaction law "
                                     "(line load and porosity or thickness points)")
    s.add_argument("--kiss", default=None, metavar="CSV", help="kiss test: position and force")
    s.add_argument("--points", default=None, metavar="CSV",
                   help="compaction points: line load (or force) and porosity and/or thickness")
    s.add_argument("--x-column", default="plant.x", help="kiss test: the position column [m]")
    s.add_argument("--force-column", default="stand.F", help="the roll force column [N]")
    s.add_argument("--force-noise", type=float, default=1e3, help="force noise of a point [N]")
    s.add_argument("--min-force", type=float, default=0.0,
                   help="kiss test: leave out points below this force [N] (the bend of a real "
                        "kiss curve)")
    s.add_argument("--q-column", default=None, help="the line load column [N/m] (else force / "
                                                    "width)")
    s.add_argument("--eps-column", default=None, help="the exit porosity column [1]")
    s.add_argument("--h-column", default=None, help="the exit thickness column [m]")
    s.add_argument("--h-gap-column", default=None, help="the thickness in the gap column [m]")
    s.add_argument("--eps-noise", type=float, default=0.005, help="porosity noise [1]")
    s.add_argument("--h-noise", type=float, default=0.5e-6, help="thickness noise [m]")
    s.add_argument("--fit", action="append", default=[], metavar="NAME,...",
                   help="compaction parameters to fit: eps_min, gamma_c (default), eps_0, "
                        "springback")
    s.add_argument("--electrode", default="graphite", metavar="NAME|FILE.json",
                   help="the strip's other values (foil, coating, sides): a shipped electrode "
                        f"({', '.join(coil.electrode_names())}) or a user's file")
    s.add_argument("--set", action="append", default=[], metavar="stand.NAME=VALUE")
    s.add_argument("--name", default="identified-stand")
    s.add_argument("--output-dir", type=Path, default=Path("results/identify-stand"))
