"""The outputs of a sweep (:mod:`orchestrator.studies.sweep`): the table, the progress bar, the summary
(percentiles, target fraction, failures, worst samples as command lines) and the plots.

Functions of the rows (``{"sample": 3, "plant.F_c": 2712.5, "status": "ok", ...}``): they do not
care which worker ran a sample or in which order the rows completed.
"""
from __future__ import annotations

import csv
import json
import math
import re
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

QUANTILES = (0.0, 0.05, 0.25, 0.5, 0.75, 0.95, 1.0)
WORST = 5


class Table:
    """``samples.csv`` written row by row as samples complete, rewritten in order at the end."""

    def __init__(self, path: Path, columns: list[str]):
        self.path, self.columns, self.rows = Path(path), list(columns), []
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.path, "w", newline="")
        self._writer = csv.DictWriter(self._file, self.columns, extrasaction="ignore")
        self._writer.writeheader()

    def add(self, row: dict) -> None:
        self.rows.append(row)
        self._writer.writerow(_csv_row(row))
        self._file.flush()

    def finish(self) -> list[dict]:
        """Close, rewrite sorted by sample, write Parquet if pyarrow is importable; the rows."""
        self._file.close()
        self.rows.sort(key=lambda r: r["sample"])
        tmp = self.path.with_suffix(".csv.tmp")
        with open(tmp, "w", newline="") as f:
            writer = csv.DictWriter(f, self.columns, extrasaction="ignore")
            writer.writeheader()
            writer.writerows(_csv_row(r) for r in self.rows)
        tmp.replace(self.path)
        try:
            import pyarrow as pa
            import pyarrow.parquet as pq
        except ImportError:
            return self.rows
        table = pa.table({c: [r.get(c) for r in self.rows] for c in self.columns})
        pq.write_table(table, self.path.with_suffix(".parquet"))
        return self.rows


def _csv_row(row: dict) -> dict:
    return {k: (repr(v) if isinstance(v, float) else v) for k, v in row.items()}


class Progress:
    """``[####....] 12/200 done, 1 failed, 3.4 samples/s, ETA 55 s`` on stderr (terminal only)."""

    def __init__(self, n: int, enabled: bool | None = None, width: int = 30):
        self.n, self.width, self.start, self.done, self.failed = n, width, time.perf_counter(), 0, 0
        self.enabled = sys.stderr.isatty() if enabled is None else enabled

    def update(self, row: dict) -> None:
        self.done += 1
        self.failed += row.get("status") != "ok"
        if not self.enabled:
            return
        elapsed = time.perf_counter() - self.start
        rate = self.done / elapsed if elapsed > 0 else math.nan
        eta = (self.n - self.done) / rate if rate > 0 else math.nan
        filled = int(self.width * self.done / self.n)
        sys.stderr.write(f"\r[{'#' * filled}{'.' * (self.width - filled)}] {self.done}/{self.n} "
                         f"done, {self.failed} failed, {rate:.2f} samples/s, ETA {eta:.0f} s ")
        sys.stderr.flush()

    def close(self) -> None:
        if self.enabled:
            sys.stderr.write("\n")
            sys.stderr.flush()


# ---- summary ------------------------------------------------------------------------------------
def _numeric(rows, name) -> np.ndarray:
    values = [r.get(name) for r in rows if r.get("status") == "ok"]
    return np.array([float(v) for v in values if isinstance(v, (int, float))
                     and not isinstance(v, bool) and not math.isnan(v)])


def percentiles(values: np.ndarray) -> dict:
    """Nearest-rank quantiles (observed values, so an ``inf`` settle time stays ``inf``)."""
    if not values.size:
        return {}
    q = np.quantile(values, QUANTILES, method="inverted_cdf")
    return {f"p{round(100 * p)}": float(v) for p, v in zip(QUANTILES, q)}


def command_line(row: dict, parameters, info: dict) -> str:
    """The ``agc-cosim run`` line that reproduces ``row``."""
    words = ["agc-cosim", "run", "--scenario", info["scenario"], "--controller", info["controller"]]
    if info.get("gains"):
        words += ["--gains", info["gains"]]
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
    return " ".join(words)


def _badness(row):
    settle = row.get("settle_time_s", math.inf)
    return (bool(row.get("meets_targets")), -settle, -row.get("peak_abs_e_m", math.inf))


def summarise(rows: list[dict], parameters, metrics, info: dict) -> dict:
    """The summary of a sweep: counts, percentiles, target fraction, failures, worst samples."""
    ok = [r for r in rows if r.get("status") == "ok"]
    failed = [r for r in rows if r.get("status") != "ok"]
    meets = sum(bool(r.get("meets_targets")) for r in ok)
    reasons = defaultdict(list)
    for r in failed:  # group by the reason with its numbers blanked
        reasons[re.sub(r"[-+]?\d[\d.eE+-]*", "#", str(r.get("reason", "")))].append(r["sample"])
    worst = sorted(ok, key=_badness)[:WORST]
    numeric = [m for m in metrics if m not in ("limit_cycle", "meets_targets")]
    return {
        **info,
        "finished": len(rows), "ok": len(ok), "failed": len(failed),
        "meets_targets": meets,
        "fraction_meeting_targets": meets / len(rows) if rows else math.nan,
        "fraction_meeting_targets_of_ok": meets / len(ok) if ok else math.nan,
        "limit_cycles": sum(bool(r.get("limit_cycle")) for r in ok),
        "percentiles": {m: percentiles(_numeric(rows, m)) for m in numeric},
        "failures": [{"reason": reason, "count": len(ids), "samples": ids[:20],
                      "example": next(r["reason"] for r in failed if r["sample"] == ids[0]),
                      "command": command_line(next(r for r in failed if r["sample"] == ids[0]),
                                              parameters, info)}
                     for reason, ids in sorted(reasons.items(), key=lambda kv: -len(kv[1]))],
        "worst": [{"sample": r["sample"], **{p: r[p] for p in parameters},
                   **{m: r.get(m) for m in metrics}, "command": command_line(r, parameters, info)}
                  for r in worst],
    }


def headline(summary: dict) -> str:
    text = (f"{summary['finished']} of {summary['samples']} samples finished: "
            f"{summary['ok']} ran, {summary['failed']} failed; {summary['meets_targets']} meet "
            f"the targets (|e| < 1 um by {summary['settle_by_s']:g} s, no limit cycle): "
            f"{100 * summary['fraction_meeting_targets']:.1f} % of all")
    return text + (" (interrupted)" if summary.get("interrupted") else "")


def _json_value(v):
    if isinstance(v, float) and not math.isfinite(v):
        return None if math.isnan(v) else ("never" if v > 0 else "-inf")
    if isinstance(v, dict):
        return {k: _json_value(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_json_value(x) for x in v]
    return v


def to_markdown(summary: dict) -> str:
    lines = [f"# Sweep {summary['scenario']} / {summary['controller']}", "",
             headline(summary) + ".", "",
             f"Sampling {summary['sampling']}, seed {summary['seed']}, ranges: "
             + ", ".join(f"`{r}`" for r in summary["ranges"]) + ".", "",
             "| metric | " + " | ".join(f"p{round(100 * q)}" for q in QUANTILES) + " |",
             "|---|" + "---|" * len(QUANTILES)]
    for name, p in summary["percentiles"].items():
        lines.append(f"| {name} | " + " | ".join(f"{v:.4g}" for v in p.values()) + " |")
    if summary["failures"]:
        lines += ["", "## Failures", ""]
        for f in summary["failures"]:
            lines += [f"- {f['count']} x {f['example']} (samples {f['samples']}):",
                      f"  `{f['command']}`"]
    if summary["worst"]:
        lines += ["", "## Worst samples", ""]
        for w in summary["worst"]:
            lines += [f"- sample {w['sample']}: settle {w.get('settle_time_s', math.nan):.4g} s, "
                      f"peak |e| {w.get('peak_abs_e_m', math.nan):.4g} m, limit cycle "
                      f"{w.get('limit_cycle')}:",
                      f"  `{w['command']}`"]
    return "\n".join(lines) + "\n"


# ---- plots --------------------------------------------------------------------------------------
def plot(rows: list[dict], parameters, metrics, out: Path) -> list[Path]:
    """``hist.png`` (peak |e|, settle time) and one ``scatter-<metric>.png`` per metric."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ok = [r for r in rows if r.get("status") == "ok"]
    if not ok:
        return []
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    finite = [r["settle_time_s"] for r in ok if math.isfinite(r.get("settle_time_s", math.inf))]
    never_at = 1.05 * max(finite) if finite else 1.0  # where 'never settled' is drawn
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4), constrained_layout=True)
    a.hist([1e6 * r["peak_abs_e_m"] for r in ok], bins=30, color="tab:blue")
    a.set_xlabel("peak |e| [um]")
    a.set_ylabel("samples")
    settle = [r["settle_time_s"] for r in ok]
    never = sum(not math.isfinite(s) for s in settle)
    b.hist([s for s in settle if math.isfinite(s)], bins=30, color="tab:green")
    b.set_xlabel(f"settle time to |e| < 1 um [s] ({never} never settled)")
    for ax in (a, b):
        ax.grid(True, alpha=0.3)
    paths.append(out / "hist.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)
    colour = ["tab:green" if r.get("meets_targets") else "tab:red" for r in ok]
    cols = min(5, len(parameters)) or 1
    rows_n = math.ceil(len(parameters) / cols) or 1
    for m in metrics:  # plain layout and few ticks: constrained layout costs 4x the drawing
        y = np.array([float(r.get(m, math.nan)) for r in ok])
        y = np.where(np.isinf(y), never_at if m == "settle_time_s" else np.nan, y)
        fig, axes = plt.subplots(rows_n, cols, figsize=(2.6 * cols, 2.2 * rows_n + 0.4),
                                 squeeze=False, sharey=True)
        fig.subplots_adjust(left=0.08, right=0.98, bottom=0.1, top=0.9, wspace=0.1, hspace=0.45)
        for ax, p in zip(axes.flat, parameters):
            ax.scatter([r[p] for r in ok], y, s=6, c=colour)
            ax.set_title(p, fontsize=8)
            ax.locator_params(nbins=3)
            ax.tick_params(labelsize=7)
        for ax in list(axes.flat)[len(parameters):]:
            ax.set_visible(False)
        fig.suptitle(f"{m} (green: meets the targets; settle 'never' drawn on top)", fontsize=9)
        paths.append(out / f"scatter-{m}.png")
        fig.savefig(paths[-1], dpi=80)
        plt.close(fig)
    return paths


def write(summary: dict, rows, parameters, out: Path, plots: bool = True) -> list[Path]:
    """Write summary.json, summary.md and (with ``plots``) the figures; the figures written."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "summary.json").write_text(json.dumps(_json_value(summary), indent=2) + "\n")
    (out / "summary.md").write_text(to_markdown(summary))
    if plots:
        return plot(rows, parameters, list(summary["percentiles"]) + ["limit_cycle"], out)
    return []
