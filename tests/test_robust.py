"""Monte-Carlo robustness of committed controllers over plant perturbations."""
import pytest

from synth.plant.model import load_plant
from synth.robust import clopper_pearson_lower, perturbed_plants, robustness_report


def test_clopper_pearson_known_values():
    # all n successes: lower bound = alpha^(1/n)
    assert clopper_pearson_lower(50, 50, 0.95) == pytest.approx(0.05 ** (1 / 50))
    assert clopper_pearson_lower(0, 10) == 0.0
    assert 0.3 < clopper_pearson_lower(50, 100) < 0.5


def test_gain_members_are_seeded_and_scaled():
    p = load_plant("ipmc1-position")
    a = perturbed_plants(p, "gain", 0.1, 20, seed=3)
    b = perturbed_plants(p, "gain", 0.1, 20, seed=3)
    assert [m.dc_gain for m in a] == [m.dc_gain for m in b]
    assert all(0.9 * p.dc_gain <= m.dc_gain <= 1.1 * p.dc_gain for m in a)


def test_report_on_nominal_sized_set_passes_and_large_gain_fails():
    small = robustness_report("specs/ipmc3-position-lqr.yaml", "controllers", "gain", 0.001, 5, 0)
    assert small["passed"] == 5 and small["fraction_lower_bound"] == pytest.approx(0.05 ** (1 / 5))
    big = robustness_report("specs/ipmc1-position-pid.yaml", "controllers", "gain", 0.5, 20, 0)
    assert big["passed"] < 20
    assert big["worst_member"]["failures"]
