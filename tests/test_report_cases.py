"""The cases of the control-performance report (orchestrator/studies/report_cases.py), without FMUs:
configurations and their labels, the plan, the control targets, the measures on constructed
signals and the number formats. The report itself (through the FMUs) is tests/test_report.py.
"""
from __future__ import annotations

import math
import re

import numpy as np
import pytest

from orchestrator.experiment import metrics
from orchestrator.studies import report_cases as rc
from orchestrator.build import CONTROLLERS
from orchestrator.experiment.loop import gain_set
from orchestrator.master.fmi import CosimError

DT = 1e-3
TOL = 1e-6  # |e| < 1 um: settled


def test_model_error_cases_are_the_extremes():
    cases = rc.model_errors(quick=False)
    assert len(cases) == 8 + 16 and len(set(cases)) == len(cases)
    for factors in cases:
        for group, factor in factors:
            assert factor in rc.GROUPS[group][1]
    nominal = {f"plant.{n}": 2.0 for names, _ in rc.GROUPS.values() for n in names}
    plant = rc.Case("step-up", cases[-1]).plant(nominal)
    for group, factor in cases[-1]:
        assert all(plant[name] == 2.0 * factor for name in rc.GROUPS[group][0])


def test_model_errors_singles_then_corners_and_the_quick_subset():
    cases = rc.model_errors(quick=False)
    singles, corners = cases[:8], cases[8:]
    assert all(len(f) == 1 for f in singles) and all(len(f) == 4 for f in corners)
    assert {f[0] for f in singles} == {(g, x) for g, (_, ext) in rc.GROUPS.items() for x in ext}
    for corner in corners:
        assert [g for g, _ in corner] == list(rc.GROUPS)
    quick = rc.model_errors(quick=True)
    assert len(quick) == 2 and set(quick) <= set(cases)
    assert len(quick[0]) == 1 and len(quick[1]) == 4


# ---- configurations and cases -----------------------------------------------------------------
def test_config_labels():
    assert rc.Config("adaptive", "default").label == "adaptive / default"
    assert rc.Config("adaptive", "default", "jacobi").label == "adaptive / default / jacobi"
    assert rc.Config("pid", "default", "plant-first", "realistic").label == \
        "pid / default / plant-first / realistic sensors"
    marked = 0
    for controller in CONTROLLERS:
        for gains in ("default", "paper"):
            same = gains != "default" and gain_set(controller, gains) == gain_set(controller,
                                                                                   "default")
            label = rc.Config(controller, gains).label
            assert label == f"{controller} / {gains}" + (" (= default)" if same else "")
            marked += same
    assert marked >= 1  # (pid's paper gains are its default ones)


def test_case_labels():
    assert rc.Case("step-up").label == "nominal"
    assert rc.Case("load-step").label == "nominal"
    assert rc.Case("step-down", (("friction", 1.3),)).label == "friction x1.3"
    assert rc.Case("step-up", (("friction", 0.7), ("slopes", 1.2))).label == \
        "friction x0.7, slopes x1.2"


def test_case_plant_scales_only_its_groups():
    nominal = {f"plant.{n}": float(i + 1) for i, n in
               enumerate(n for names, _ in rc.GROUPS.values() for n in names)}
    assert rc.Case("step-up").plant(nominal) == {}
    plant = rc.Case("step-up", (("slopes", 0.8), ("beta_e", 1.2))).plant(nominal)
    assert plant == {"m_r": nominal["plant.m_r"] * 0.8, "m_l": nominal["plant.m_l"] * 0.8,
                     "beta_e": nominal["plant.beta_e"] * 1.2}


def test_slug_is_a_safe_unique_file_name():
    assert rc.slug("adaptive / default", "nominal", "step-up") == \
        "adaptive-default--nominal--step-up"
    assert rc.slug("pid / paper (= default)", "friction x1.3, slopes x0.8", "step-down") == \
        "pid-paper-default--friction-x1.3-slopes-x0.8--step-down"
    assert rc.slug("a b", "c") != rc.slug("a", "b c")   # the separator keeps labels apart
    runs = rc.plan(quick=False, has_delay=True)
    slugs = {rc.slug(c.label, k.label, k.scenario) for c, k in runs}
    assert len(slugs) == len(set(runs))  # one CSV per run
    for s in slugs:
        assert re.fullmatch(r"[A-Za-z0-9.-]+", s), s
        assert not s.startswith(("-", ".")) and not s.endswith("-"), s
    assert rc.slug(" /a//b: ", "c?*") == "a-b--c"


# ---- the plan ---------------------------------------------------------------------------------
def test_quick_plan_has_the_nominal_run_of_every_controller():
    runs = rc.plan(quick=True)
    for controller in CONTROLLERS:
        assert (rc.Config(controller, "default", sensors="realistic"), rc.Case("step-up")) in runs
    jacobi = rc.Config("adaptive", "default", "jacobi", "realistic")
    for scenario in ("step-down", "load-step", "sine"):
        assert (jacobi, rc.Case(scenario)) in runs
    errors = [k for _, k in runs if k.factors]
    assert errors and all(f in rc.model_errors(quick=True) for f in (k.factors for k in errors))
    assert len(set(runs)) == len(runs)


def test_full_plan_has_the_control_cases_in_every_master():
    runs = rc.plan(quick=False)
    errors = [rc.Case(s, f) for f in rc.model_errors(quick=False) for s in ("step-up", "step-down")]
    control = [rc.Case(s) for s in ("step-up", "step-down", "load-step", "sine")]
    for coupling in rc.MASTERS:
        for controller in CONTROLLERS:
            c = rc.Config(controller, "default", coupling, "realistic")
            assert all((c, k) in runs for k in control), c.label
        adaptive = rc.Config("adaptive", "default", coupling, "realistic")
        assert all((adaptive, k) in runs for k in errors), coupling
        assert all((rc.Config("adaptive", "default", coupling), k) in runs for k in control)
    pid = rc.Config("pid", "default", "gauss-seidel", "realistic")
    assert all((pid, k) in runs for k in errors)
    for gains in ("full_state", "paper_structure", "paper"):
        assert (rc.Config("adaptive", gains), rc.Case("step-up")) in runs
    assert any(k.scenario == "steps-60s" for _, k in runs)
    assert len(runs) == len(set(runs))


# ---- the targets ------------------------------------------------------------------------------
def nominal_metrics(**changes):
    m = {"peak_abs_e_m": 1e-6, "settle_time_s": 0.5, "drive_std_V": 5e-3,
         "limit_cycle": False}
    return {**m, **changes}


def above(x):
    return float(np.nextafter(x, math.inf))


def below(x):
    return float(np.nextafter(x, -math.inf))


@pytest.mark.parametrize("scenario", ["step-up", "step-down"])
def test_step_target_bounds(scenario):
    assert rc.passes("nominal", scenario, nominal_metrics())
    assert rc.passes("nominal", scenario, nominal_metrics(peak_abs_e_m=2e-6))      # <= 2 um
    assert not rc.passes("nominal", scenario, nominal_metrics(peak_abs_e_m=above(2e-6)))
    assert rc.passes("nominal", scenario, nominal_metrics(settle_time_s=1.0))      # from 1 s
    assert not rc.passes("nominal", scenario, nominal_metrics(settle_time_s=above(1.0)))
    assert not rc.passes("nominal", scenario, nominal_metrics(settle_time_s=math.inf))
    assert not rc.passes("nominal", scenario, nominal_metrics(settle_time_s=math.nan))
    assert rc.passes("nominal", scenario, nominal_metrics(drive_std_V=10e-3))      # <= 10 mV
    assert not rc.passes("nominal", scenario, nominal_metrics(drive_std_V=above(10e-3)))
    assert not rc.passes("nominal", scenario, nominal_metrics(limit_cycle=True))


def test_model_error_target_bounds():
    m = dict(nominal_metrics(), peak_abs_e_m=1e-3)  # the peak is not a target
    assert rc.passes("model error", "step-up", dict(m, settle_time_s=2.5))
    assert rc.passes("model error", "step-down", dict(m, settle_time_s=2.5))
    assert not rc.passes("model error", "step-up", dict(m, settle_time_s=above(2.5)))
    assert not rc.passes("model error", "step-up", dict(m, settle_time_s=math.inf))
    assert not rc.passes("model error", "step-up", dict(m, settle_time_s=1.0, limit_cycle=True))
    assert not rc.passes("model error", "step-up", dict(m, drive_std_V=above(10e-3)))


def test_load_and_sine_target_bounds():
    m = {"load_peak_abs_e_m": 30e-6, "load_recovery_s": 0.07, "limit_cycle": False,
         "peak_abs_e_m": 1e-3, "settle_time_s": math.inf}  # the step is not the load target
    assert rc.passes("load", "load-step", m)
    assert rc.passes("load", "load-step", dict(m, load_peak_abs_e_m=36e-6))        # <= 36 um
    assert not rc.passes("load", "load-step", dict(m, load_peak_abs_e_m=above(36e-6)))
    assert rc.passes("load", "load-step", dict(m, load_recovery_s=0.1))            # <= 0.1 s
    assert not rc.passes("load", "load-step", dict(m, load_recovery_s=above(0.1)))
    assert not rc.passes("load", "load-step", dict(m, load_recovery_s=math.inf))
    assert not rc.passes("load", "load-step", dict(m, limit_cycle=True))
    assert rc.passes("sine", "sine", {"rms_e_after_1s_m": 1e-6})
    assert not rc.passes("sine", "sine", {"rms_e_after_1s_m": above(1e-6)})


# ---- the measures on constructed signals ------------------------------------------------------
X_D = 5e-4


@pytest.mark.parametrize("dt", [1e-3, 3e-3])  # 3 ms: 2.2 s is between samples (interpolated)
def test_run_metrics_of_an_exponential_error(dt):
    a, tau = 0.4e-3, 0.3
    t = np.arange(0.0, 3.0 + dt / 2, dt)
    e = a * np.exp(-t / tau)
    m = rc.run_metrics(t, X_D + e, np.full_like(t, X_D), np.full_like(t, 0.3))
    assert m["peak_abs_e_m"] == pytest.approx(a, rel=1e-9)  # at t = 0
    crossing = tau * math.log(a / TOL)  # |e| = 1 um
    assert crossing <= m["settle_time_s"] < crossing + dt + 1e-12
    assert m["settle_time_s"] in t
    # linear interpolation of an exponential: relative error below (dt / tau)^2 / 8
    rel = (dt / tau) ** 2 / 8 + 1e-9
    for when, key in ((2.2, "abs_e_at_2.2s_m"), (2.5, "abs_e_at_2.5s_m"), (2.0, "abs_e_at_2s_m"),
                      (3.0, "abs_e_at_3s_m")):
        assert m[key] == pytest.approx(a * math.exp(-when / tau), rel=rel), key
    assert m["chatter_rms_V"] == pytest.approx(0.0, abs=1e-12)  # a constant command
    assert m["limit_cycle"] is False
    assert m["iae_m_s"] == pytest.approx(a * tau * (1 - math.exp(-3.0 / tau)), rel=1e-4)
    assert "load_peak_abs_e_m" not in m and "load_chatter_rms_V" not in m
    assert m["drive_std_V"] == pytest.approx(0.0, abs=1e-12)
    assert m["rms_e_after_1s_m"] == pytest.approx(
        a * math.sqrt(tau / 4.0 * (math.exp(-2.0 / tau) - math.exp(-6.0 / tau))), rel=0.02)
    assert rc.passes("nominal", "step-up", m) == (m["settle_time_s"] <= 1.0 and a <= 2e-6)
    assert rc.passes("model error", "step-up", m)


def test_run_metrics_with_a_load_step():
    a, tau, b, tau_load, t_load = 0.5e-3, 0.2, 30e-6, 0.05, 2.5
    t = np.arange(0.0, 4.0 + DT / 2, DT)
    e = a * np.exp(-t / tau) + np.where(t >= t_load, b * np.exp(-(t - t_load) / tau_load), 0.0)
    v = np.where(t >= t_load, 1.0, 0.3)
    m = rc.run_metrics(t, X_D + e, np.full_like(t, X_D), v, t_load)
    assert m["peak_abs_e_m"] == pytest.approx(a, rel=1e-9)
    crossing = tau * math.log(a / TOL)
    assert crossing <= m["settle_time_s"] < crossing + DT + 1e-12  # before the load step
    rest = a * math.exp(-t_load / tau)  # what is left of the step at the load (2 nm)
    assert m["load_peak_abs_e_m"] == pytest.approx(b + rest, rel=1e-9)
    fastest = tau_load * math.log(b / TOL)
    slowest = tau_load * math.log((b + rest) / (TOL - rest))
    assert fastest <= m["load_recovery_s"] < slowest + DT + 1e-9
    assert m["abs_e_at_2.2s_m"] == pytest.approx(a * math.exp(-2.2 / tau), rel=1e-5)
    at = 2.5 - t_load
    assert m["abs_e_at_2.5s_m"] == pytest.approx(b * math.exp(-at / tau_load) + rest, rel=1e-5)
    # command constant before the load (chatter) and after the recovery (load chatter)
    assert m["chatter_rms_V"] == pytest.approx(0.0, abs=1e-12)
    assert m["load_chatter_rms_V"] == pytest.approx(0.0, abs=1e-12)
    assert rc.passes("load", "load-step", dict(m, load_recovery_s=0.1))
    assert not rc.passes("load", "load-step", rc.run_metrics(
        t, X_D + 2 * e, np.full_like(t, X_D), v, t_load))  # 60 um: beyond 36 um


def test_noise_is_no_limit_cycle_but_a_relay_is():
    """White drive noise of 10 mV swings by more than the 50 mV threshold over 500 samples:
    not a cycle. A +-0.3 V relay at 20 Hz with the error inside 1 um is one."""
    t = np.arange(0.0, 3.0 + DT / 2, DT)
    noise = 0.01 * np.random.default_rng(1).standard_normal(t.size)
    assert np.ptp(noise[t >= 2.5]) > 0.05
    assert not metrics.oscillates(t, np.zeros_like(t), noise)
    relay = 0.3 * np.sign(np.sin(2 * np.pi * 20 * t))
    assert metrics.oscillates(t, np.zeros_like(t), relay + noise)


def test_load_chatter_is_measured_after_the_recovery_window():
    t = np.arange(0.0, 4.0 + DT / 2, DT)
    e = 2e-6 * np.exp(-t / 0.05)
    square = 0.01 * np.where(np.arange(t.size) % 2 == 0, 1.0, -1.0)  # +-10 mV every sample
    late = np.where(t >= 2.5 + 0.5, square, 0.0)    # only after the 0.5 s recovery window
    m = rc.run_metrics(t, X_D + e, np.full_like(t, X_D), late, 2.5)
    assert m["chatter_rms_V"] == pytest.approx(0.0, abs=1e-12)
    # about its 21-sample moving average (+-0.48 mV) an alternating +-10 mV swings by ~10 mV
    assert m["load_chatter_rms_V"] == pytest.approx(0.01, rel=0.06)
    early = np.where((t >= 2.5) & (t < 3.0 - 0.05), square, 0.0)  # ends before the window
    m = rc.run_metrics(t, X_D + e, np.full_like(t, X_D), early, 2.5)
    assert m["load_chatter_rms_V"] == pytest.approx(0.0, abs=1e-12)


# ---- running, without FMUs --------------------------------------------------------------------
def test_execute_passes_the_case_and_the_sensors_and_reports_a_refusal(monkeypatch, tmp_path):
    from orchestrator.experiment import loop

    seen = {}

    def refuse(fmu_dir, controller, sets, gains, coupling, sensors):
        seen.update(controller=controller, sets=sets, gains=gains, coupling=coupling,
                    sensors=sensors)
        raise CosimError("plant refused F_c\n[Error] details on the next line")

    monkeypatch.setattr(loop, "loop_system", refuse)
    nominal = {f"plant.{n}": 10.0 for names, _ in rc.GROUPS.values() for n in names}
    case = rc.Case("step-up", (("break points", 1.3),))
    out = rc.execute(rc.Config("adaptive", "paper", "jacobi", "realistic"), case, tmp_path,
                     nominal)
    assert out == {"error": "plant refused F_c"}
    assert seen == {"controller": "adaptive", "gains": "paper", "coupling": "jacobi",
                    "sensors": "realistic", "sets": {"plant": {"b_r": 13.0, "b_l": 13.0}}}
    rc.execute(rc.Config("pid", "default", "plant-first"), rc.Case("step-down"), tmp_path,
               nominal)
    assert seen["sets"] == {"plant": {}} and seen["coupling"] == "gauss-seidel"


def test_run_all_runs_equal_start_values_once(monkeypatch, tmp_path, capsys):
    from orchestrator.studies import sampling

    calls = []

    def fake(config, case, fmu_dir, nominal, csv_dir=None):
        calls.append((config, case))
        return {"metrics": {"peak_abs_e_m": 1e-5 * len(calls), "settle_time_s": 1.0}}

    monkeypatch.setattr(sampling, "nominal_values", lambda *paths: {})
    monkeypatch.setattr(rc, "execute", fake)
    up = rc.Case("step-up")
    runs = [(rc.Config("pid", "default"), up), (rc.Config("pid", "paper"), up),
            (rc.Config("adaptive", "default"), up),
            (rc.Config("adaptive", "default", "jacobi"), up),
            (rc.Config("adaptive", "default", "jacobi", "ideal"), up),   # the same, given
            (rc.Config("adaptive", "default", "jacobi", "realistic"), up)]
    pid_same = gain_set("pid", "paper") == gain_set("pid", "default")
    out = rc.run_all(runs, tmp_path)
    assert len(calls) == 4 + (not pid_same)
    assert set(out) == set(runs)
    assert out[runs[3]] is out[runs[4]] and out[runs[3]] is not out[runs[5]]
    assert (out[runs[0]] is out[runs[1]]) == pid_same
    assert capsys.readouterr().err.count("peak 10 um") == 1  # progress: one line per run


# ---- formatting -------------------------------------------------------------------------------
def test_fmt_um():
    assert rc.fmt_um(math.nan) == "n/a" and rc.fmt_um(None) == "n/a"
    assert rc.fmt_um(math.inf) == "never"
    assert rc.fmt_um(12.345e-6) == "12.3"    # 3 significant digits
    assert rc.fmt_um(20e-6) == "20"
    assert rc.fmt_um(0.5e-6) == "0.5"
    assert rc.fmt_um(123.4e-6) == "123"
    assert rc.fmt_um(1234.4e-6) == "1234"    # whole numbers from 1000 um
    assert rc.fmt_um(-3e-3) == "-3000"


def test_fmt_s():
    assert rc.fmt_s(math.inf) == "never" and rc.fmt_s(math.nan) == "n/a"
    assert rc.fmt_s(2.0) == "2.000" and rc.fmt_s(1.23456) == "1.235" and rc.fmt_s(0.0) == "0.000"


def test_fmt_mv_and_yes():
    assert rc.fmt_mv(math.nan) == "n/a"
    assert rc.fmt_mv(0.0042) == "4.2" and rc.fmt_mv(0.012345) == "12.3"
    assert rc.fmt_mv(1.5) == "1500" and rc.fmt_mv(-2.25) == "-2250"
    assert rc.fmt_mv(math.inf) in ("inf", "never", "n/a")  # not a number, whatever the word
    assert (rc.yes(True), rc.yes(False), rc.yes(np.bool_(True))) == ("yes", "no", "yes")


def test_fmt_near_a_thousand_is_a_whole_number():
    assert rc.fmt_um(999.7e-6) == "1000"
    assert rc.fmt_mv(0.9997) == "1000"
