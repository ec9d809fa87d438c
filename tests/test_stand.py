"""fmu_plant.stand: the electrode in the roll gap, equation by equation."""
import math

import pytest
from scipy.optimize import brentq

from fmu_plant import stand
from orchestrator.experiment import files

P = {**stand.DEFAULTS}
S_C = stand.solid_thickness(P)


@pytest.mark.parametrize("electrode", files.shipped("electrodes"))
def test_the_shipped_electrodes_are_valid_stand_parameters(electrode):
    data = files.read_json(files.DATA / "electrodes" / f"{electrode}.json", "electrode")
    values = {k: v for k, v in data.items() if k in stand.DEFAULTS}
    assert stand.validate_parameters({**stand.DEFAULTS, **values}) == []


def test_a_coating_weight_that_would_reach_zero_is_refused():
    """At cw_amplitude 2 the entry coating weight went below zero (H = -150 um), at 1 its first
    zero was a ZeroDivisionError in exit_state: both are impossible parameters now."""
    for amplitude in (1.0, 2.0):
        errors = stand.validate_parameters({**P, "cw_amplitude": amplitude})
        assert any("cw_amplitude" in e and "must be < 1" in e for e in errors)
    assert stand.validate_parameters({**P, "cw_amplitude": 0.999}) == []


def test_target_problem_names_what_the_strip_cannot_be_rolled_to():
    assert stand.target_problem(124e-6, P) is None
    assert "infinite line load" in stand.target_problem(stand.t_min(P), P)
    H = stand.entry_thickness(S_C, P)
    assert "thicker than the entry strip" in stand.target_problem(H * 1.01, P)
    assert stand.target_problem(H, P) is None


def test_meyer_porosity_law_limits_and_scale():
    eps_0, eps_min, gamma = 0.5, 0.2, 1e6
    assert stand.porosity(0.0, eps_0, eps_min, gamma) == eps_0
    assert stand.porosity(1e12, eps_0, eps_min, gamma) == pytest.approx(eps_min)
    # one compaction resistance of line load removes 1 - 1/e of the compressible porosity
    assert stand.porosity(gamma, eps_0, eps_min, gamma) == pytest.approx(
        eps_min + (eps_0 - eps_min) / math.e)


@pytest.mark.parametrize("S", [40e-6, 64e-6, 100e-6, 150e-6])
def test_force_is_the_exact_root_of_mill_and_material(S):
    F, h_gap, k = stand.solve_force(S, S_C, P)
    g = lambda f: S + f / P["M"] - stand.material_thickness(f, S_C, P)[0]  # noqa: E731
    reference = brentq(g, 0.0, P["M"] * (stand.entry_thickness(S_C, P) - S), xtol=1e-12, rtol=1e-15)
    assert F == pytest.approx(reference, rel=1e-12)
    assert h_gap == pytest.approx(stand.material_thickness(F, S_C, P)[0], rel=1e-13, abs=1e-18)
    # a cold start and a start from far away give the same root
    assert stand.solve_force(S, S_C, P, guess=1e12)[0] == pytest.approx(F, rel=1e-13)


def test_no_contact_no_force():
    H = stand.entry_thickness(S_C, P)
    assert stand.solve_force(H, S_C, P) == (0.0, H, 0.0)
    assert stand.solve_force(H + 1e-6, S_C, P)[0] == 0.0
    F, _, _ = stand.solve_force(H - 1e-9, S_C, P)
    assert 0.0 < F < P["M"] * 1e-9


def test_mass_is_conserved_in_the_coating():
    F, h_gap, _ = stand.solve_force(60e-6, S_C, P)
    h, eps, rho_c = stand.exit_state(F, h_gap, S_C, P)
    coat = (h - P["t_foil"]) / P["sides"]
    assert coat * (1.0 - eps) == pytest.approx(S_C, rel=1e-12)  # solid thickness unchanged
    assert eps == pytest.approx(stand.porosity(F / P["width"], P["eps_0"], P["eps_min"],
                                               P["gamma_c"]), rel=1e-12)
    assert rho_c == pytest.approx(P["rho_solid"] * (1 - eps))


def test_springback_recovers_its_fraction_of_the_compaction():
    p = {**P, "springback": 0.1}
    F, h_gap, _ = stand.solve_force(60e-6, S_C, p)
    h, eps, _ = stand.exit_state(F, h_gap, S_C, p)
    H = stand.entry_thickness(S_C, p)
    assert h - h_gap == pytest.approx(0.1 * (H - h_gap), rel=1e-12)
    assert eps > stand.exit_state(F, h_gap, S_C, P)[1]


def test_stiffness_is_the_derivative_of_the_force_in_x():
    S, dx = 64e-6, 1e-9
    F, _, k = stand.solve_force(S, S_C, P)
    plus, minus = stand.solve_force(S - dx, S_C, P)[0], stand.solve_force(S + dx, S_C, P)[0]
    assert k == pytest.approx((plus - minus) / (2 * dx), rel=1e-6)
    assert P["M"] / 2 < k < P["M"]  # mill and strip in series: softer than the mill alone


def test_the_linearised_load_misses_only_a_second_order_term():
    S = 64e-6
    r1 = stand.coupling_residual(S, S_C, P, 1e-6)
    r2 = stand.coupling_residual(S, S_C, P, 0.5e-6)
    assert r1 / r2 == pytest.approx(4.0, rel=0.02)
    assert abs(r1) < 1e-3 * stand.solve_force(S, S_C, P)[2] * 1e-6 * 10


def test_gaugemeter_relation_and_gap_sign():
    profile = stand.coating_profile(P)
    a = stand.roll_dict(1.0e-3, 0.0, P, profile)
    b = stand.roll_dict(1.001e-3, 0.0, P, profile)
    assert a["S"] == pytest.approx(P["gap_offset"] - 1.0e-3)
    assert a["h_gap"] == pytest.approx(a["S"] + a["F"] / P["M"], rel=1e-14)
    assert b["F"] > a["F"] and b["h"] < a["h"]  # extending closes the gap


def test_setup_point_gives_the_target_on_the_nominal_strip():
    x, F, gain = stand.setup_point(124e-6, P)
    r = stand.roll_dict(x, 0.0, P, stand.coating_profile(P))
    assert r["h"] == pytest.approx(124e-6, rel=1e-12) and r["F"] == pytest.approx(F, rel=1e-10)
    dx = 1e-9
    h2 = stand.roll_dict(x + dx, 0.0, P, stand.coating_profile(P))["h"]
    assert gain == pytest.approx((h2 - r["h"]) / dx, rel=1e-5)
    with pytest.raises(ValueError):
        stand.setup_point(1.0, P)


def test_eccentricity_repeats_every_roll_revolution():
    p = {**P, "ecc_amplitude": 2e-6, "roll_diameter": 0.5}
    circumference = math.pi * p["roll_diameter"]
    assert stand.eccentricity(0.1 + circumference, p) == pytest.approx(stand.eccentricity(0.1, p))
    assert max(stand.eccentricity(0.001 * i, p) for i in range(2000)) == pytest.approx(2e-6, rel=1e-4)


def test_coating_weight_sine_and_seeded_profile():
    p = {**P, "cw_amplitude": 0.02, "cw_wavelength": 4.0}
    sine = stand.coating_profile(p)
    assert stand.solid_at(1.0, p, sine) == pytest.approx(S_C * 1.02)
    seeded = {**p, "cw_seed": 7.0}
    one, two = stand.coating_profile(seeded), stand.coating_profile(seeded)
    assert one == two and one != stand.coating_profile({**p, "cw_seed": 8.0})
    values = [stand.solid_at(0.01 * i, seeded, one) / S_C - 1 for i in range(4000)]
    assert max(map(abs, values)) <= 0.02 and max(values) - min(values) > 0.005


@pytest.mark.parametrize("change, word", [
    ({"eps_0": 1.0}, "eps_0"), ({"eps_0": 0.0}, "eps_0"), ({"eps_min": 0.5}, "eps_min"),
    ({"eps_min": 0.6}, "eps_min"), ({"M": 0.0}, "M"), ({"M": -1e9}, "M"),
    ({"width": -0.3}, "width"), ({"sides": 3.0}, "sides"), ({"springback": 1.0}, "springback")])
def test_impossible_parameters_are_named(change, word):
    errors = stand.validate_parameters({**P, **change})
    assert errors and word in errors[0]
