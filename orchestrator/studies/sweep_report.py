"""The outputs of a sweep of the loop (:mod:`orchestrator.studies.sweep`): the summary
(percentiles, target fraction, failures, worst samples as command lines) and the plots; and
the parts every kind of campaign shares (:class:`Columns`, :func:`percentiles`,
:func:`failures`, :func:`rank_correlations`, the Markdown tables, :func:`scatter`), which the
coil's campaign (:mod:`orchestrator.studies.sweep_coil`) uses too.

Functions of the rows (``{"sample": 3, "plant.F_c": 2712.5, "status": "ok", ...}``), given as
a list of dicts or as the campaign's ``pyarrow.Table``: they do not care which worker ran a
sample or in which order the rows completed.
"""
from __future__ import annotations

import json
import math
import re
import shlex
from collections import defaultdict
from pathlib import Path

import numpy as np

QUANTILES = (0.0, 0.05, 0.25, 0.5, 0.75, 0.95, 1.0)
WORST = 5


class Columns:
    """The columns of a sweep's rows, given as a list of row dicts or as the campaign's
    ``pyarrow.Table``: numeric columns as float arrays (missing: NaN), whole rows only for the
    few that the summary names (worst samples, examples of failures)."""

    def __init__(self, table):
        self.table = table
        self.n = len(table) if isinstance(table, list) else table.num_rows
        self._cache: dict = {}

    def values(self, name) -> np.ndarray:
        """Column ``name`` as a numpy array of objects (a list) or of its Arrow type."""
        if name not in self._cache:
            if isinstance(self.table, list):
                column = np.empty(self.n, dtype=object)
                column[:] = [r.get(name) for r in self.table]
            elif name in self.table.column_names:
                column = self.table[name].to_numpy(zero_copy_only=False)
            else:
                column = np.full(self.n, None, dtype=object)
            self._cache[name] = column
        return self._cache[name]

    def floats(self, name, bools: bool = False) -> np.ndarray:
        """Column ``name`` as floats: a missing value or a text is NaN, and so is a boolean
        unless ``bools`` (then 1.0 or 0.0)."""
        column = self.values(name)
        if column.dtype.kind == "f":
            return column
        if column.dtype.kind == "b":
            return column.astype(float) if bools else np.full(len(column), math.nan)
        return np.array([float(v) if isinstance(v, (int, float, np.number)) and (
            bools or not isinstance(v, (bool, np.bool_))) else math.nan for v in column],
            dtype=float)

    def flags(self, name) -> np.ndarray:
        """Column ``name`` as booleans (missing: False)."""
        return np.array([bool(v) if v is not None else False for v in self.values(name)],
                        dtype=bool)

    def rows(self, indices) -> list[dict]:
        indices = [int(i) for i in indices]
        if isinstance(self.table, list):
            return [self.table[i] for i in indices]
        import pyarrow as pa

        return self.table.take(pa.array(indices, type=pa.int64())).to_pylist()


# ---- summary ------------------------------------------------------------------------------------
def percentiles(values: np.ndarray) -> dict:
    """Nearest-rank quantiles (observed values, so an ``inf`` settle time stays ``inf``)."""
    if not values.size:
        return {}
    q = np.quantile(values, QUANTILES, method="inverted_cdf")
    return {f"p{round(100 * p)}": float(v) for p, v in zip(QUANTILES, q)}


def command_line(row: dict, parameters, info: dict) -> str:
    """The ``agc-cosim run`` line that reproduces ``row`` (quoted for a POSIX shell)."""
    words = ["agc-cosim", "run", "--scenario", info["scenario"], "--controller", info["controller"]]
    return shlex.join(words + run_options(row, parameters, info, gains=True))


def run_options(row: dict, parameters, info: dict, gains: bool) -> list[str]:
    """The options of ``agc-cosim run`` after its scenario that reproduce ``row``: the gains
    (when ``gains``: a run with a position controller), step, stop time and coupling where they
    are not the defaults, the fixed values, then the sample's own (which win over fixed ones)."""
    words = []
    if gains and info.get("gains"):
        words += ["--gains", info["gains"]]
    if info.get("sensors"):
        words += ["--sensors", info["sensors"]]
    if info.get("step") is not None:
        words += ["--step", repr(info["step"])]
    if info.get("stop_time") is not None:
        words += ["--stop-time", repr(info["stop_time"])]
    if info.get("coupling", "gauss-seidel") != "gauss-seidel":
        words += ["--coupling", info["coupling"]]
    for instance, values in (info.get("fixed") or {}).items():
        for name, value in values.items():
            if f"{instance}.{name}" not in parameters:
                words += ["--set", f"{instance}.{name}={value!r}"]
    for name in parameters:
        words += ["--set", f"{name}={float(row[name])!r}"]
    return words


def failures(cols: Columns, parameters, info: dict, command=command_line) -> list[dict]:
    """The failed samples grouped by their reason (its numbers blanked), the most frequent
    first: count, up to 20 sample numbers, an example's reason and ``command(row,
    parameters, info)``, its command line."""
    failed_at = np.flatnonzero(cols.values("status") != "ok")
    samples = cols.values("sample")
    reasons = defaultdict(list)
    for i, reason in zip(failed_at, cols.values("reason")[failed_at]):
        reasons[re.sub(r"[-+]?\d[\d.eE+-]*", "#", str(reason or ""))].append(i)
    groups = sorted(reasons.items(), key=lambda kv: -len(kv[1]))
    examples = cols.rows([ids[0] for _, ids in groups])
    return [{"reason": key, "count": len(ids), "samples": [int(samples[i]) for i in ids[:20]],
             "example": example["reason"], "command": command(example, parameters, info)}
            for (key, ids), example in zip(groups, examples)]


def summarise(table, parameters, metrics, info: dict) -> dict:
    """The summary of a sweep: counts, percentiles, target fraction, failures, worst samples."""
    cols = Columns(table)
    ok = cols.values("status") == "ok"
    ok_at, failed_at = np.flatnonzero(ok), np.flatnonzero(~ok)
    meets = int(np.sum(cols.flags("meets_targets") & ok))
    # the worst first: missed targets, then the latest settle time, then the largest peak |e|
    settle = np.nan_to_num(cols.floats("settle_time_s")[ok_at], nan=math.inf)
    peak = np.nan_to_num(cols.floats("peak_abs_e_m")[ok_at], nan=math.inf)
    order = np.lexsort((-peak, -settle, cols.flags("meets_targets")[ok_at]))
    worst = cols.rows(ok_at[order[:WORST]])
    numeric = [m for m in metrics if m not in ("limit_cycle", "meets_targets")]
    n = cols.n
    return {
        **info,
        "finished": n, "ok": len(ok_at), "failed": len(failed_at),
        "meets_targets": meets,
        "fraction_meeting_targets": meets / n if n else math.nan,
        "fraction_meeting_targets_of_ok": meets / len(ok_at) if len(ok_at) else math.nan,
        "limit_cycles": int(np.sum(cols.flags("limit_cycle") & ok)),
        "percentiles": {m: percentiles(finite_or_inf(cols.floats(m)[ok_at])) for m in numeric},
        "failures": failures(cols, parameters, info),
        "worst": [{"sample": r["sample"], **{p: r[p] for p in parameters},
                   **{m: r.get(m) for m in metrics}, "command": command_line(r, parameters, info)}
                  for r in worst],
    }


def finite_or_inf(values: np.ndarray) -> np.ndarray:
    """``values`` without their NaNs (a missing metric), infinities kept."""
    return values[~np.isnan(values)]


def rank_correlations(cols: Columns, rows: np.ndarray, parameters, metric: str) -> dict:
    """Spearman's rank correlation of ``metric`` with each parameter over ``rows``, the
    strongest first (a parameter or a metric that does not vary left out): which spread drives
    the figure, whatever the shape of the dependence, as long as it is monotonic."""
    from scipy.stats import spearmanr

    y = cols.floats(metric)[rows]
    keep = np.isfinite(y)
    if keep.sum() < 3 or np.ptp(y[keep]) == 0:
        return {}
    out = {}
    for name in parameters:
        x = cols.floats(name)[rows][keep]
        if np.ptp(x) > 0:
            out[name] = float(spearmanr(x, y[keep]).statistic)
    return dict(sorted(out.items(), key=lambda kv: -abs(kv[1])))


def headline(summary: dict) -> str:
    text = (f"{summary['finished']} of {summary['samples']} samples finished: "
            f"{summary['ok']} ran, {summary['failed']} failed; {summary['meets_targets']} meet "
            f"the targets (|e| < 1 um by {summary['settle_by_s']:g} s, no limit cycle): "
            f"{100 * summary['fraction_meeting_targets']:.1f} % of all")
    if summary.get("resumed_with"):
        text += (f" ({summary['resumed_with']} from before the resume, "
                 f"{summary.get('ran_now', 0)} now)")
    return text + (" (interrupted)" if summary.get("interrupted") else "")


def _json_value(v):
    if isinstance(v, float) and not math.isfinite(v):
        return None if math.isnan(v) else ("never" if v > 0 else "-inf")
    if isinstance(v, dict):
        return {k: _json_value(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_json_value(x) for x in v]
    return v


def percentile_lines(table: dict) -> list[str]:
    """The Markdown table of ``{metric: percentiles(...)}``, one row a metric."""
    lines = ["| metric | " + " | ".join(f"p{round(100 * q)}" for q in QUANTILES) + " |",
             "|---|" + "---|" * len(QUANTILES)]
    for name, p in table.items():
        lines.append(f"| {name} | " + " | ".join(f"{v:.4g}" for v in p.values()) + " |")
    return lines


def failure_lines(groups: list[dict]) -> list[str]:
    """The Markdown section of :func:`failures` (none without failures)."""
    lines = ["", "## Failures", ""] if groups else []
    for f in groups:
        lines += [f"- {f['count']} x {f['example']} (samples {f['samples']}):",
                  f"  `{f['command']}`"]
    return lines


def correlation_lines(table: dict, n: int) -> list[str]:
    """The Markdown section of ``{metric: rank_correlations(...)}`` over ``n`` samples, the
    parameters in the order of their effect on the first metric."""
    order = list(next(iter(table.values()), {}))
    if not order:
        return []
    noise = 2.0 / math.sqrt(n)
    lines = ["", "## What drives the spread", "",
             f"Spearman's rank correlation of each figure with each parameter over the {n} "
             f"samples that ran (+1: the figure rises with the parameter; within "
             f"+-{noise:.2f}, 2/sqrt(N), it is indistinguishable from none).", "",
             "| parameter | " + " | ".join(table) + " |", "|---|" + "---|" * len(table)]
    for name in order:
        lines.append(f"| {name} | " + " | ".join(
            f"{table[m][name]:+.2f}" if name in table[m] else "" for m in table) + " |")
    return lines


def to_markdown(summary: dict) -> str:
    lines = [f"# Sweep {summary['scenario']} / {summary['controller']}", "",
             headline(summary) + ".", "",
             f"Sampling {summary['sampling']}, seed {summary['seed']}, ranges: "
             + ", ".join(f"`{r}`" for r in summary["ranges"]) + ".", "",
             *percentile_lines(summary["percentiles"]), *failure_lines(summary["failures"])]
    if summary["worst"]:
        lines += ["", "## Worst samples", ""]
        for w in summary["worst"]:
            lines += [f"- sample {w['sample']}: settle {w.get('settle_time_s', math.nan):.4g} s, "
                      f"peak |e| {w.get('peak_abs_e_m', math.nan):.4g} m, limit cycle "
                      f"{w.get('limit_cycle')}:",
                      f"  `{w['command']}`"]
    return "\n".join(lines) + "\n"


# ---- plots --------------------------------------------------------------------------------------
def plot(table, parameters, metrics, out: Path) -> list[Path]:
    """``hist.png`` (peak |e|, settle time) and one ``scatter-<metric>.png`` per metric."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols = Columns(table)
    ok = np.flatnonzero(cols.values("status") == "ok")
    if not len(ok):
        return []
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    settle = cols.floats("settle_time_s")[ok]
    finite = settle[np.isfinite(settle)]
    never_at = 1.05 * finite.max() if len(finite) else 1.0  # where 'never settled' is drawn
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4), constrained_layout=True)
    a.hist(1e6 * cols.floats("peak_abs_e_m")[ok], bins=30, color="tab:blue")
    a.set_xlabel("peak |e| [um]")
    a.set_ylabel("samples")
    b.hist(finite, bins=30, color="tab:green")
    b.set_xlabel(f"settle time to |e| < 1 um [s] ({int(np.sum(~np.isfinite(settle)))} never "
                 "settled)")
    for ax in (a, b):
        ax.grid(True, alpha=0.3)
    paths.append(out / "hist.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)
    colour = np.where(cols.flags("meets_targets")[ok], "tab:green", "tab:red")
    for m in metrics:
        y = cols.floats(m, bools=True)[ok]
        y = np.where(np.isinf(y), never_at if m == "settle_time_s" else np.nan, y)
        paths.append(scatter(cols, ok, parameters, y, colour, out / f"scatter-{m}.png",
                             f"{m} (green: meets the targets; settle 'never' drawn on top)"))
    return paths


def scatter(cols: Columns, ok: np.ndarray, parameters, y: np.ndarray, colour, path: Path,
            title: str) -> Path:
    """One figure of ``y`` (a metric of the rows ``ok``) against each parameter: ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n_cols = min(5, len(parameters)) or 1
    n_rows = math.ceil(len(parameters) / n_cols) or 1
    # plain layout and few ticks: constrained layout costs 4x the drawing
    fig, axes = plt.subplots(n_rows, n_cols, figsize=(2.6 * n_cols, 2.2 * n_rows + 0.4),
                             squeeze=False, sharey=True)
    fig.subplots_adjust(left=0.08, right=0.98, bottom=0.1, top=0.9, wspace=0.1, hspace=0.45)
    for ax, p in zip(axes.flat, parameters):
        ax.scatter(cols.floats(p)[ok], y, s=6, c=colour)
        ax.set_title(p, fontsize=8)
        ax.locator_params(nbins=3)
        ax.tick_params(labelsize=7)
    for ax in list(axes.flat)[len(parameters):]:
        ax.set_visible(False)
    fig.suptitle(title, fontsize=9)
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path


def write(summary: dict, table, parameters, out: Path, plots: bool = True) -> list[Path]:
    """Write summary.json, summary.md and (with ``plots``) the figures; the figures written."""
    write_summary(summary, out, to_markdown)
    if plots:
        return plot(table, parameters, list(summary["percentiles"]) + ["limit_cycle"], out)
    return []


def write_summary(summary: dict, out: Path, markdown=to_markdown) -> None:
    """``summary.json`` (an infinite value as ``"never"``/``"-inf"``, NaN as null) and
    ``summary.md`` (``markdown(summary)``) in ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "summary.json").write_text(json.dumps(_json_value(summary), indent=2) + "\n")
    (out / "summary.md").write_text(markdown(summary))
