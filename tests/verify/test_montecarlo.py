"""Monte-Carlo verification: Clopper-Pearson bounds and member reports."""
import json

import pytest

from synth.certificate import design_from_certificate
from synth.spec.load import load_problem
from synth.spec.schema import UncertaintySet
from synth.verify.montecarlo import clopper_pearson_lower, uncertainty_report, verify_members
from synth.verify.verifier import verify
from synth.plant.uncertainty import perturbed_plants


def test_clopper_pearson_known_values():
    # all n successes: lower bound = alpha^(1/n)
    assert clopper_pearson_lower(50, 50, 0.95) == pytest.approx(0.05 ** (1 / 50))
    assert clopper_pearson_lower(0, 10) == 0.0
    # 50/100 at 95 %: the exact one-sided bound is 0.4137 (beta quantile)
    assert clopper_pearson_lower(50, 100) == pytest.approx(0.4137, abs=5e-4)


def test_member_summaries_match_direct_verification():
    problem = load_problem("specs/ipmc1-position-pid.yaml")
    cert = json.load(open("controllers/ipmc1-position-pid.json"))
    members = perturbed_plants(problem.plant, "gain", 6, seed=5, amount=0.3)
    rows = verify_members(problem, cert, members)
    design = design_from_certificate(cert, problem)
    for m, row in zip(members, rows):
        v = verify(problem.with_plant(m), design)
        assert row["passed"] == v.passed and row["member"] == m.name
    cfg = UncertaintySet(perturb="gain", amount="30 %", samples=6, seed=5, min_pass_fraction="99 %")
    rep = uncertainty_report("g", problem.plant.name, cfg, rows)
    k = sum(r["passed"] for r in rows)
    assert rep["passed_members"] == k and rep["fraction"] == k / 6
    assert rep["requirement"]["passed"] is False  # 6 samples can never show 99 % at 95 % confidence


def test_the_breakdown_says_why_members_fail_and_counts_physics_apart():
    """ipmc2-position-pid under gain +/-20 %: a lower gain cannot hold the 0.8 mm step at 3 V at all (counted apart,
    named), a higher one costs phase margin and undershoot; the batch path agrees with the exact verifier."""
    from synth.robust import robustness_report
    rep = robustness_report("specs/ipmc2-position-pid.yaml", "controllers", "gain", 0.2, 40, 7)
    b = rep["breakdown"]
    members = {m["member"]: m for m in rep["members"]}
    problem = load_problem("specs/ipmc2-position-pid.yaml")
    top = max(abs(ev.value) for sc in problem.scenarios for ev in sc.events)
    unreachable = {n for n, m in members.items() if m["dc_gain"] * problem.u_max < top - 1e-12}
    assert unreachable and set(b["unreachable"]["names"]) == unreachable and b["unreachable"]["members"] == len(unreachable)
    assert b["failing_members"] == rep["samples"] - rep["passed_members"]
    assert rep["passed_members"] == sum(m["passed"] for m in members.values())  # every member still counts
    rest = [m for n, m in members.items() if not m["passed"] and n not in unreachable]
    assert rest
    for row in b["by_requirement"]:
        failing = [m for m in rest if any(f["requirement"] == row["requirement"] for f in m["failed"])]
        assert row["members"] == len(failing) and row["worst_member"] in {m["member"] for m in failing}
        vals = [f["value"] for m in failing for f in m["failed"] if f["requirement"] == row["requirement"]]
        assert row["worst_value"] == (max(vals) if row["kind"] == "max" else min(vals))
    assert {f["requirement"] for m in rest for f in m["failed"]} == {r["requirement"] for r in b["by_requirement"]}
    # the batch summaries (linear controllers) name the same failures as the exact verifier, member by member
    cert = json.load(open("controllers/ipmc2-position-pid.json"))
    design = design_from_certificate(cert, problem)
    plants = perturbed_plants(problem.plant, "gain", 40, seed=7, amount=0.2)
    for p in plants[:8]:
        v = verify(problem.with_plant(p), design)
        assert {(s.split("@")[0], r.name) for s, r in v.failures()} == \
            {(f["where"], f["requirement"]) for f in members[p.name]["failed"]}


def test_a_gain_set_states_the_proven_interval_of_stable_gain_factors():
    """ipmc2-position-pid under gain +/-20 %: the phase crossovers prove the loop stable for every factor in
    (0, 3.94), which holds the set's range [0.8, 1.2]; no member of the set is unstable, as proven."""
    from synth.robust import robustness_report
    rep = robustness_report("specs/ipmc2-position-pid.yaml", "controllers", "gain", 0.2, 4, 7)
    gi = rep["gain_interval"]
    assert gi["low"] == 0.0 and gi["high"] == pytest.approx(3.9362, rel=1e-4)
    assert gi["high_hz"] == pytest.approx(90.85, rel=1e-3) and gi["set_range"] == [0.8, 1.2]
    assert gi["set_range_proven_stable"] is True and "90.8513 Hz" in gi["proven_by"]
    assert not any(f["requirement"] == "closed_loop_stable" for m in rep["members"] for f in m["failed"])


def test_verify_compares_a_recorded_gain_interval_and_accepts_a_certificate_without_one():
    from synth.lock import _gain_interval_changes
    now = {"name": "g", "gain_interval": {"low": 0.0, "high": 3.9362071321864334, "set_range_proven_stable": True}}
    assert _gain_interval_changes(now, {"name": "g"}) == []  # recorded before the interval was
    close = dict(now["gain_interval"], high=3.9362071321864334 * (1 + 1e-9))
    assert _gain_interval_changes(now, {"gain_interval": close}) == []  # within synth verify's tolerance
    moved = _gain_interval_changes(now, {"gain_interval": dict(now["gain_interval"], high=3.95)})
    assert moved == ["uncertainty g: stable plant-gain factors end (high) at 3.9362071321864334 now, certificate "
                     "says 3.95"]
    assert "proven stable is True now" in _gain_interval_changes(
        now, {"gain_interval": dict(now["gain_interval"], set_range_proven_stable=False)})[0]
    assert _gain_interval_changes(dict(now, gain_interval=dict(now["gain_interval"], high=float("inf"))),
                                  {"gain_interval": dict(now["gain_interval"], high="inf")}) == []
