"""Conflict diagnosis: every value it reports is a value of a verified design, and its counts match its names."""
import json
import re
from dataclasses import replace

from synth.certificate import design_from_certificate
from synth.diagnosis import diagnose_conflicts
from synth.spec.load import load_problem
from synth.verify.verifier import verify

SPEC = "specs/ipmc3-position-pid.yaml"


def _designs():
    problem = load_problem(SPEC)
    lock = json.loads(open("controllers/ipmc3-position-pid.json").read())
    good = design_from_certificate(lock, problem)
    hot = json.loads(json.dumps(lock))  # the committed controller at five times its gain: it fails many requirements
    ss = hot["controller"]["state_space"]
    ss["C"] = [5.0 * c for c in ss["C"]]
    ss["D"] = [5.0 * v for v in ss["D"]] if isinstance(ss["D"], list) else 5.0 * ss["D"]
    return problem, good, design_from_certificate(hot, problem)


def test_the_best_value_is_the_verified_design_when_it_meets_every_other_requirement():
    problem, good, hot = _designs()
    strict = replace(problem, requirements=problem.requirements.replace(phase_margin_min=85.0))
    ver = verify(strict, good)
    assert [r.name for _, r in ver.failures()] == ["phase_margin"]
    # the re-solve without the phase margin returns a worse design (the hot one): the report must not quote it
    out = diagnose_conflicts(strict, good, ver, lambda pr: hot, verify)
    d = next(e for e in out if e.get("relaxed") == "phase_margin")
    pm = next(r.value for r in ver.frequency_requirements if r.name == "phase_margin")
    assert d["others_hold"] and d["best_value"] == pm
    assert f"the best phase_margin found is {pm:.4g} deg" in d["message"]


def test_a_conflict_message_counts_what_it_names():
    problem, good, hot = _designs()
    strict = replace(problem, requirements=problem.requirements.replace(phase_margin_min=85.0))
    ver = verify(strict, hot)
    out = diagnose_conflicts(strict, hot, ver, lambda pr: hot, verify)
    d = next(e for e in out if e.get("relaxed") == "phase_margin")
    others = [f"{s}: {r.name}" for s, r in ver.failures() if r.name != "phase_margin"]
    assert len(others) > 3  # enough failures that not all are listed
    m = re.search(r"still fails (\d+) other requirement\(s\) \((.*)\): ", d["message"])
    assert m and int(m.group(1)) == len(others)
    listed = m.group(2)
    assert listed.endswith(f"and {len(others) - 3} more") and listed.count(": ") == 3
