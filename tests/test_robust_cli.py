"""`synth robust`: Monte-Carlo robustness of committed controllers over plant perturbations."""
import pytest

from synth.errors import InputError
from synth.robust import parse_perturbation, robustness_report


def test_parse_perturbation():
    assert parse_perturbation("gain:20") == ("gain", 0.2, None)
    assert parse_perturbation("rounding:4") == ("rounding", None, 4)
    assert parse_perturbation("interval") == ("interval", None, None)
    for bad in ("gain", "gain:200", "rounding:x", "spin:3"):
        with pytest.raises(InputError):
            parse_perturbation(bad)


def test_report_on_nominal_sized_set_passes_and_large_gain_fails():
    # members within 1e-6 of the model: the designs sit on their binding limits, so the set must be that small
    small = robustness_report("specs/ipmc3-position-lqr.yaml", "controllers", "gain", 1e-6, 5, 0)
    assert small["passed"] and small["passed_members"] == 5 and small["fraction_lower_bound"] == pytest.approx(0.05 ** (1 / 5))
    big = robustness_report("specs/ipmc1-position-pid.yaml", "controllers", "gain", 0.5, 20, 0)
    assert not big["passed"] and big["passed_members"] < 20
    assert big["worst_member"]["failures"]
    assert not big["worst_member"]["passed"]


def test_the_printed_breakdown_counts_physics_apart_and_every_member_in_the_fraction():
    """`synth robust`'s text: members that cannot reach a level are named apart (with how many pass all the same),
    the per-requirement lines (count, worst value, its member) are of the other failing members, and a gain set's
    proven interval of plant-gain factors is stated against the set's range."""
    from synth.cli import breakdown_lines, gain_interval_line
    from synth.verify.montecarlo import failure_breakdown
    fail = lambda v: [{"where": "s", "requirement": "undershoot", "step": 0, "value": v, "limit": 25.0,  # noqa: E731
                       "unit": "%", "kind": "max"}]
    members = [{"member": "p~gain[0]x0.8", "passed": False, "failed": [], "unreachable_levels": [0.8]},
               {"member": "p~gain[1]x0.9", "passed": True, "failed": [], "unreachable_levels": [0.8]},
               {"member": "p~gain[2]x1.1", "passed": False, "failed": fail(27.0), "unreachable_levels": []},
               {"member": "p~gain[3]x1.2", "passed": False, "failed": fail(29.6), "unreachable_levels": []},
               {"member": "p~gain[4]x1.0", "passed": True, "failed": [], "unreachable_levels": []}]
    lines = breakdown_lines(failure_breakdown(members), members)
    assert lines[0].startswith("2 member(s) cannot reach a reference level at all") and "1 of them pass" in lines[0]
    assert "p~gain[0]x0.8, p~gain[1]x0.9" in lines[0]
    assert lines[1] == "of the other 2 failing member(s), per requirement:"
    assert lines[2] == "2 fail undershoot: worst 29.6 % (p~gain[3]x1.2, s), limit <= 25 %"
    g = {"low": 0.0, "high": 3.94, "low_hz": None, "high_hz": 90.85, "set_range": [0.8, 1.2],
         "set_range_proven_stable": True, "statement": ""}
    assert gain_interval_line(g) == ("stable for every plant-gain factor in (0, 3.94) (phase crossovers: high end at "
                                     "90.85 Hz); the set's range [0.8, 1.2] is inside it: proven stable")
    assert "NOT inside it" in gain_interval_line(dict(g, high=1.1, set_range_proven_stable=False))
