"""The whole chain on small specs: certificate contents, independent re-simulation, lock files, failures."""
import csv
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from scipy.signal import lfilter

from synth.certificate import BUILD_ONLY
from synth.cli import main
from synth.pipeline import compile_spec, verify_locked
from synth.plant.library import load_plant



@pytest.fixture(scope="module")
def small(tmp_path_factory):
    d = tmp_path_factory.mktemp("small")
    res = compile_spec("tests/data/small-pid.yaml", d / "build", d / "controllers")
    return res, d


def test_certificate_has_the_contract_fields(small):
    res, d = small
    c = json.loads((d / "build" / "small-pid" / "controller.json").read_text())
    assert c["passed"] is True and res.passed
    for k in ("spec", "spec_sha256", "plant_sha256", "controller", "verification", "solver"):
        assert k in c
    ctl = c["controller"]
    assert ctl["type"] == "pid" and ctl["Ts"] == 0.004
    for k in ("num", "den", "Kc", "Kp", "Ki", "Kd", "T", "Ka"):
        assert k in ctl
    sc = c["verification"]["scenarios"][0]
    assert {"name", "plant", "csv", "metrics", "requirements", "passed"} <= set(sc)
    for r in sc["requirements"]:
        assert {"name", "limit", "value", "passed"} <= set(r)
    fr = c["verification"]["frequency"]
    assert {"phase_margin_deg", "gain_margin_db", "gain_crossover_hz"} <= set(fr)
    for k in ("backend", "status", "iterations"):
        assert k in c["solver"]
    assert c["verdict"] == "pass" and c["timing"]["wall_s"] > 0
    lock = json.loads((d / "controllers" / "small-pid.json").read_text())
    # the lock holds nothing machine-dependent: timings stay in build/
    assert "timing" not in lock and "other_designs" not in lock
    assert "wall_s" not in json.dumps(lock)
    assert {k: v for k, v in c.items() if k not in BUILD_ONLY} == lock
    # build/ records the numerical packages the numbers were computed with; the lock does not
    assert c["versions"]["numpy"] == np.__version__ and "versions" not in lock
    assert c["lock"]["action"] == "write" and c["lock"]["reason"] == "no lock was committed"


def test_csv_resimulated_from_the_published_plant_reproduces_y(small):
    _, d = small
    c = json.loads((d / "build" / "small-pid" / "controller.json").read_text())
    path = d / "build" / "small-pid" / c["verification"]["scenarios"][0]["csv"]
    with path.open() as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ["t", "r", "y", "u", "u_cmd"]
    assert all(len(v.split("e")[0].replace("-", "").replace(".", "")) <= 17 for v in rows[5])
    data = np.array(rows[1:], float)
    p = load_plant("ipmc3-position")
    num = np.concatenate([np.zeros(len(p.den) - len(p.num)), p.num])  # align powers of z for lfilter
    y = lfilter(num, p.den, data[:, 3])  # independent of synth's simulator
    assert np.max(np.abs(y - data[:, 2])) < 1e-7
    assert np.all(np.abs(data[:, 3]) <= 3.0)


def test_verify_accepts_the_lock_and_rejects_a_changed_spec(small, tmp_path):
    _, d = small
    ok, msgs = verify_locked("tests/data/small-pid.yaml", d / "controllers")
    assert ok, msgs
    spec = tmp_path / "small-pid.yaml"
    shutil.copy("tests/data/small-pid.yaml", spec)
    spec.write_text(spec.read_text().replace("overshoot_max: 20 %", "overshoot_max: 19 %"))
    ok, msgs = verify_locked(spec, d / "controllers")
    assert not ok and "changed" in msgs[0]


def test_verify_detects_a_tampered_certificate(small, tmp_path):
    _, d = small
    c = json.loads((d / "controllers" / "small-pid.json").read_text())
    c["controller"]["state_space"]["D"] *= 3.0
    (tmp_path / "small-pid.json").write_text(json.dumps(c))
    ok, msgs = verify_locked("tests/data/small-pid.yaml", tmp_path)
    assert not ok


def test_compile_twice_writes_the_same_lock_byte_for_byte(small, tmp_path):
    _, d = small
    compile_spec("tests/data/small-pid.yaml", tmp_path / "b", tmp_path / "c")
    assert (tmp_path / "c" / "small-pid.json").read_bytes() == (d / "controllers" / "small-pid.json").read_bytes()
    # every file written parses with a strict JSON parser (no bare Infinity/NaN)
    for f in list((tmp_path / "b").rglob("*.json")) + [tmp_path / "c" / "small-pid.json"]:
        json.loads(f.read_text(), parse_constant=lambda c: pytest.fail(f"{f}: non-JSON constant {c}"))


def test_an_up_to_date_lock_is_verified_not_resolved_unless_asked(small, tmp_path):
    """A second compile against the first one's lock re-verifies it and keeps it without running the engine;
    ``resolve`` designs afresh and compares (the fresh objective is recorded)."""
    _, d = small
    ctl = tmp_path / "c"
    ctl.mkdir()
    (ctl / "small-pid.json").write_bytes((d / "controllers" / "small-pid.json").read_bytes())
    kept = compile_spec("tests/data/small-pid.yaml", tmp_path / "b", ctl, report=False)
    c = kept.certificate
    assert c["lock"]["action"] == "keep" and c["lock"]["reason"].startswith("up to date")
    assert c["lock"]["fresh_objective"] is None and "solve_s" not in c["timing"] and c["timing"]["verify_s"] > 0
    assert (ctl / "small-pid.json").read_bytes() == (d / "controllers" / "small-pid.json").read_bytes()
    again = compile_spec("tests/data/small-pid.yaml", tmp_path / "b2", ctl, report=False, resolve=True).certificate
    assert again["lock"]["action"] == "keep" and again["lock"]["fresh_objective"] is not None
    # a lock that no longer verifies is re-solved even without resolve
    broken = json.loads((ctl / "small-pid.json").read_text())
    settling = next(r for r in broken["verification"]["scenarios"][0]["requirements"] if r["name"] == "settling_time")
    settling["value"] *= 1.5  # 0.2 s -> 0.3 s: far beyond the verify tolerance
    (ctl / "small-pid.json").write_text(json.dumps(broken))
    redone = compile_spec("tests/data/small-pid.yaml", tmp_path / "b3", ctl, report=False).certificate
    assert redone["lock"]["action"] == "write" and "no longer holds" in redone["lock"]["reason"]


def test_failed_compile_keeps_last_good_certificate(tmp_path, capsys):
    ctl = tmp_path / "controllers"
    ctl.mkdir()
    good = ctl / "impossible-pid.json"
    good.write_text('{"last": "good"}\n')
    code = main(["compile", "tests/data/impossible-pid.yaml", "--out", str(tmp_path / "b"), "--controllers", str(ctl)])
    out = capsys.readouterr().out
    assert code == 1
    assert "settling_time" in out and "not met" in out
    c = json.loads((tmp_path / "b" / "impossible-pid" / "controller.json").read_text())
    assert any(d["requirement"] == "settling_time_physical_limit" for d in c["diagnosis"])
    assert good.read_text() == '{"last": "good"}\n'
    assert json.loads((tmp_path / "b" / "impossible-pid" / "controller.json").read_text())["passed"] is False


def test_unreachable_reference_is_diagnosed_with_largest_position(tmp_path, capsys):
    code = main(["compile", "tests/data/unreachable-pid.yaml", "--out", str(tmp_path / "b"),
                 "--controllers", str(tmp_path / "c")])
    out = capsys.readouterr().out
    assert code == 0  # diagnosed as the spec expects
    c = json.loads((tmp_path / "b" / "unreachable-pid" / "controller.json").read_text())
    d = c["diagnosis"][0]
    assert d["requirement"] == "steady_state_reachability"
    assert d["largest_reachable"] == pytest.approx(3 * load_plant("ipmc3-position").dc_gain)
    assert "0.6757 mm" in out
    assert c["passed"] is False and c["expected_infeasible_ok"] is True and c["verdict"] == "infeasible_as_expected"
    assert (tmp_path / "c" / "unreachable-pid.json").is_file()
    # only the failures the proof entails are excused; the loop requirements hold
    for s in c["verification"]["scenarios"]:
        for r in s["requirements"]:
            assert r["passed"] or r.get("excused_by") == "steady_state_reachability", r
    assert all(r["passed"] for r in c["verification"]["frequency"]["requirements"])


def test_settling_proof_excuses_only_the_settling_requirement(tmp_path):
    code = main(["compile", "tests/data/proof-settling-pid.yaml", "--out", str(tmp_path / "b"),
                 "--controllers", str(tmp_path / "c"), "--no-report"])
    c = json.loads((tmp_path / "b" / "proof-settling-pid" / "controller.json").read_text())
    proofs = [d for d in c["diagnosis"] if d["requirement"] == "settling_time_physical_limit"]
    assert proofs and proofs[0]["limit_s"] == 0.3
    assert code == 0 and c["verdict"] == "infeasible_as_expected"
    for s in c["verification"]["scenarios"]:
        for r in s["requirements"]:
            assert r["passed"] or (r["name"] == "settling_time" and r["excused_by"] == "settling_time_physical_limit")
    # the bound is only proven up to the requirement: written as such, and no multiple is computed from it
    st = c["verification"]["scenarios"][0]["metrics"]["steps"][0]
    assert st["settling_limit"] == "> 0.3 s (proven up to the requirement)" and st["settling_multiple"] is None
    assert c["verification"]["summary"]["settling_multiple_worst"] is None
    assert main(["report", str(tmp_path / "b" / "proof-settling-pid")]) == 0
    md = (tmp_path / "b" / "proof-settling-pid" / "report.md").read_text()
    assert "| > 0.3 s (proven up to the requirement) | - |" in md


@pytest.mark.parametrize("spec", ["unreachable-and-unmet-pid", "expects-unproven-pid"])
def test_an_expectation_never_talks_a_failure_into_passing(spec, tmp_path, capsys):
    code = main(["compile", f"tests/data/{spec}.yaml", "--out", str(tmp_path / "b"),
                 "--controllers", str(tmp_path / "c"), "--no-report", "--junit", str(tmp_path / "j.xml")])
    out = capsys.readouterr().out
    assert code == 1, out
    assert not (tmp_path / "c" / f"{spec}.json").exists()
    c = json.loads((tmp_path / "b" / spec / "controller.json").read_text())
    assert c["verdict"] == "fail" and not c["expected_infeasible_ok"]
    xml = (tmp_path / "j.xml").read_text()
    assert 'failures="0"' not in xml.split("<testsuite ")[1]


# --- the lock is pinned (synth.lock.decide_lock) ----------------------------------------------------------

def _lock_dir(small, tmp_path):
    _, d = small
    ctl = tmp_path / "controllers"
    ctl.mkdir()
    shutil.copy(d / "controllers" / "small-pid.json", ctl / "small-pid.json")
    return ctl


def test_a_changed_spec_rewrites_the_lock_and_prints_the_numbers_that_changed(small, tmp_path, capsys):
    ctl = _lock_dir(small, tmp_path)
    old = json.loads((ctl / "small-pid.json").read_text())
    spec = tmp_path / "small-pid.yaml"
    spec.write_text(Path("tests/data/small-pid.yaml").read_text().replace("overshoot_max: 20 %", "overshoot_max: 1 %"))
    code = main(["compile", str(spec), "--out", str(tmp_path / "b"), "--controllers", str(ctl), "--no-report"])
    out = capsys.readouterr().out
    assert code == 0, out
    new = json.loads((ctl / "small-pid.json").read_text())
    assert new["spec_sha256"] != old["spec_sha256"] and new["controller"] != old["controller"]
    line = next(ln for ln in out.splitlines() if "small-pid.json rewritten" in ln)
    assert "spec" in line and "changed" in line
    # the printed numbers are the certificates' numbers, old -> new
    o, n = old["verification"]["summary"]["overshoot_pct_worst"], new["verification"]["summary"]["overshoot_pct_worst"]
    assert f"overshoot {o:.6g} -> {n:.6g} %" in line
    assert f"Kp {old['controller']['Kp']:.6g} -> {new['controller']['Kp']:.6g}" in line


def test_relock_rewrites_a_lock_that_would_be_kept(small, tmp_path, capsys):
    ctl = _lock_dir(small, tmp_path)
    before = (ctl / "small-pid.json").read_text()
    (ctl / "small-pid.json").write_text(before.replace("\n", "\n ", 3))  # same meaning, other bytes
    code = main(["compile", "tests/data/small-pid.yaml", "--out", str(tmp_path / "b"), "--controllers", str(ctl),
                 "--no-report"])
    out = capsys.readouterr().out
    assert code == 0 and "small-pid.json kept" in out
    assert (ctl / "small-pid.json").read_text() == before.replace("\n", "\n ", 3)
    code = main(["compile", "tests/data/small-pid.yaml", "--out", str(tmp_path / "b"), "--controllers", str(ctl),
                 "--no-report", "--relock"])
    out = capsys.readouterr().out
    assert code == 0 and "small-pid.json rewritten (asked to (--relock))" in out
    assert (ctl / "small-pid.json").read_text() == before


@pytest.mark.parametrize("content", ["{not json", '{"spec": "x"}\n', "[1, 2]\n"])
def test_a_lock_that_is_not_a_certificate_is_named(tmp_path, content):
    from synth.lock import read_lock
    path = tmp_path / "small-pid.json"
    path.write_text(content)
    cert, why = read_lock(path)
    assert cert is None and str(path) in why and "replaced only by a successful compile" in why


def test_a_lock_that_is_not_a_certificate_is_replaced_only_by_a_successful_compile(tmp_path, capsys):
    content = "[1, 2]\n"  # every kind of broken lock reads as above (read_lock); one of them through compile
    ctl = tmp_path / "controllers"
    ctl.mkdir()
    for stem in ("small-pid", "impossible-pid"):
        (ctl / f"{stem}.json").write_text(content)
    code = main(["compile", "tests/data/impossible-pid.yaml", "--out", str(tmp_path / "b"), "--controllers", str(ctl),
                 "--no-report"])
    out = capsys.readouterr().out
    assert code == 1 and (ctl / "impossible-pid.json").read_text() == content
    assert f"{ctl / 'impossible-pid.json'}" in out and "not replaced" in out
    code = main(["compile", "tests/data/small-pid.yaml", "--out", str(tmp_path / "b"), "--controllers", str(ctl),
                 "--no-report"])
    out = capsys.readouterr().out
    assert code == 0 and "small-pid.json rewritten" in out and str(ctl / "small-pid.json") in out
    assert json.loads((ctl / "small-pid.json").read_text())["verdict"] == "pass"


def test_a_fresh_design_worse_than_the_lock_is_an_engine_regression_and_the_lock_stays(small):
    from synth.certificate import design_from_certificate
    from synth.lock import LOCK_MARGIN, decide_lock
    from synth.spec.load import load_problem
    from synth.verify.verifier import verify
    res, d = small
    committed = json.loads((d / "controllers" / "small-pid.json").read_text())
    problem = load_problem("tests/data/small-pid.yaml")
    base = design_from_certificate(committed, problem)
    # the same controller at half its gain: a slower design than the committed one
    slow_ctl = json.loads(json.dumps(committed["controller"]))
    ss = slow_ctl["state_space"]
    ss["C"] = [0.5 * c for c in ss["C"]]
    ss["D"] = [0.5 * v for v in ss["D"]] if isinstance(ss["D"], list) else 0.5 * ss["D"]
    slow = design_from_certificate(dict(committed, controller=slow_ctl), problem)
    v_slow, v_base = verify(problem, slow), verify(problem, base)
    fresh = dict(committed, controller=slow_ctl, verdict="pass" if v_slow.passed else "fail")
    dec = decide_lock(problem, committed, fresh, v_slow)
    assert dec.action == "keep" and dec.regression, dec
    if v_slow.passed:
        assert dec.fresh_objective > dec.committed_objective * (1 + LOCK_MARGIN)
    # the same design, verified afresh: kept, no regression
    dec = decide_lock(problem, committed, committed, v_base)
    assert dec.action == "keep" and dec.regression is None
    # a fresh design better by more than the margin replaces the lock: the committed one is the slow one here
    slow_cert = json.loads(json.dumps(committed))
    slow_cert["controller"] = slow_ctl
    assert decide_lock(problem, slow_cert, committed, v_base).action in ("write",)


def test_a_lock_of_an_older_certificate_format_keeps_its_design_and_gets_its_derived_sections_anew(small,
                                                                                                  monkeypatch):
    """When a version derives more from a design, a valid committed lock is rewritten with the same controller
    (byte for byte), and the sections derived from it (frequency, scenarios, summary) re-derived."""
    import synth.lock as lock
    from synth.spec.load import load_problem
    from synth.certificate import design_from_certificate
    from synth.verify.verifier import verify
    _, d = small
    committed = json.loads((d / "controllers" / "small-pid.json").read_text())
    problem = load_problem("tests/data/small-pid.yaml")
    ver = verify(problem, design_from_certificate(committed, problem))
    assert lock.decide_lock(problem, committed, committed, ver).action == "keep"
    monkeypatch.setattr(lock, "CERTIFICATE_FORMAT", committed.get("certificate_format", 1) + 1)
    old = json.loads(json.dumps(committed))
    old["verification"]["frequency"].pop("peak_sensitivity_hz")  # a field the older format did not have
    dec = lock.decide_lock(problem, old, committed, ver)
    assert dec.action == "refresh" and "format" in dec.reason and dec.regression is None
    new = lock.refreshed_certificate(problem, old, dec.check)
    assert new["controller"] == committed["controller"] and new["spec_sha256"] == committed["spec_sha256"]
    assert new["certificate_format"] == lock.CERTIFICATE_FORMAT and list(new)[1] == "certificate_format"
    assert new["verification"]["frequency"]["peak_sensitivity_hz"] == pytest.approx(
        committed["verification"]["frequency"]["peak_sensitivity_hz"], rel=1e-9)
    assert lock.check_certificate(problem, new).ok  # the refreshed lock is one synth verify accepts


def test_no_anti_windup_is_searched_like_any_other_choice_and_every_summary_number_is_computed(tmp_path):
    """pidtune's example PI with ``anti_windup: 0`` (its factor is 1 by choice): the engine finds feasible designs
    (it scores what verification checks) and settles as fast as with the searched anti-windup, since the actuator
    never saturates; with no overshoot or rise requirement the summary still gives both."""
    spec = Path("tests/data/pi-no-anti-windup.yaml")
    (tmp_path / "plants").mkdir()
    shutil.copy("tests/data/plants/three-lags.yaml", tmp_path / "plants")
    auto = tmp_path / "pi-auto.yaml"
    auto.write_text(spec.read_text().replace("anti_windup: 0", "anti_windup: auto"))
    off = compile_spec(spec, tmp_path / "b", None, report=False).certificate
    on = compile_spec(auto, tmp_path / "b", None, report=False).certificate
    assert off["verdict"] == "pass" and off["controller"]["Ka"] == 0.0
    assert off["solver"]["status"] == "feasible design found" and off["solver"]["feasible_evaluations"] > 0
    assert all(s["metrics"]["saturated_time_s"] == 0.0 for s in off["verification"]["scenarios"])
    so, sa = off["verification"]["summary"], on["verification"]["summary"]
    assert so["settling_time_s_worst"] <= 1.05 * sa["settling_time_s_worst"], (so, sa)
    step = off["verification"]["scenarios"][0]["metrics"]["steps"][0]
    assert so["overshoot_pct_worst"] == step["overshoot_pct"] and so["rise_time_s_worst"] == step["rise_time_s"]
