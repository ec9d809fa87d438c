"""Plant physics (fmu_plant.physics), each expectation derived from the equations, not a run."""
import math

import numpy as np
import pytest
from hypothesis import assume, given, strategies as st
from scipy.integrate import solve_ivp

from fmu_plant import physics

P = dict(physics.DEFAULTS)


def run(v_of_t, dt, t_end, params=P, F_load=0.0, x0=(0.0, 0.0, 0.0, 0.0)):
    """States at every 1 ms grid point, v held on the 1 ms grid (the same input for any dt)."""
    x, out = tuple(x0), []
    per_ms = round(1e-3 / dt)
    for k in range(round(t_end / dt)):
        v = v_of_t(math.floor(k / per_ms) * 1e-3)
        x = physics.advance(x, (v, F_load), dt, params)
        if (k + 1) % per_ms == 0:
            out.append(x)
    return np.array(out)


def varied_v(t):
    return 1.5 * math.sin(2 * math.pi * 1.3 * t) + 0.4 * math.sin(2 * math.pi * 5.1 * t) - 0.2


def test_dead_zone_is_the_contract_piecewise_map():
    m_r, m_l, b_r, b_l = 1.0, 0.95, 0.25, -0.30
    assert physics.dead_zone(1.0, m_r, m_l, b_r, b_l) == pytest.approx(0.75)
    assert physics.dead_zone(-1.0, m_r, m_l, b_r, b_l) == pytest.approx(0.95 * -0.70)
    for v in (0.0, 0.2499, -0.2999, 0.1):
        assert physics.dead_zone(v, m_r, m_l, b_r, b_l) == 0.0
    # continuous at both break points
    assert physics.dead_zone(b_r, m_r, m_l, b_r, b_l) == 0.0
    assert physics.dead_zone(b_l, m_r, m_l, b_r, b_l) == 0.0


def test_stribeck_curve_falls_from_static_to_coulomb():
    F_c, F_s, v_s, n = P["F_c"], P["F_s"], P["v_s"], P["stribeck_exponent"]
    assert physics.stribeck_force(0.0, F_c, F_s, v_s, n) == pytest.approx(F_s)
    assert physics.stribeck_force(v_s, F_c, F_s, v_s, n) == pytest.approx(F_c + (F_s - F_c) / math.e)
    assert physics.stribeck_force(50 * v_s, F_c, F_s, v_s, n) == pytest.approx(F_c)
    assert physics.stribeck_force(-v_s, F_c, F_s, v_s, n) == physics.stribeck_force(v_s, F_c, F_s, v_s, n)


def test_derivative_signs_follow_the_physics():
    base = (0.0, 0.0, 0.0, 0.0)
    # positive pump flow raises the load pressure; pressure pushes the piston out
    assert physics.derivatives(0, base, (1.0, 0.0), P)[2] > 0
    assert physics.derivatives(0, (0, 0, 1e5, 0), (0.0, 0.0), P)[1] > 0
    # the rolling load opposes extension, leakage bleeds pressure, motion compresses the oil
    assert physics.derivatives(0, base, (0.0, 1e4), P)[1] < 0
    assert physics.derivatives(0, (0, 0, 1e6, 0), (0.0, 0.0), P)[2] < 0
    assert physics.derivatives(0, (0, 1e-3, 0, 0), (0.0, 0.0), P)[2] < 0
    # bristles deflect with the motion, and friction opposes it
    dx = physics.derivatives(0, (0, 1e-3, 0, 0), (0.0, 0.0), P)
    assert dx[3] > 0 and dx[1] < 0


def test_friction_settles_on_the_stribeck_curve_at_constant_velocity():
    for w in (2e-4, 1e-3, 2e-3, 5e-3, -1e-3):
        g = physics.stribeck_force(w, P["F_c"], P["F_s"], P["v_s"], P["stribeck_exponent"]) / P["sigma0"]
        z_ss = math.copysign(g, w)
        assert physics.bristle_rate(w, z_ss, P) == pytest.approx(0.0, abs=1e-12)
        expected = math.copysign(g * P["sigma0"], w) + P["sigma2"] * w
        assert physics.friction_force(w, z_ss, P) == pytest.approx(expected)
        assert physics.steady_friction(w, P) == pytest.approx(expected)


def test_steady_velocity_from_the_flow_balance():
    # v = 1 V: u = m_r (1 - b_r); A_c xdot = D_p K_m u - C_t p_L, A_c p_L = F_f(xdot)
    xdot = physics.steady_velocity(1.0, 0.0, P)
    p_L = physics.steady_friction(xdot, P) / P["A_c"]
    assert xdot == pytest.approx((P["D_p"] * P["K_m"] * P["m_r"] * 0.75 - P["C_t"] * p_L) / P["A_c"])
    assert xdot == pytest.approx(0.61e-3, rel=0.02)
    # integrated, the plant reaches it once friction has broken away
    states = run(lambda t: 1.0, 1e-3, 3.0)
    assert states[-1, 1] == pytest.approx(xdot, rel=1e-6)
    assert states[-1, 2] == pytest.approx(p_L, rel=1e-5)


def test_hydraulic_natural_frequency():
    omega = physics.hydraulic_natural_frequency(P)
    assert omega == pytest.approx(math.sqrt(4 * P["beta_e"] * P["A_c"] ** 2 / (P["V_t"] * P["m_c"])))
    assert omega == pytest.approx(2129.0, abs=1.0)


def test_rk4_matches_solve_ivp_on_a_varied_profile():
    ours = run(varied_v, 1e-3, 1.0)
    x, ref = np.zeros(4), []
    for k in range(1000):
        v = varied_v(k * 1e-3)
        sol = solve_ivp(lambda t, y: physics.derivatives(t, y, (v, 0.0), P), (k * 1e-3, (k + 1) * 1e-3),
                        x, method="LSODA", rtol=1e-11, atol=[1e-13, 1e-11, 1e-3, 1e-15])
        x = sol.y[:, -1]
        ref.append(x)
    ref = np.array(ref)
    assert np.max(np.abs(ours[:, 0] - ref[:, 0])) < 1e-8      # 0.01 um
    assert np.max(np.abs(ours[:, 2] - ref[:, 2])) < 100.0     # Pa


def test_result_does_not_depend_on_the_communication_step():
    coarse, fine = run(varied_v, 1e-3, 1.0), run(varied_v, 1e-4, 1.0)
    assert np.max(np.abs(coarse[:, 0] - fine[:, 0])) < 1e-8


def test_the_stiffness_bounds_are_the_linearised_rates():
    omega, damping = physics.stiffness_bounds((0.0, 0.0, 3e9, 0.0), P)
    k_oil = 4 * P["beta_e"] * P["A_c"] ** 2 / P["V_t"]
    assert omega == pytest.approx(math.sqrt((k_oil + P["sigma0"] + 3e9) / P["m_c"]))
    assert damping == pytest.approx((P["sigma1"] + P["sigma2"]) / P["m_c"]
                                    + 4 * P["beta_e"] * P["C_t"] / P["V_t"])
    # at the defaults max_substep decides; a stiff load shortens the substep to omega h = 0.45
    assert physics.largest_substep((1.0, 0.0), P) == P["max_substep"]
    stiff = physics.largest_substep((0.0, 0.0, 1e12, 0.0), P)
    assert stiff * physics.stiffness_bounds((0.0, 0.0, 1e12, 0.0), P)[0] == pytest.approx(0.45)


def test_nominal_step_is_equal_substeps_of_max_substep():
    """At the defaults no bound is active: the step is 5 RK4 substeps of 0.2 ms, the same
    result as a step of 0.2 ms taken five times."""
    state, u = (1e-4, 6e-4, 2e5, 5e-6), (1.0, 5e4)
    once = physics.advance(state, u, 1e-3, P)
    fifths = state
    for _ in range(5):
        fifths = physics.advance(fifths, u, 2e-4, P)
    assert once == pytest.approx(fifths, rel=1e-12, abs=1e-18)


LSODA_ATOL = [1e-13, 1e-11, 1e-3, 1e-15]


def lsoda(x0, u, t_end, params=P):
    """The stiff reference: LSODA at rtol 1e-11 at every millisecond (Radau agrees with it to
    1e-12 m on these cases: tests/test_physics.py::test_large_load_figures, run with -s)."""
    sol = solve_ivp(lambda t, y: physics.derivatives(t, y, u, params), (0.0, t_end), x0,
                    method="LSODA", rtol=1e-11, atol=LSODA_ATOL,
                    t_eval=np.arange(1, round(t_end / 1e-3) + 1) * 1e-3)
    return sol.y.T


def held_steps(x0, u, t_end, dt=1e-3, params=P):
    x, out = tuple(x0), []
    for _ in range(round(t_end / dt)):
        x = physics.advance(x, u, dt, params)
        out.append(x)
    return np.array(out)


MOVING = (1.98e-3, 3.96e-3, 2.34e4, 5.04e-6)   # about where 5 V for 0.5 s from rest leaves it


@pytest.mark.parametrize("start", [(0.0, 0.0, 0.0, 0.0), MOVING], ids=["rest", "moving"])
@pytest.mark.parametrize("u", [(0.0, 1e5), (0.0, 1e6), (0.0, 3.6e6), (0.0, -2e6),
                               (1.0, 2e5, 3e9, 1e-4)],
                         ids=["100kN", "1MN", "3.6MN", "-2MN", "3e9N/m"])
def test_large_loads_match_the_stiff_reference(start, u):
    """A rolling force applied at once: the piston rings at 339 Hz through the bristles' stiff
    range (|xdot| up to 0.7 m/s, bristle rate 1.5e5 1/s). Before the substep was chosen inside
    the step, 7e5 N hung, 8e5 N gave -29.7 m/s and 1 MN an OverflowError."""
    ours = held_steps(start, u, 0.02)
    ref = lsoda(start, u, 0.02)
    x_error, p_error = np.max(np.abs(ours - ref)[:, [0, 2]], axis=0)
    print(f"\n{'moving' if start[1] else 'rest'} {u}: max |x - LSODA| {x_error:.2e} m, |p_L - LSODA| {p_error:.2e} Pa over 20 ms, "
          f"peak |xdot| {np.max(np.abs(ref[:, 1])):.3g} m/s")
    assert x_error < 5e-8           # m
    assert p_error < 5e3            # Pa of up to 6e7


@pytest.mark.parametrize("F_load", [7e5, 8e5, 9e5, 1e6, 1.5e6, -2e6, 1e8])
def test_loaded_cases_from_rest_settle_on_the_leakage_flow(F_load):
    """Held from rest at v = 0 the load pressure settles at F_load / A_c (plus friction), and
    the leakage C_t p_L lets the piston creep in at C_t p_L / A_c."""
    x = held_steps((0.0, 0.0, 0.0, 0.0), (0.0, F_load), 0.3)[-1]
    creep = -P["C_t"] * x[2] / P["A_c"]
    assert x[1] == pytest.approx(creep, rel=1e-3)
    friction = physics.steady_friction(x[1], P)
    assert P["A_c"] * x[2] == pytest.approx(F_load + friction, rel=1e-5)   # 1 N left ringing


def test_a_step_beyond_the_work_bound_is_refused_with_its_cause():
    # 1e9 N from rest: 230 m/s within the first millisecond, a bristle rate of 5e7 1/s
    with pytest.raises(physics.StepRefused, match=r"bristle relaxation rate .* 1/s"):
        physics.advance((0.0, 0.0, 0.0, 0.0), (0.0, 1e9), 1e-3, P)
    # shorter communication steps take it within the bound, finite
    x = held_steps((0.0, 0.0, 0.0, 0.0), (0.0, 1e9), 1e-4, dt=1e-5)[-1]
    assert all(map(math.isfinite, x)) and x[1] < -5.0
    # a step so long that max_substep alone exceeds the bound: refused before any work
    with pytest.raises(physics.StepRefused, match=r"needs 5e\+04 substeps .* max_substep"):
        physics.advance((0.0, 0.0, 0.0, 0.0), (1.0, 0.0), 10.0, P)


def test_a_steep_stribeck_curve_cannot_overflow():
    steep = dict(P, stribeck_exponent=1e3)
    assert physics.stribeck_force(0.05, P["F_c"], P["F_s"], P["v_s"], 1e3) == P["F_c"]
    x = held_steps((0.0, 0.05, 0.0, 0.0), (5.0, 0.0), 0.01, params=steep)[-1]
    assert all(map(math.isfinite, x))


@pytest.mark.parametrize("name, value", [
    ("m_c", 0.0), ("V_t", -1.0), ("beta_e", 0.0), ("m_r", 0.0), ("m_l", -1.0), ("b_l", 0.1),
    ("b_r", -0.1), ("max_substep", 0.0), ("F_c", float("nan")), ("sigma0", 1e300)])
def test_impossible_parameters_are_named(name, value):
    errors = physics.validate_parameters({**P, name: value})
    assert len(errors) == 1 and errors[0].startswith(f"{name} = ")


def test_static_friction_below_coulomb_is_impossible():
    errors = physics.validate_parameters({**P, "F_s": 2000.0})
    assert errors and "F_s" in errors[0] and "F_c" in errors[0]
    assert physics.validate_parameters(P) == []


def test_linearised_load_is_a_spring_about_x_load():
    """``F_L = F_load + k_load (x - x_load)``: RK4 against LSODA on a spring of the stand's
    order (3e9 N/m) preloaded to 2e5 N about 0.1 mm, with 1 V on the drive. Fine substeps: this
    checks the equation, not the integrator's accuracy on the stiffer combined mode."""
    u = (1.0, 2e5, 3e9, 1e-4)
    fine = dict(P, max_substep=2e-5)
    x, ours = (0.0, 0.0, 0.0, 0.0), []
    for _ in range(200):
        x = physics.advance(x, u, 1e-3, fine)
        ours.append(x)
    sol = solve_ivp(lambda t, y: physics.derivatives(t, y, u, P), (0.0, 0.2), np.zeros(4),
                    method="LSODA", rtol=1e-11, atol=[1e-13, 1e-11, 1e-3, 1e-15],
                    t_eval=np.arange(1, 201) * 1e-3)
    assert np.max(np.abs(np.array(ours)[:, 0] - sol.y[0])) < 1e-9
    # the spring is in the force balance: at the end the pressure carries it
    F_L = 2e5 + 3e9 * (ours[-1][0] - 1e-4)
    assert P["A_c"] * ours[-1][2] == pytest.approx(F_L + physics.friction_force(
        ours[-1][1], ours[-1][3], P), rel=1e-3)


def test_two_inputs_mean_no_load_stiffness():
    state = (1e-4, 1e-3, 2e6, 1e-6)
    assert physics.derivatives(0.0, state, (1.0, 5e4), P) == \
        physics.derivatives(0.0, state, (1.0, 5e4, 0.0, 0.0), P)
    assert physics.advance(state, (1.0, 5e4), 1e-3, P) == \
        physics.advance(state, (1.0, 5e4, 0.0, 123.0), 1e-3, P)


# ---- property: any input in the declared ranges ---------------------------------------------
def magnitudes(limit, low=-9.0):
    """Either sign, every decade from 10**low up to ``limit``, its ends and 0."""
    decades = st.builds(lambda sign, e: sign * 10.0 ** e, st.sampled_from((-1.0, 1.0)),
                        st.floats(low, math.log10(limit)))
    return st.one_of(st.just(0.0), st.sampled_from((-limit, limit)), decades)


def declared_limits():
    from fmu_plant.agc_plant_fmu import AgcPlant
    return AgcPlant.INPUT_LIMITS


@st.composite
def plant_cases(draw):
    limits = declared_limits()
    u = tuple(draw(magnitudes(limits[name])) for name in physics.INPUT_NAMES)
    specs = {s.name: s for s in physics.PARAMETERS}
    params = dict(P)
    for name in draw(st.lists(st.sampled_from(sorted(specs)), max_size=3, unique=True)):
        spec = specs[name]
        value = draw(st.one_of(st.floats(0.1, 10.0).map(lambda f: f * spec.start),
                               magnitudes(spec.limit)))
        params[name] = abs(value) if spec.domain in ("positive", "nonnegative") else \
            -abs(value) if spec.domain == "nonpositive" else value
    x0 = tuple(draw(st.one_of(st.just(0.0), magnitudes(bound)))
               for bound in (1.0, 10.0, 1e8, 1e-5))
    dt = draw(st.one_of(st.just(1e-3), st.floats(1e-6, 0.1)))
    return x0, u, dt, params


@given(plant_cases())
def test_advance_returns_a_finite_state_or_refuses_for_any_declared_input(case):
    x0, u, dt, params = case
    assume(physics.validate_parameters(params) == [])
    try:
        x = physics.advance(x0, u, dt, params)
    except physics.StepRefused as refusal:
        assert "substeps" in str(refusal)
        return
    assert all(map(math.isfinite, x)), (x0, u, dt, x)


# ---- the figures the README quotes (run with -s to see them) --------------------------------
def open_loop(segments, dt):
    """States every 1 ms for ``segments`` = [(seconds, u), ...] held one after the other."""
    x, out, per_ms = (0.0, 0.0, 0.0, 0.0), [], round(1e-3 / dt)
    for seconds, u in segments:
        for k in range(round(seconds / dt)):
            x = physics.advance(x, u, dt, P)
            if (k + 1) % per_ms == 0:
                out.append(x)
    return np.array(out)


def reference(segments, method="LSODA"):
    x, out = np.zeros(4), []
    for seconds, u in segments:
        n = round(seconds / 1e-3)
        sol = solve_ivp(lambda t, y: physics.derivatives(t, y, u, P), (0.0, seconds), x,
                        method=method, rtol=1e-11, atol=LSODA_ATOL,
                        t_eval=np.arange(1, n + 1) * 1e-3)
        out.append(sol.y.T)
        x = sol.y[:, -1]
    return np.vstack(out)


def test_accuracy_figures():
    """The README's accuracy claims, measured: 1 ms against 0.1 ms communication steps and
    against LSODA/Radau at rtol 1e-11, open loop, max |x difference| over the run."""
    cases = {
        "1 V from rest, 3 s": [(3.0, (1.0, 0.0))],
        "1 V, 50 kN from t = 1 s, 3 s": [(1.0, (1.0, 0.0)), (2.0, (1.0, 5e4))],
        "1 MN from rest, 20 ms": [(0.02, (0.0, 1e6))],
    }
    figures = {}
    for name, segments in cases.items():
        coarse, fine = open_loop(segments, 1e-3), open_loop(segments, 1e-4)
        ref = reference(segments)
        figures[name] = (np.max(np.abs(coarse[:, 0] - fine[:, 0])),
                         np.max(np.abs(coarse[:, 0] - ref[:, 0])))
    radau = reference(cases["1 MN from rest, 20 ms"], "Radau")
    lsoda_vs_radau = np.max(np.abs(reference(cases["1 MN from rest, 20 ms"])[:, 0] - radau[:, 0]))
    print("\nopen loop, max |x| difference [m]   1 ms vs 0.1 ms   1 ms vs LSODA")
    for name, (steps, ref) in figures.items():
        print(f"  {name:32s} {steps:14.2e} {ref:14.2e}")
    print(f"  LSODA vs Radau on 1 MN from rest: {lsoda_vs_radau:.1e} m")
    assert figures["1 V from rest, 3 s"][1] < 3e-9                  # measured 8.0e-10
    assert figures["1 V, 50 kN from t = 1 s, 3 s"][1] < 5e-8        # measured 1.2e-8
    assert figures["1 MN from rest, 20 ms"][1] < 5e-8              # measured 7.9e-9
    assert lsoda_vs_radau < 1e-11
