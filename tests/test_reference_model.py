"""The typed forms of the hot paths: physics.Plant and physics.step, the adaptive law's default
path on reference_model.Parameters; each gives the bits of the plain-mapping path it replaces."""
import math
from types import SimpleNamespace

import pytest

from fmu_common.variables import defaults
from fmu_controller import adaptive, prefilter, reference_model
from fmu_plant import physics, sensors

PLANT = dict(physics.DEFAULTS)
LAW = defaults(adaptive.PARAMETERS)


@pytest.mark.parametrize("build", [physics.Plant, reference_model.Parameters])
def test_parameter_objects_are_read_only_mappings(build):
    values = PLANT if build is physics.Plant else LAW
    params = build(values)
    assert dict(params) == values and params["A_c"] == values["A_c"] == params.A_c
    for change in (lambda: params.__setitem__("A_c", 1.0), lambda: params.update(A_c=1.0),
                   lambda: params.pop("A_c"), lambda: params.__delitem__("A_c"),
                   lambda: params.setdefault("new", 1.0), params.popitem, params.clear):
        with pytest.raises(TypeError, match="read-only"):
            change()
    assert dict(params) == values
    assert physics.plant(params if build is physics.Plant else PLANT).A_c == PLANT["A_c"]


@pytest.mark.parametrize("u", [(1.0, 0.0), (5.0, 3.6e6), (1.0, 2e5, 3e9, 1e-4), (-2.0, 7e5)])
def test_advance_on_a_plant_gives_the_bits_of_a_plain_mapping(u):
    plant = physics.Plant(PLANT)
    x = y = (1e-4, 1e-3, 1e6, 1e-6)
    for _ in range(300):
        x = physics.advance(x, u, 1e-3, plant)
        y = physics.advance(y, u, 1e-3, PLANT)
        assert x == y


def _container(state, u):
    names = dict(zip(("x", "xdot", "p_L", "z"), state))
    names.update(zip(("v", "F_load", "k_load", "x_load"), u))
    return SimpleNamespace(**names, F_f=0.0, u=0.0, q_L=0.0)


def test_step_is_advance_then_the_output_map():
    plant = physics.Plant(PLANT)
    u = (2.0, 3e5, 4e9, 2e-4)
    s, state = _container((0.0, 0.0, 0.0, 0.0), u), (0.0, 0.0, 0.0, 0.0)
    for _ in range(200):
        assert physics.step(s, 1e-3, plant) is None
        state = physics.advance(state, u, 1e-3, PLANT)
        outputs = physics.output_values(state, u[:2], PLANT)
        assert (s.x, s.xdot, s.p_L, s.z, s.F_f, s.u, s.q_L) == outputs


def test_a_refused_step_leaves_the_container_as_it_was():
    s = _container((0.0, 0.0, 0.0, 0.0), (0.0, 1e9, 0.0, 0.0))
    before = dict(vars(s))
    refusal = physics.step(s, 1e-3, physics.Plant(PLANT))
    assert "substeps" in refusal and vars(s) == before
    with pytest.raises(physics.StepRefused, match="substeps"):
        physics.advance((0.0, 0.0, 0.0, 0.0), (0.0, 1e9), 1e-3, PLANT)


def _feedforward_reference(p, r, x_ref, z, dt, F_load, k_load):
    """Step 1 of the default law as it is written in fmu_controller.adaptive, on a mapping and
    prefilter.step (the form before the typed one)."""
    omega, A_c, m_c = p["ref_omega"], p["A_c"], p["m_c"]
    lead = p["sample_delay"] * dt
    r_a = prefilter.step(r, x_ref, omega, lead) if lead > 0.0 else r
    r_b = prefilter.step(r_a, x_ref, omega, dt)
    w = (r_b[0] - r_a[0]) / dt
    decay = abs(w) / adaptive.stribeck_g(w, p) * dt
    z_b = z * math.exp(-decay) + (w * dt * -math.expm1(-decay) / decay if decay > 1e-12
                                  else w * dt)

    def friction(z, w):
        return (p["sigma0"] * z + p["sigma1"] * (w - abs(w) / adaptive.stribeck_g(w, p) * z)
                + p["sigma2"] * w)

    F_a = friction(z, r_a[1])
    p_a = (m_c * r_a[2] + F_a + F_load + k_load * (r_a[0] - r[0])) / A_c
    p_b = (m_c * r_b[2] + friction(z_b, r_b[1]) + F_load + k_load * (r_b[0] - r[0])) / A_c
    k_p = 4.0 * p["beta_e"] / p["V_t"]
    q = (A_c * (r_b[0] - r_a[0]) + (p_b - p_a) / k_p) / dt + p["C_t"] * 0.5 * (p_a + p_b)
    return q / (p["D_p"] * p["K_m"]), z_b, F_a


@pytest.mark.parametrize("delay", [0.0, 0.5, 1.0])
def test_feedforward_follows_the_step_length_through_its_cached_matrices(delay):
    p = dict(LAW, sample_delay=delay)
    typed = reference_model.Parameters(p)
    r = prefilter.step(prefilter.at_rest(0.0), 5e-4, p["ref_omega"], 0.1)
    for dt, F, k in ((1e-3, 0.0, 0.0), (5e-4, 3e5, 4e9), (2e-3, 0.0, 0.0), (1e-3, 1e5, 0.0)):
        expected = _feedforward_reference(p, r, 5e-4, 2e-6, dt, F, k)
        assert adaptive.feedforward(typed, r, 5e-4, 2e-6, dt, F, k) == expected
        assert adaptive.feedforward(p, r, 5e-4, 2e-6, dt, F, k) == expected
        assert typed.sample_dt == dt


def _fresh(p):
    s = SimpleNamespace(F_load=0.0, k_load=0.0)
    adaptive.reset(s, p, 0.0, 0.0, 0.0, 0.0)
    return s


def test_the_default_law_on_its_parameters_gives_the_bits_of_a_plain_mapping():
    """A loop with learning windows that update (a short window), a load estimate and a step
    that changes length: the typed path and the plain mapping agree at every sample."""
    p = dict(LAW, learn_window=5.0, Gamma_u=1e3, learn_dead_zone=0.0)
    typed = adaptive.Parameters(p)
    s, t = _fresh(typed), _fresh(p)
    plant, state = physics.Plant(PLANT), (0.0, 0.0, 0.0, 0.0)
    learned = 0
    for k in range(600):
        dt = 1e-3 if k < 400 else 5e-4
        s.F_load = t.F_load = 2e5 if k > 300 else 0.0
        adaptive.update(s, typed, 5e-4, state[0], state[1], state[2], dt)
        adaptive.update(t, p, 5e-4, state[0], state[1], state[2], dt)
        assert vars(s) == vars(t)
        learned += s.theta2_hat != p["m_r"] * p["b_r"]
        state = physics.advance(state, (s.v, s.F_load), dt, plant)
    assert learned, "no learning window updated the dead band: the test would not see it"


def test_the_plant_parameters_carry_the_sensor_parameters_too():
    values = dict(PLANT, **defaults(sensors.PARAMETERS))
    plant = physics.Plant(values)
    assert sensors.is_ideal(plant) and plant["sensor_seed"] == values["sensor_seed"]
