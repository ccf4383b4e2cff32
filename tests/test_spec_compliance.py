"""Spec compliance: every committed certificate still holds, and a small set of specs compiles as committed.

The full recompilation is `make compile`; here every lock in controllers/ is re-checked by
synth (`verify_locked`: the controller rebuilt from the certificate and verified again) and,
independently of synth, by tests/independent. One spec per family and a declared-infeasible
one are compiled afresh against their committed locks with every
floating-point number moved by a few units in the last place -- what another machine's
rounding does to a lock: compile must keep each lock byte for byte (it still verifies, and
the fresh design is within the lock margin of it), the fresh design must be no worse than
the committed one beyond that margin (an engine regression fails here), and the moved lock
must pass `synth verify` (the multi-plant specs, whose compiles take the longest, are pinned by
`make compile`, which prints any engine regression). One spec per family is also decided (the same fresh design) against its lock moved by
1e-10 relative.
"""
import json
import math
from pathlib import Path

import numpy as np
import pytest

from synth.certificate import design_from_certificate
from synth.diagnosis import load_limit_cache
from synth.lock import LOCK_MARGIN, decide_lock, read_lock
from synth.pipeline import solve_problem, verify_locked, write_compiled
from synth.spec.load import load_problem
from synth.verify.verifier import verify

ROOT = Path(__file__).resolve().parents[1]
SPECS = sorted((ROOT / "specs").glob("*.yaml"))
LOCKS = {p.stem: json.loads(p.read_text()) for p in sorted((ROOT / "controllers").glob("*.json"))}
# one per family and a declared-infeasible one
COMPILED = ["ipmc2-force-pid", "ipmc-position-ct-lqr", "ipmc3-position-mpc", "ipmc3-position-pid-1mm"]
FINGER_SPECS = [f"ipmc{i}-{q}-{fam}" for i in (1, 2, 3) for q in ("position", "force") for fam in ("pid",)] + \
    [f"ipmc{i}-position-{fam}" for i in (1, 2, 3) for fam in ("lqr", "mpc")] + \
    [f"ipmc{i}-force-{fam}" for i in (2, 3) for fam in ("lqr", "mpc")]


def test_every_spec_has_a_lock():
    assert len(SPECS) >= 8
    assert {s.stem for s in SPECS} == set(LOCKS)


# the -robust specs' locks (three 100-member sets each) are re-verified by test_spec_compliance_robust.py, a file of
# its own so that the suite's two processes share the work
NOMINAL_SPECS = [s for s in SPECS if not s.stem.endswith("-robust")]


@pytest.mark.parametrize("spec", NOMINAL_SPECS, ids=[s.stem for s in NOMINAL_SPECS])
def test_committed_certificate_still_verifies(spec):
    ok, msgs = verify_locked(spec.relative_to(ROOT), ROOT / "controllers")
    assert ok, msgs


ONE_PER_FAMILY = ["ipmc2-force-pid", "ipmc-position-ct-lqr", "ipmc3-position-mpc"]


def moved(obj, how: str):
    """Every finite nonzero float of a JSON document moved: ``ulp`` by three units in the last place, ``rel`` by 1e-10."""
    if isinstance(obj, float) and math.isfinite(obj) and obj != 0.0:
        if how == "ulp":
            return float(np.nextafter(np.nextafter(np.nextafter(obj, math.inf), math.inf), math.inf))
        return obj * (1.0 + 1e-10)
    if isinstance(obj, dict):
        return {k: moved(v, how) for k, v in obj.items()}
    if isinstance(obj, list):
        return [moved(v, how) for v in obj]
    return obj


def _compile_against_moved_locks(out: Path, stems, how: str) -> dict:
    """``synth compile`` of each spec against its lock moved ``how`` (compile_spec's steps, the solve kept)."""
    ctl = out / "controllers"
    ctl.mkdir(parents=True)
    for s in stems:
        (ctl / f"{s}.json").write_text(json.dumps(moved(LOCKS[s], how), indent=2) + "\n")
    before = {s: (ctl / f"{s}.json").read_bytes() for s in stems}
    items = {}
    for s in stems:
        path = f"specs/{s}.yaml"
        problem = load_problem(path)
        outcome = solve_problem(problem, limit_cache=load_limit_cache(ctl), lock=read_lock(ctl / f"{s}.json"))
        items[s] = (write_compiled(path, problem, outcome, out / "build", ctl, report=False), before[s], ctl, problem,
                    outcome.fresh)
    return items


@pytest.fixture(scope="module")
def fresh(tmp_path_factory):
    return _compile_against_moved_locks(tmp_path_factory.mktemp("compliance"), COMPILED, "ulp")


@pytest.fixture(scope="module")
def fresh_rel(fresh, tmp_path_factory):
    """The locks moved by 1e-10 relative, decided against the fresh designs of the ulp compiles (the solve does
    not depend on the lock; what keeps or replaces it is :func:`synth.lock.decide_lock`)."""
    ctl = tmp_path_factory.mktemp("compliance-rel") / "controllers"
    ctl.mkdir()
    items = {}
    for s in ONE_PER_FAMILY:
        _, _, _, problem, fresh_cert = fresh[s]
        lock = moved(LOCKS[s], "rel")
        (ctl / f"{s}.json").write_text(json.dumps(lock, indent=2) + "\n")
        fresh_ver = verify(problem, design_from_certificate(fresh_cert, problem))
        items[s] = (decide_lock(problem, lock, fresh_cert, fresh_ver), ctl)
    return items


def _kept_and_verified(item, stem):
    res, before, ctl, _, _ = item
    assert res.ok and res.certificate["verdict"] == LOCKS[stem]["verdict"]
    assert res.lock is not None and res.lock.action == "keep", res.lock and res.lock.reason
    assert not res.lock_written and (ctl / f"{stem}.json").read_bytes() == before
    ok, msgs = verify_locked(f"specs/{stem}.yaml", ctl)
    assert ok, msgs
    # build/ shows the committed (moved) design, re-verified: its certificate is the lock plus build-only fields
    build = json.loads((ctl.parent / "build" / stem / "controller.json").read_text())
    assert build["controller"] == json.loads(before)["controller"] and build["lock"]["action"] == "keep"
    assert build["versions"]["numpy"] == np.__version__


@pytest.mark.parametrize("stem", COMPILED)
def test_compile_keeps_a_lock_moved_by_a_few_ulps_and_it_verifies(fresh, stem):
    _kept_and_verified(fresh[stem], stem)


@pytest.mark.parametrize("stem", ONE_PER_FAMILY)
def test_compile_keeps_a_lock_moved_by_1e_10_and_it_verifies(fresh_rel, stem):
    dec, ctl = fresh_rel[stem]
    assert dec.action == "keep" and dec.regression is None, dec.reason
    ok, msgs = verify_locked(f"specs/{stem}.yaml", ctl)
    assert ok, msgs


@pytest.mark.parametrize("stem", COMPILED)
def test_the_fresh_design_is_no_worse_than_the_committed_one(fresh, stem):
    """The engine regression check: today's engine must reach the committed objective within the lock margin."""
    d = fresh[stem][0].lock
    assert d.regression is None, d.regression
    c, f = d.committed_objective, d.fresh_objective
    if math.isfinite(c):
        assert f <= c * (1 + LOCK_MARGIN), (f, c)
    else:
        assert not math.isfinite(f)


def test_shared_specs_name_every_finger():
    for stem, fingers in (("ipmc-position-shared-pid", "position"), ("ipmc-position-shared-lqr", "position"),
                          ("ipmc-force-shared-pid", "force")):
        cert = LOCKS[stem]
        assert {p["name"] for p in cert["plants"]} == {f"ipmc{i}-{fingers}" for i in (1, 2, 3)}
        assert {s["plant"] for s in cert["verification"]["scenarios"]} == {f"ipmc{i}-{fingers}" for i in (1, 2, 3)}
        assert cert["passed"]


def test_uncertainty_reports_carry_fraction_bound_and_worst_member():
    for stem in ("ipmc1-position-pid", "ipmc1-position-robust"):
        for u in LOCKS[stem]["verification"]["uncertainty"]:
            assert u["samples"] == len(u["members"]) and 0 <= u["fraction_lower_bound"] <= u["fraction"] <= 1
            assert u["passed_members"] == sum(m["passed"] for m in u["members"])
            assert u["worst_member"]["member"] in {m["member"] for m in u["members"]}
    rob = LOCKS["ipmc1-position-robust"]["verification"]["uncertainty"][0]
    assert rob["requirement"]["passed"] and rob["fraction_lower_bound"] >= 0.9
    # design members come from a stream of their own: none of them is among the verified members
    design = {tuple(p["num"]) for p in LOCKS["ipmc1-position-robust"]["plants"] if p["role"] == "design_sample"}
    assert design and not design & {tuple(m["num"]) for m in rob["members"]}


@pytest.mark.parametrize("stem", FINGER_SPECS)
def test_each_finger_spec_saturates_long_enough_to_exercise_anti_windup(stem):
    cert = LOCKS[stem]
    longest = max(s["metrics"]["saturated_time_s"] for s in cert["verification"]["scenarios"])
    assert longest >= 0.2, f"{stem}: the voltage is at a limit for at most {longest:.3f} s"


@pytest.mark.parametrize("stem", sorted(LOCKS))
def test_saturated_mode_holds_the_limit(stem):
    c = LOCKS[stem]["controller"]
    if c["type"] == "pid":
        assert 0.0 <= c["saturated_mode_factor"] < 1.0, c["saturated_mode_factor"]
        assert c["saturated_mode_factor"] == pytest.approx(1 - c["Ts"] * c["Ka"] * c["Kc"] * c["Ki"], rel=1e-12,
                                                           abs=1e-15)
    else:
        assert c["saturated_mode_sound"], c.get("saturated_mode_eigenvalues")


# Not the spoon fingers: their physical limit (about 8 ms for the 1 V step) comes from the models' gain of
# ~1000 per V at 20-30 Hz, a resonance far outside the 0.01-1 Hz band they were identified in, which no
# design that keeps its crossovers' phase margin can use; the bound says nothing about the finger there.
# The -robust designs trade settling for every member of their sets (their certificates state the price against
# the nominal design): ipmc1-position-robust settles its 0.65 mm step in 3.4 times the limit of the nominal model.
@pytest.mark.parametrize("stem", [s for s in sorted(LOCKS) if "position" in s and "1mm" not in s and "spoon" not in s
                                  and not s.endswith("-robust")])
def test_position_designs_within_three_times_the_physical_limit_on_their_largest_step(stem):
    cert = LOCKS[stem]
    steps = [(abs(st["to"] - st["from"]), st) for s in cert["verification"]["scenarios"] for st in s["metrics"]["steps"]]
    size = max(a for a, _ in steps)
    for a, st in steps:
        if a == size and st.get("settling_multiple") is not None:
            assert st["settling_multiple"] <= 3.0, (st["to"], st["settling_multiple"])


def test_locks_hold_no_machine_dependent_fields():
    for stem, cert in LOCKS.items():
        text = json.dumps(cert)
        assert "timing" not in cert and "wall_s" not in text and "other_designs" not in cert, stem
        assert "Infinity" not in text and "NaN" not in text, stem
