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
    from synth.lock import report_changes
    now = {"name": "g", "gain_interval": {"low": 0.0, "high": 3.9362071321864334, "set_range_proven_stable": True}}
    assert report_changes(now, {"name": "g"}) == []  # recorded before the interval was
    close = dict(now["gain_interval"], high=3.9362071321864334 * (1 + 1e-9))
    assert report_changes(now, {"name": "g", "gain_interval": close}) == []  # within synth verify's tolerance
    moved = report_changes(now, {"name": "g", "gain_interval": dict(now["gain_interval"], high=3.95)})
    assert moved == ["uncertainty g: gain_interval.high is 3.9362071321864334 now, certificate says 3.95"]
    assert "gain_interval.set_range_proven_stable is True now" in report_changes(
        now, {"name": "g", "gain_interval": dict(now["gain_interval"], set_range_proven_stable=False)})[0]
    assert report_changes(dict(now, gain_interval=dict(now["gain_interval"], high=float("inf"))),
                          {"name": "g", "gain_interval": dict(now["gain_interval"], high="inf")}) == []
    assert report_changes(dict(now, gain_interval=dict(now["gain_interval"], high=float("inf"))),
                          {"name": "g", "gain_interval": now["gain_interval"]}) != []  # inf is not near 3.94


@pytest.fixture(scope="module")
def recorded_lock():
    """ipmc3-force-robust (a PID over three sets of 50 members), its problem and its committed design."""
    problem = load_problem("specs/ipmc3-force-robust.yaml")
    cert = json.load(open("controllers/ipmc3-force-robust.json"))
    return problem, design_from_certificate(cert, problem), cert


def _recorded(recorded_lock, edit=None):
    """What a lock check on recorded members finds in the edited record: the members' problems and the fields of
    the reports derived from them that differ from the record (as synth.lock.check_certificate reports them)."""
    import copy
    from synth.lock import VERIFY_REL_TOL, report_changes
    from synth.verify.montecarlo import recorded_uncertainty
    problem, design, cert = recorded_lock
    unc = copy.deepcopy(cert["verification"]["uncertainty"])
    if edit is not None:
        edit(unc)
    reports, problems = recorded_uncertainty(problem, design, unc, VERIFY_REL_TOL)
    by_name = {u["name"]: u for u in unc}
    changes = [m for r in reports if r["name"] in by_name for m in report_changes(r, by_name[r["name"]], False)]
    return (reports, problems + changes), cert["verification"]["uncertainty"]


def test_the_reports_derived_from_recorded_members_are_the_recorded_ones(recorded_lock, same_numbers):
    (reports, problems), recorded = _recorded(recorded_lock)
    assert problems == []
    assert [r["name"] for r in reports] == [u["name"] for u in recorded] and len(reports) == 3
    for rep, u in zip(reports, recorded):
        assert (rep["passed_members"], rep["samples"], rep["passed"]) == (u["passed_members"], u["samples"], u["passed"])
        same_numbers(rep["fraction_lower_bound"], u["fraction_lower_bound"])
        assert rep["worst_member"]["member"] == u["worst_member"]["member"]
    same_numbers(reports[0]["gain_interval"]["high"], recorded[0]["gain_interval"]["high"])  # computed again


def _member(u, i, **edit):
    u["members"][i].update(edit)


@pytest.mark.parametrize("edit, expected", [
    (lambda u: u[0]["members"][3]["num"].__setitem__(0, u[0]["members"][3]["num"][0] * 1.001),
     "gain-20pct: member ipmc3-force~gain[3]x"),
    (lambda u: u[1]["members"][7].__setitem__("dc_gain", u[1]["members"][7]["dc_gain"] * 1.01), "dc_gain"),
    (lambda u: u[2]["members"].pop(5), "rounding-4digits: the recorded members are not those the spec's seed draws"),
    (lambda u: _member(u[0], 10, passed=False), "passed is False with 0 failure(s) listed"),
    (lambda u: _member(u[0], 10, passed=2), "passed is 2, not true or false"),
    (lambda u: _member(u[0], 10, passed=False, failed=[{"where": "loop", "requirement": "phase_margin",
                                                        "step": None, "value": 70.0, "limit": 60.0, "unit": "deg",
                                                        "kind": "min"}], worst_relative_slack=-0.1),
     "listed failure phase_margin 70 is within its limit 60"),
    (lambda u: _member(u[1], 0, worst_relative_slack=-0.5), "worst relative slack -0.5 is not that of a member"),
    (lambda u: u[2]["members"][1].pop("den"), "rounding-4digits: a recorded member is unreadable (KeyError"),
    (lambda u: u[1].__setitem__("fraction_lower_bound", u[1]["fraction_lower_bound"] - 1e-4),
     "time-constant-20pct: fraction_lower_bound is"),
    (lambda u: u[1].__setitem__("fraction_lower_bound", "inf"), "time-constant-20pct: fraction_lower_bound is"),
    (lambda u: u[0].__setitem__("worst_member", u[0]["members"][0]) if u[0]["worst_member"]["member"] !=
     u[0]["members"][0]["member"] else u[0].__setitem__("worst_member", u[0]["members"][1]),
     "gain-20pct: worst_member.member is"),
    (lambda u: u[0].__setitem__("dc_gain_range", [0.0, 1.0]), "gain-20pct: dc_gain_range[0] is"),
    (lambda u: u[2]["requirement"].__setitem__("passed", not u[2]["requirement"]["passed"]),
     "rounding-4digits: requirement.passed is"),
    (lambda u: u[0].__setitem__("seed", 2), "gain-20pct: seed is 1 now, certificate says 2"),
    (lambda u: u.pop(1), "uncertainty set time-constant-20pct is not in the certificate"),
    (lambda u: u.append(dict(u[0], name="gain-30pct")), "uncertainty set gain-30pct of the certificate is not one"),
], ids=["member-num", "member-dc-gain", "member-dropped", "member-verdict", "member-verdict-not-bool",
        "member-failure-within-limit", "member-slack-sign", "member-unreadable", "bound", "bound-inf", "worst-member",
        "dc-gain-range", "requirement", "seed", "set-dropped", "set-added"])
def test_an_edited_record_of_members_is_found_without_simulating_them(recorded_lock, edit, expected):
    (_, problems), _ = _recorded(recorded_lock, edit)
    assert any(expected in m for m in problems), problems


def test_a_lock_check_on_recorded_members_finds_a_member_verdict_edited_with_its_counts(recorded_lock):
    """A member failed with the set's own numbers made consistent (the count, fraction and bound with it) is found:
    its summary lists no failure, and the worst member and the breakdown derive from the members. What recorded
    members cannot show is an edit of all of these together with a plausible failure; the simulated check does."""
    import copy
    from synth.lock import check_certificate
    problem, _, cert = recorded_lock
    bad = copy.deepcopy(cert)
    u = bad["verification"]["uncertainty"][0]
    u["members"][10]["passed"] = False
    u["passed_members"] -= 1
    u["fraction"] = u["passed_members"] / u["samples"]
    u["fraction_lower_bound"] = u["requirement"]["value"] = clopper_pearson_lower(u["passed_members"], u["samples"])
    res = check_certificate(problem, bad, members="recorded")
    assert not res.ok and res.members == "recorded"
    assert any("passed is False with 0 failure(s) listed" in m for m in res.messages), res.messages
    assert any("gain-20pct: worst_member.member is" in m for m in res.messages), res.messages
    assert check_certificate(problem, cert, ver=res.verification, members="recorded").ok
    with pytest.raises(ValueError, match="members must be"):
        check_certificate(problem, cert, ver=res.verification, members="sampled")


def test_the_simulated_check_compares_every_recorded_field_of_a_set(recorded_lock):
    """The default check (every member simulated again) finds edits of a set's derived numbers and of a member's
    record, not only of the pass count."""
    import copy
    from synth.lock import check_certificate
    problem, _, cert = recorded_lock
    bad = copy.deepcopy(cert)
    u = bad["verification"]["uncertainty"][1]
    u["fraction_lower_bound"] = 0.999
    u["members"][3]["worst_relative_slack"] = u["members"][3]["worst_relative_slack"] + 0.01
    res = check_certificate(problem, bad)
    assert not res.ok and res.members == "simulated"
    assert any("time-constant-20pct: fraction_lower_bound is" in m for m in res.messages), res.messages
    assert any("time-constant-20pct: members[3].worst_relative_slack is" in m for m in res.messages), res.messages
