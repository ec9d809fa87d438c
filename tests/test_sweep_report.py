"""The outputs of a sweep (orchestrator/studies/sweep_report.py) on constructed rows: no Dask, no FMUs.

Every expected value is derived here from the rows and the documented definitions (nearest-rank
percentiles, the worst samples first by missed targets, then settle time, then peak |e|).
"""
from __future__ import annotations

import json
import math
import shlex

import numpy as np
import pytest

from orchestrator import cli
from orchestrator.experiment.checks import parse_set
from orchestrator.studies import sweep_report

PNG = b"\x89PNG\r\n\x1a\n"
PARAMETERS = ["plant.F_c", "plant.m_c"]
METRICS = ["peak_abs_e_m", "settle_time_s", "limit_cycle", "meets_targets"]
INFO = dict(scenario="step-up", controller="adaptive", samples=14, seed=7, sampling="lhs",
            ranges=["plant.F_c=2000:3500", "plant.m_c=x0.9:x1.1"], gains=None, fixed={},
            step=None, stop_time=None, coupling="gauss-seidel", interrupted=False,
            settle_by_s=2.5)


def ok_row(sample, settle, peak, meets, cycle=False, f_c=None, m_c=None):
    return {"sample": sample, "plant.F_c": 2000.0 + 10.0 * sample if f_c is None else f_c,
            "plant.m_c": 1800.0 + 0.5 * sample if m_c is None else m_c, "status": "ok",
            "reason": "", "peak_abs_e_m": peak, "settle_time_s": settle, "limit_cycle": cycle,
            "meets_targets": meets}


def failed_row(sample, reason):
    return {"sample": sample, "plant.F_c": 2000.0 + 10.0 * sample, "plant.m_c": 1800.0,
            "status": "failed", "reason": reason, "meets_targets": False}


def nearest_rank(values, p):
    """The definition: the smallest observed value with at least a fraction p of them <= it,
    i.e. the ceil(p n)-th smallest (the smallest for p = 0)."""
    s = sorted(values)
    return s[max(math.ceil(p * len(s)), 1) - 1]


# ---- percentiles ------------------------------------------------------------------------------
def test_percentiles_are_nearest_rank_observed_values():
    rng = np.random.default_rng(3)
    values = rng.normal(1.0, 0.3, 37)  # 37: p * n is never a whole number but for p = 0, 1
    values[[4, 11]] = math.inf         # never settled: kept as inf, not interpolated
    got = sweep_report.percentiles(values)
    assert list(got) == ["p0", "p5", "p25", "p50", "p75", "p95", "p100"]
    for key, p in zip(got, sweep_report.QUANTILES):
        assert got[key] == nearest_rank(values.tolist(), p), key
        assert got[key] == np.percentile(values, 100 * p, method="inverted_cdf"), key
        assert got[key] in values  # an observed value
    assert got["p0"] == values.min() and got["p100"] == math.inf
    assert got["p95"] == math.inf  # the 36th of 37: one of the two infs
    assert math.isfinite(got["p75"])
    assert sweep_report.percentiles(np.array([])) == {}


def test_percentiles_of_a_small_sample():
    got = sweep_report.percentiles(np.array([4.0, 1.0, 3.0, 2.0]))
    # n = 4: ranks ceil(p * 4) = 1 (p0, p5, p25), 2 (p50), 3 (p75), 4 (p95, p100)
    assert got == {"p0": 1.0, "p5": 1.0, "p25": 1.0, "p50": 2.0, "p75": 3.0, "p95": 4.0,
                   "p100": 4.0}


# ---- summary ----------------------------------------------------------------------------------
def sweep_rows():
    """14 rows: 9 ran (3 meet the targets, 2 limit cycles), 5 failed for 2 reasons."""
    return [
        ok_row(0, 1.2, 8e-6, True),
        ok_row(1, math.inf, 3e-5, False, cycle=True),    # never settled, limit cycle
        ok_row(2, 2.9, 2e-5, False),
        ok_row(3, 1.0, 5e-6, True),
        failed_row(4, "--set plant.m_c=-1.0: value -1.0 refused"),
        ok_row(5, 2.9, 4e-5, False),                     # same settle as 2, larger peak
        failed_row(6, "doStep failed at t=0.123 s"),
        ok_row(7, 2.6, 1e-5, False, cycle=True),
        failed_row(8, "--set plant.m_c=-2.5: value -2.5 refused"),
        ok_row(9, 0.8, 6e-6, True),
        ok_row(10, 3.5, 2e-6, False),
        failed_row(11, "--set plant.m_c=-7e-3: value -7e-3 refused"),
        ok_row(12, 2.55, 9e-6, False),
        failed_row(13, "doStep failed at t=1.5 s"),
    ]


def test_summary_counts_and_fractions():
    rows = sweep_rows()
    ok = [r for r in rows if r["status"] == "ok"]
    s = sweep_report.summarise(rows, PARAMETERS, METRICS, INFO)
    assert s["scenario"] == "step-up" and s["seed"] == 7  # the info is carried along
    assert (s["finished"], s["ok"], s["failed"]) == (14, 9, 5)
    assert s["meets_targets"] == 3 == sum(r["meets_targets"] for r in ok)
    assert s["limit_cycles"] == 2
    assert s["fraction_meeting_targets"] == pytest.approx(3 / 14)
    assert s["fraction_meeting_targets_of_ok"] == pytest.approx(3 / 9)
    # the numeric metrics only, over the rows that ran
    assert list(s["percentiles"]) == ["peak_abs_e_m", "settle_time_s"]
    peaks = [r["peak_abs_e_m"] for r in ok]
    for key, p in zip(s["percentiles"]["peak_abs_e_m"], sweep_report.QUANTILES):
        assert s["percentiles"]["peak_abs_e_m"][key] == nearest_rank(peaks, p)
    assert s["percentiles"]["settle_time_s"]["p100"] == math.inf
    assert s["percentiles"]["settle_time_s"]["p0"] == 0.8


def test_summary_groups_failures_by_reason_without_numbers():
    s = sweep_report.summarise(sweep_rows(), PARAMETERS, METRICS, INFO)
    failures = s["failures"]
    assert [f["count"] for f in failures] == [3, 2]  # most frequent first
    refused, dostep = failures
    assert refused["samples"] == [4, 8, 11] and dostep["samples"] == [6, 13]
    assert refused["example"] == "--set plant.m_c=-1.0: value -1.0 refused"
    assert dostep["example"] == "doStep failed at t=0.123 s"
    assert "refused" in refused["reason"] and "-1.0" not in refused["reason"]
    # the example's command line carries the failed sample's own values
    args = cli.make_parser().parse_args(shlex.split(refused["command"])[1:])
    assert parse_set(args.set)["plant"] == {"F_c": 2040.0, "m_c": 1800.0}


def test_summary_without_rows_or_failures():
    s = sweep_report.summarise([], PARAMETERS, METRICS, INFO)
    assert (s["finished"], s["ok"], s["failed"], s["meets_targets"]) == (0, 0, 0, 0)
    assert math.isnan(s["fraction_meeting_targets"])
    assert math.isnan(s["fraction_meeting_targets_of_ok"])
    assert s["failures"] == [] and s["worst"] == []
    assert s["percentiles"] == {"peak_abs_e_m": {}, "settle_time_s": {}}


def test_the_worst_samples_come_first_by_documented_badness():
    s = sweep_report.summarise(sweep_rows(), PARAMETERS, METRICS, INFO)
    # missed targets first; among them the latest settle (never = inf) first; equal settle
    # times by the larger peak |e|. Rows that meet the targets come last (here: cut at 5).
    # missed: 1 (inf), 10 (3.5), 5 (2.9, 4e-5), 2 (2.9, 2e-5), 7 (2.6), 12 (2.55)
    assert sweep_report.WORST == 5
    assert [w["sample"] for w in s["worst"]] == [1, 10, 5, 2, 7]
    rows = {r["sample"]: r for r in sweep_rows()}
    for w in s["worst"]:
        for name in PARAMETERS + METRICS:
            assert w[name] == rows[w["sample"]][name], name


def test_rows_that_meet_the_targets_are_the_least_bad():
    rows = [ok_row(0, 0.5, 1e-6, True), ok_row(1, 2.0, 3e-6, True), ok_row(2, 2.0, 5e-6, True),
            ok_row(3, 1.0, 1e-5, False)]
    s = sweep_report.summarise(rows, PARAMETERS, METRICS, INFO)
    assert [w["sample"] for w in s["worst"]] == [3, 2, 1, 0]


# ---- command lines ----------------------------------------------------------------------------
def test_command_line_parses_back_with_the_exact_values():
    row = ok_row(3, 1.0, 1e-6, True, f_c=0.1 + 0.2, m_c=np.float64(1 / 3))
    info = dict(INFO, gains="paper", step=1e-3 / 3, stop_time=0.7 + 0.1, coupling="jacobi",
                fixed={"plant": {"F_c": 9999.0, "V_t": 2.0 / 7},
                       "controller": {"sample_delay": 1.0}})
    line = sweep_report.command_line(row, PARAMETERS, info)
    words = shlex.split(line)
    assert words[:2] == ["agc-cosim", "run"]
    args = cli.make_parser().parse_args(words[1:])
    assert args.command == "run"
    assert (args.scenario, args.controller, args.gains, args.coupling) == (
        "step-up", "adaptive", "paper", "jacobi")
    assert args.step == 1e-3 / 3 and args.stop_time == 0.7 + 0.1  # exact: repr round trip
    sets = parse_set(args.set)
    # the sample's value of a varied parameter wins over (and replaces) the fixed one
    assert sets == {"plant": {"F_c": 0.1 + 0.2, "m_c": 1 / 3, "V_t": 2.0 / 7},
                    "controller": {"sample_delay": 1.0}}
    assert sum(s.startswith("plant.F_c=") for s in args.set) == 1


def test_command_line_leaves_out_the_defaults():
    row = ok_row(0, 1.0, 1e-6, True, f_c=2500.0, m_c=1800.0)
    words = shlex.split(sweep_report.command_line(row, PARAMETERS, INFO))
    for option in ("--gains", "--step", "--stop-time", "--coupling"):
        assert option not in words
    args = cli.make_parser().parse_args(words[1:])
    assert args.coupling == "gauss-seidel" and args.step is None and args.gains is None
    assert parse_set(args.set) == {"plant": {"F_c": 2500.0, "m_c": 1800.0}}


# ---- Markdown and JSON ------------------------------------------------------------------------
def test_markdown_has_every_metric_the_headline_and_the_commands():
    s = sweep_report.summarise(sweep_rows(), PARAMETERS, METRICS, INFO)
    md = sweep_report.to_markdown(s)
    assert md.startswith("# Sweep step-up / adaptive\n")
    for metric in s["percentiles"]:
        (line,) = [x for x in md.splitlines() if x.startswith(f"| {metric} |")]
        assert len(line.strip("|").split("|")) == 1 + len(sweep_report.QUANTILES)
    header = [x for x in md.splitlines() if x.startswith("| metric |")][0]
    assert [c.strip() for c in header.strip("|").split("|")][1:] == list(
        s["percentiles"]["peak_abs_e_m"])
    assert sweep_report.headline(s) in md
    assert "14 of 14 samples finished: 9 ran, 5 failed; 3 meet" in md
    assert f"{100 * 3 / 14:.1f} % of all" in md
    for r in INFO["ranges"]:
        assert f"`{r}`" in md
    assert "## Failures" in md and "## Worst samples" in md
    for item in s["failures"] + s["worst"]:
        assert f"`{item['command']}`" in md
    assert "- 3 x --set plant.m_c=-1.0: value -1.0 refused (samples [4, 8, 11]):" in md


def test_headline_says_interrupted_and_resumed():
    s = sweep_report.summarise(sweep_rows()[:3], PARAMETERS, METRICS,
                               dict(INFO, interrupted=True))
    assert sweep_report.headline(s).endswith(" (interrupted)")
    assert sweep_report.headline(s).startswith("3 of 14 samples finished")
    s = sweep_report.summarise(sweep_rows(), PARAMETERS, METRICS,
                               dict(INFO, resumed_with=9, ran_now=5))
    assert sweep_report.headline(s).endswith("% of all (9 from before the resume, 5 now)")


def test_write_gives_json_without_infinities(tmp_path):
    rows = sweep_rows()
    s = sweep_report.summarise(rows, PARAMETERS, METRICS, INFO)
    sweep_report.write(s, rows, PARAMETERS, tmp_path, plots=False)
    loaded = json.loads((tmp_path / "summary.json").read_text())  # strict JSON: no Infinity
    assert loaded["percentiles"]["settle_time_s"]["p100"] == "never"
    assert loaded["fraction_meeting_targets"] == pytest.approx(3 / 14)
    assert loaded["worst"][0]["settle_time_s"] == "never"
    assert (tmp_path / "summary.md").read_text() == sweep_report.to_markdown(s)
    assert not list(tmp_path.glob("*.png"))
    assert sweep_report._json_value([math.nan, -math.inf, 1.5]) == [None, "-inf", 1.5]


# ---- the campaign's table ---------------------------------------------------------------------
def arrow(rows):
    """``rows`` as a campaign's table is read back: typed columns, missing values null."""
    pa = pytest.importorskip("pyarrow")
    names = list(dict.fromkeys(k for r in rows for k in r))
    return pa.table({n: [r.get(n) for r in rows] for n in names})


def test_the_summary_of_a_campaigns_table_is_the_summary_of_its_rows():
    rows = sweep_rows()
    from_rows = sweep_report.summarise(rows, PARAMETERS, METRICS, INFO)
    from_table = sweep_report.summarise(arrow(rows), PARAMETERS, METRICS, INFO)
    assert from_table == from_rows
    assert [w["sample"] for w in from_table["worst"]] == [1, 10, 5, 2, 7]
    assert from_table["failures"][0]["samples"] == [4, 8, 11]


# ---- plots ------------------------------------------------------------------------------------
def test_plot_writes_pngs(tmp_path):
    rows = sweep_rows()
    metrics = ["peak_abs_e_m", "settle_time_s", "limit_cycle"]
    paths = sweep_report.plot(rows, PARAMETERS, metrics, tmp_path / "plots")
    assert [p.name for p in paths] == ["hist.png"] + [f"scatter-{m}.png" for m in metrics]
    for path in paths:
        assert path.parent == tmp_path / "plots"
        assert path.read_bytes()[:8] == PNG, path.name
    # nothing ran: no figure
    assert sweep_report.plot([failed_row(0, "x")], PARAMETERS, metrics, tmp_path / "none") == []
    assert not (tmp_path / "none").exists()
    # the campaign's table draws the same figures
    again = sweep_report.plot(arrow(rows), PARAMETERS, metrics, tmp_path / "arrow")
    assert [p.name for p in again] == [p.name for p in paths]
