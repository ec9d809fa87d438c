"""The report of a fit: Markdown with its figures, every number from the fit it describes.

A plant fit's report (:func:`plant_report`) has, in this order: what was fitted to what, the
warnings (every parameter the data cannot determine or separate, every log the model does not
follow), the parameters with their 95 % intervals and verdicts, each log's nuisances, the
correlation matrix, a figure per log (measured and fitted position and pressure, residuals),
the held-out logs predicted by the fitted plant and the closed loop on the nominal and the
fitted plant. A stand calibration's (:func:`stand_report`) the same for its points.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from orchestrator.identify.fit import Z95  # noqa: E402


def _unit(name: str) -> str:
    from orchestrator.experiment.parameters import plant_specs

    specs = plant_specs()
    if name in specs:
        return specs[name].unit
    from fmu_plant import stand

    return {s.name: s.unit for s in stand.PARAMETERS}.get(name, "")


def parameter_table(result, truth: dict | None = None) -> list[str]:
    """Markdown rows: each fitted parameter, start, fit, std, 95 % interval, verdict."""
    head = "| parameter | unit | start | fitted | std | 95 % interval | +- [%] | verdict |"
    rows = [head + (" true |" if truth else ""),
            "|---" * (8 + bool(truth)) + "|"]
    for name in result.plant:
        i = result.index(name)
        value, std = result.value[i], result.std[i]
        low, high = value - Z95 * std, value + Z95 * std
        rel = 100 * Z95 * std / abs(value) if value else float("inf")
        verdict, why = result.verdict.get(name, ("", ""))
        cell = verdict if not why else f"{verdict}: {why}"
        row = (f"| `{name}` | {_unit(name)} | {result.start[i]:.6g} | {value:.6g} | "
               f"{std:.3g} | [{low:.6g}, {high:.6g}] | {rel:.3g} | {cell} |")
        if truth:
            row += f" {truth.get(name, float('nan')):.6g} |"
        rows.append(row)
    return rows


def correlation_table(result, names) -> list[str]:
    idx = [result.index(n) for n in names]
    rows = ["| | " + " | ".join(f"`{n}`" for n in names) + " |",
            "|---" * (len(names) + 1) + "|"]
    for a in idx:
        cells = []
        for b in idx:
            rho = result.correlation[a, b]
            text = "-" if not np.isfinite(rho) else f"{rho:+.2f}"
            cells.append(f"**{text}**" if a != b and np.isfinite(rho) and abs(rho) > 0.95
                         else text)
        rows.append(f"| `{result.names[a]}` | " + " | ".join(cells) + " |")
    return rows


def _figure_log(log, sim, path: Path, title: str) -> Path:
    x, p = sim
    t = log.t
    fig, axes = plt.subplots(4, 1, sharex=True, figsize=(8, 9), constrained_layout=True)
    axes[0].plot(t, 1e3 * log.x, color="0.6", lw=0.8, label="measured")
    axes[0].plot(t, 1e3 * x, "C3", lw=1, label="fitted model")
    axes[0].set_ylabel("position [mm]")
    axes[1].plot(t, 1e6 * (log.x - x), "C0", lw=0.5)
    axes[1].set_ylabel("residual [um]")
    axes[2].plot(t, 1e-6 * log.p, color="0.6", lw=0.5, label="measured")
    axes[2].plot(t, 1e-6 * p, "C3", lw=1, label="fitted model")
    axes[2].set_ylabel("pressure [MPa]")
    axes[3].plot(t, 1e-3 * (log.p - p), "C0", lw=0.5)
    axes[3].set_ylabel("residual [kPa]")
    axes[3].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize="small")
    axes[0].set_title(title)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def _figure_correlation(result, names, path: Path) -> Path:
    idx = [result.index(n) for n in names]
    corr = result.correlation[np.ix_(idx, idx)]
    fig, ax = plt.subplots(figsize=(1.0 + 0.5 * len(names), 0.6 + 0.5 * len(names)),
                           constrained_layout=True)
    image = ax.imshow(np.nan_to_num(corr), vmin=-1, vmax=1, cmap="RdBu_r")
    ax.set_xticks(range(len(names)), names, rotation=90)
    ax.set_yticks(range(len(names)), names)
    fig.colorbar(image, ax=ax, label="correlation")
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def _figure_loop(runs: dict, path: Path, title: str) -> Path:
    fig, (ax_e, ax_v) = plt.subplots(2, 1, sharex=True, figsize=(8, 6), constrained_layout=True)
    for (controller, label), (result, _) in runs.items():
        style = "-" if label == "fitted" else "--"
        colour = "C3" if controller == "adaptive" else "C2"
        e = result["plant.x"] - result["controller.x_d"]
        ax_e.plot(result.time, 1e6 * e, style, color=colour, lw=1,
                  label=f"{controller}, {label} plant")
        ax_v.plot(result.time, result["controller.v"], style, color=colour, lw=0.8)
    ax_e.set_ylabel("error x - x_d [um]")
    ax_v.set_ylabel("drive v [V]")
    ax_v.set_xlabel("time [s]")
    for ax in (ax_e, ax_v):
        ax.grid(True, alpha=0.3)
    ax_e.legend(fontsize="small")
    ax_e.set_title(title)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def plant_report(fitted, out: Path, predictions=(), loop=None, loop_scenario: str = "",
                 files: dict | None = None, truth: dict | None = None) -> Path:
    """Write ``out/report.md`` and its figures for the :class:`.plant.PlantFit` ``fitted``;
    the report's path. ``predictions`` from :func:`.plant.predict`, ``loop`` from
    :func:`.closed_loop.compare`, ``files`` {what: path} written beside it."""
    out = Path(out)
    figures = out / "figures"
    figures.mkdir(parents=True, exist_ok=True)
    r = fitted.result
    lines = ["# Plant identification", "",
             f"Fitted {len(r.plant)} plant parameter{'s' if len(r.plant) != 1 else ''} to "
             f"{len(fitted.logs)} log{'s' if len(fitted.logs) != 1 else ''} "
             f"({sum(log.duration for log in fitted.logs):.1f} s of data, "
             f"{sum(len(log) for log in fitted.logs)} samples) by output-error least squares "
             f"(SciPy `least_squares`, trust-region reflective, bounded): the model is the "
             f"{fitted.physics_origin}, simulated with each log's command and load. Residuals "
             f"weighted by the noise of one sample: position {fitted.sigma_x * 1e6:.3g} um, "
             f"pressure {fitted.sigma_p * 1e-3:.3g} kPa.", "",
             f"{r.evaluations} simulations of a log, {r.iterations} evaluations of the "
             f"residuals, {r.seconds:.1f} s; chi^2 per residual {r.chi2 / r.n_residuals:.4g} "
             f"({r.message})", ""]
    if files:
        lines += ["Written: " + ", ".join(f"[{k}]({Path(v).name})" for k, v in files.items()),
                  ""]
    lines += ["## Warnings", ""]
    lines += [f"- {w}" for w in fitted.warnings] or ["- none"]
    lines += ["", "## Parameters", "",
              "Intervals from the Jacobian at the solution (the inverse Fisher information, "
              "the Cramer-Rao bound of these experiments), widened when chi^2 per residual "
              "exceeds 1.", ""]
    lines += parameter_table(r, truth)
    if fitted.dropped:
        lines += ["", "Not fitted (the logs do not excite them; start values kept):", ""]
        lines += [f"- `{n}`: {why}" for n, why in fitted.dropped.items()]
    lines += ["", "## Each log's own unknowns", "",
              "| log | experiment | duration [s] | x0 [um] | f0 [N] | F0 [N] | residual x [um] "
              "| residual p [kPa] |", "|---|---|---|---|---|---|---|---|"]
    for log in fitted.logs:
        cells = []
        for kind, factor in (("x0", 1e6), ("f0", 1.0), ("F0", 1.0)):
            name = f"{log.name}.{kind}"
            if name in r.names:
                i = r.index(name)
                cells.append(f"{r.value[i] * factor:.4g} +- {Z95 * r.std[i] * factor:.2g}")
            else:
                cells.append("-")
        x_rms, p_rms = r.residual_rms.get(log.name, (np.nan, np.nan))
        lines.append(f"| {log.name} | {log.experiment or '-'} | {log.duration:.3g} | "
                     + " | ".join(cells) + f" | {x_rms * 1e6:.3g} | {p_rms * 1e-3:.3g} |")
    names = r.plant
    if len(names) > 1:
        figure = _figure_correlation(r, names, figures / "correlation.png")
        lines += ["", "## Correlations", "", f"![correlations]({figure.relative_to(out)})", ""]
        lines += correlation_table(r, names)
    lines += ["", "## Measured and fitted", ""]
    for log, sim in zip(fitted.logs, fitted.simulations):
        path = _figure_log(log, sim, figures / f"{log.name}.png", f"{log.name}: measured and "
                           "fitted")
        lines += [f"![{log.name}]({path.relative_to(out)})", ""]
    if predictions:
        lines += ["## Held-out logs predicted by the fitted plant", "",
                  "Simulated with the fitted parameters; only each log's initial position and "
                  "friction fitted.", "", "| log | duration [s] | position RMS [um] | pressure "
                  "RMS [kPa] |", "|---|---|---|---|"]
        for item in predictions:
            log = item["log"]
            lines.append(f"| {log.name} | {log.duration:.3g} | {item['x_rms'] * 1e6:.3g} | "
                         f"{item['p_rms'] * 1e-3:.3g} |")
            path = _figure_log(log, (item["x"], item["p"]), figures / f"held-out-{log.name}.png",
                               f"{log.name} (held out): measured and predicted")
            lines += ["", f"![{log.name}]({path.relative_to(out)})", ""]
    if loop:
        lines += loop_section(loop, loop_scenario, figures, out)
    path = out / "report.md"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def loop_section(loop: dict, scenario: str, figures: Path, out: Path) -> list[str]:
    from orchestrator.experiment import metrics

    lines = ["## The closed loop on the nominal and on the fitted plant", "",
             f"`{scenario}` through the FMUs in the project's master (realistic sensors); the "
             "controllers keep their nominal model of the plant.", ""]
    table = {f"{c}, {label} plant": m for (c, label), (_, m) in loop.items()}
    lines += metrics.to_markdown(table).splitlines()
    path = _figure_loop(loop, figures / "closed-loop.png", f"{scenario}: nominal and fitted plant")
    return lines + ["", f"![closed loop]({path.relative_to(out)})", ""]


def stand_report(fitted, out: Path, files: dict | None = None) -> Path:
    """Write ``out/report.md`` and its figure for a :class:`.stand.StandFit`."""
    out = Path(out)
    figures = out / "figures"
    figures.mkdir(parents=True, exist_ok=True)
    r = fitted.result
    title = "Mill modulus from a kiss test" if fitted.what == "kiss" else \
        "Compaction law (Meyer et al. 2017)"
    lines = [f"# {title}", "", f"{len(next(iter(fitted.points.values())))} points; chi^2 per "
             f"residual {r.chi2 / r.n_residuals:.4g} ({r.message})", ""]
    if files:
        lines += ["Written: " + ", ".join(f"[{k}]({Path(v).name})" for k, v in files.items()),
                  ""]
    lines += ["## Warnings", ""] + ([f"- {w}" for w in r.warnings] or ["- none"])
    lines += ["", "## Parameters", ""] + parameter_table(r)
    if len(r.names) > 1:
        lines += [""] + correlation_table(r, r.names)
    fig, ax = plt.subplots(figsize=(7, 4.5), constrained_layout=True)
    if fitted.what == "kiss":
        x, F = fitted.points["x"], fitted.points["F"]
        order = np.argsort(x)
        ax.plot(1e3 * x, 1e-6 * F, ".", color="0.5", label="measured")
        ax.plot(1e3 * x[order], 1e-6 * fitted.model["F"][order], "C3", label="fitted")
        ax.set_xlabel("piston position [mm]")
        ax.set_ylabel("force [MN]")
    else:
        q = fitted.points["q"]
        order = np.argsort(q)
        for k, (key, factor, unit) in enumerate((("eps", 100, "%"), ("h", 1e6, "um"),
                                                 ("h_gap", 1e6, "um"))):
            if key in fitted.points:
                ax.plot(1e-3 * q, factor * fitted.points[key], "o", color=f"C{k}",
                        label=f"{key} measured [{unit}]")
                ax.plot(1e-3 * q[order], factor * fitted.model[key][order], "-",
                        color=f"C{k}", label=f"{key} fitted")
        ax.set_xlabel("line load q [N/mm]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small")
    path = fig_path = figures / f"{fitted.what}.png"
    fig.savefig(fig_path, dpi=100)
    plt.close(fig)
    lines += ["", f"![{fitted.what}]({path.relative_to(out)})", ""]
    report = out / "report.md"
    report.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return report
