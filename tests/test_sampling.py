"""Parameter ranges and draws (orchestrator.studies.sampling)."""
import numpy as np
import pytest

from fmu_plant import physics
from orchestrator.master.fmi import CosimError
from orchestrator.studies.sampling import (DEFAULT_FACTORS, Range, default_ranges, draw, parse_range,
                                   unit_samples)

NOMINAL = {f"plant.{k}": v for k, v in physics.DEFAULTS.items()}


def test_absolute_and_factor_ranges():
    assert parse_range("plant.F_c=2000:3500") == Range("plant.F_c", 2000.0, 3500.0)
    assert parse_range("plant.F_c=3500:2000") == Range("plant.F_c", 2000.0, 3500.0)
    r = parse_range("plant.F_c=x0.7:x1.3", NOMINAL)
    assert (r.low, r.high) == pytest.approx((0.7 * 2500.0, 1.3 * 2500.0))
    # a negative nominal (b_l <= 0): the interval between the two products
    r = parse_range("plant.b_l=x0.7:x1.3", NOMINAL)
    assert (r.low, r.high) == pytest.approx((-0.39, -0.21))


@pytest.mark.parametrize("text", ["plant.F_c", "plant.F_c=1", "F_c=1:2", "plant.F_c=a:2",
                                  "plant.F_c=1:inf", "plant.nope=x1:x2"])
def test_malformed_ranges_are_refused(text):
    with pytest.raises(CosimError):
        parse_range(text, NOMINAL)


def test_default_ranges_are_the_model_error_ranges():
    ranges = {r.name: r for r in default_ranges(NOMINAL)}
    assert set(ranges) == set(DEFAULT_FACTORS)
    assert (ranges["plant.sigma0"].low, ranges["plant.sigma0"].high) == pytest.approx((3.5e8, 6.5e8))
    assert (ranges["plant.beta_e"].low, ranges["plant.beta_e"].high) == pytest.approx((5.6e8, 8.4e8))
    assert (ranges["plant.m_l"].low, ranges["plant.m_l"].high) == pytest.approx((0.76, 1.14))
    assert ranges["plant.b_r"].low > 0 and ranges["plant.b_l"].high < 0


def test_latin_hypercube_fills_every_stratum_once():
    n, d = 17, 5
    points = unit_samples(n, d, "lhs", np.random.default_rng(3))
    assert points.shape == (n, d) and np.all((points >= 0) & (points < 1))
    for j in range(d):  # exactly one point in each of the n strata of each dimension
        assert sorted(np.floor(points[:, j] * n).astype(int)) == list(range(n))


def test_draws_are_reproducible_and_within_the_ranges():
    ranges = default_ranges(NOMINAL)
    for method in ("lhs", "uniform"):
        a, b = draw(ranges, 40, method, seed=11), draw(ranges, 40, method, seed=11)
        assert a == b and draw(ranges, 40, method, seed=12) != a
        for sample in a:
            for r in ranges:
                assert r.low <= sample[r.name] <= r.high
    with pytest.raises(CosimError):
        draw(ranges, 3, "sobol")


def test_default_ranges_never_draw_static_below_coulomb_friction():
    from orchestrator.studies.sampling import default_ranges, draw
    from fmu_plant.physics import DEFAULTS

    ranges = default_ranges({f"plant.{k}": v for k, v in DEFAULTS.items()})
    samples = draw(ranges, 200, "uniform", seed=3)
    assert all(s["plant.F_s"] >= s["plant.F_c"] for s in samples)
    by_name = {r.name: r for r in ranges}
    assert by_name["plant.F_s"].high == 1.3 * DEFAULTS["F_s"]
