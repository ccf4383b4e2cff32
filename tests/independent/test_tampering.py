"""The checker must reject tampered certificates, spec-consistent edits included, for the right reason.

Each test copies what it changes into ``tmp_path`` (certificate, and where needed plant files), edits
one thing, and asserts that :func:`check_certificate` raises with a message naming the quantity.
Features no committed certificate exercises (a settling-time physical-limit proof, commanded-voltage
and saturated-time requirements) are compiled from small specs by ``synth compile`` in a subprocess
into temporary directories; the checker must accept those certificates and reject their edits.
"""
from __future__ import annotations

import copy
import json
import re
import shutil
from pathlib import Path

import pytest

from .checker import ROOT, CertificateMismatch, check_certificate

PID = "ipmc1-position-pid"       # unsaturated PID: every metric reproduces to ~1e-12
# the feedback path of an error-driven (e -> u) or a two-input (-(y_m -> u)) realisation vs num/den
FB_MISMATCH = r"C\(z\) of state_space \((e -> u|-\(y_m -> u\))\) vs num/den"


def _cert(name: str) -> dict:
    return json.loads((ROOT / "controllers" / f"{name}.json").read_text(encoding="utf-8"))


def _write(tmp_path: Path, name: str, cert: dict) -> Path:
    p = tmp_path / f"{name}.json"
    p.write_text(json.dumps(cert, indent=1), encoding="utf-8")
    return p


def _compiled(base: Path, spec) -> Path:
    """``synth compile SPEC`` in a subprocess (the command line, no synth import here) into ``base``; the lock it
    wrote (``base/ctl/<stem>.json``)."""
    import subprocess
    import sys
    exe = Path(sys.executable).parent / "synth"
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "synth.cli"]
    p = subprocess.run(cmd + ["compile", str(spec), "--out", str(base / "out"), "--controllers", str(base / "ctl"),
                              "--no-report"], cwd=ROOT, capture_output=True, text=True, timeout=900, check=False)
    path = base / "ctl" / f"{Path(spec).stem}.json"
    assert path.is_file(), f"synth compile wrote no certificate (exit {p.returncode}):\n{p.stdout}\n{p.stderr}"
    return path


def _fails(path: Path, **kw) -> str:
    with pytest.raises(CertificateMismatch) as exc:
        check_certificate(path, **kw)
    return str(exc.value)


def test_untampered_copy_passes(tmp_path):
    """The copy itself is fine: every failure below comes from the edit."""
    check_certificate(_write(tmp_path, PID, _cert(PID)))


@pytest.mark.parametrize("field", ["C", "D"])
def test_changed_gain_in_realisation(tmp_path, field):
    cert = _cert(PID)
    ss = cert["controller"]["state_space"]
    ss[field] = [v * 1.01 for v in ss[field]] if isinstance(ss[field], list) else ss[field] * 1.01
    msg = _fails(_write(tmp_path, PID, cert))
    assert re.search(FB_MISMATCH, msg), msg
    # the simulation runs the realisation, so the metrics move as well
    assert re.search(r"metrics\.steps\[0\]\.(overshoot_pct|rise_time_s|settling_time_s)", msg), msg


def test_changed_gain_consistently(tmp_path):
    """C, D and num scaled by 1.01 together: consistent, so only re-simulation and margins catch it."""
    cert = _cert(PID)
    c = cert["controller"]
    ss = c["state_space"]
    ss["C"] = [v * 1.01 for v in ss["C"]]
    ss["D"] = [v * 1.01 for v in ss["D"]] if isinstance(ss["D"], list) else ss["D"] * 1.01
    c["num"] = [v * 1.01 for v in c["num"]]
    for k in ("Kp", "Ki", "Kd"):            # the PID's parameters along (else its own check catches it)
        c[k] = c[k] * 1.01
    msg = _fails(_write(tmp_path, PID, cert))
    assert "C(z) of state_space" not in msg, msg
    assert "overshoot value" in msg and "settling_time value" in msg, msg
    assert "[loop] phase_margin value" in msg and "crossovers[0].hz" in msg, msg


def test_changed_plant_file(tmp_path):
    plants = tmp_path / "plants"
    shutil.copytree(ROOT / "plants", plants)
    f = plants / "ipmc1-position.yaml"
    text = f.read_text(encoding="utf-8")
    assert "den: [1, -1.579, 1.344, -1.252, 0.4918]" in text
    f.write_text(text.replace("den: [1, -1.579, 1.344, -1.252, 0.4918]", "den: [1, -1.579, 1.344, -1.252, 0.4928]"),
                 encoding="utf-8")
    msg = _fails(ROOT / "controllers" / f"{PID}.json", plant_dir=plants)
    assert "plant file sha256 of synth/plants/ipmc1-position.yaml" in msg, msg
    assert "plant den" in msg, msg
    assert re.search(r"metrics\.steps\[0\]\.(overshoot_pct|settling_time_s)", msg), msg
    assert "[loop] phase_margin value" in msg, msg


def test_changed_plant_file_in_another_root(tmp_path):
    """The same edit found through an alternative repository root."""
    for sub in ("plants", "specs"):
        shutil.copytree(ROOT / sub, tmp_path / sub)
    (tmp_path / "controllers").mkdir()
    shutil.copy(ROOT / "controllers" / f"{PID}.json", tmp_path / "controllers")
    f = tmp_path / "plants" / "ipmc1-position.yaml"
    f.write_text(f.read_text(encoding="utf-8").replace("0.4995, -1.496", "0.4995, -1.497"), encoding="utf-8")
    msg = _fails(tmp_path / "controllers" / f"{PID}.json", root=tmp_path)
    assert "plant file sha256" in msg and "plant num" in msg, msg
    assert "overshoot value" in msg, msg


def test_swapped_num_den(tmp_path):
    cert = _cert(PID)
    c = cert["controller"]
    c["num"], c["den"] = c["den"], c["num"]
    msg = _fails(_write(tmp_path, PID, cert))
    assert re.search(FB_MISMATCH, msg), msg


def test_changed_requirement_value(tmp_path):
    cert = _cert(PID)
    sc = cert["verification"]["scenarios"][0]
    rq = sc["requirements"][0]
    assert rq["name"] == "overshoot"
    old = rq["value"]
    rq["value"] = old - 0.5
    msg = _fails(_write(tmp_path, PID, cert))
    m = re.search(rf"\[{re.escape(sc['name'])} step 0\] overshoot value: checker (\S+) vs certificate (\S+) ", msg)
    assert m, msg
    assert abs(float(m.group(1)) - old) < 1e-9 and float(m.group(2)) == old - 0.5, msg


def test_changed_requirement_verdict(tmp_path):
    cert = _cert(PID)
    cert["verification"]["frequency"]["requirements"][1]["limit"] = 65.0
    msg = _fails(_write(tmp_path, PID, cert))
    assert "phase_margin limit (from the spec): checker 60.0 vs certificate 65.0" in msg, msg


# ------------------------------------------------------------------------------------------------
# requirements and fields of the new certificates
# ------------------------------------------------------------------------------------------------
PID2 = "ipmc2-position-pid"      # two-degree-of-freedom PID (b = 1, c = 0), saturating scenario
LQR = "ipmc1-position-lqr"
REACH = "ipmc3-position-pid-1mm"  # verdict infeasible_as_expected by the reachability proof


def _req(cert: dict, scenario: str, name: str, step=0) -> dict:
    sc = next(s for s in cert["verification"]["scenarios"] if s["name"] == scenario)
    return next(r for r in sc["requirements"] if r["name"] == name and r.get("step") == step)


def test_changed_undershoot_value(tmp_path):
    cert = _cert(PID2)
    rq = _req(cert, "step-plus-0.6mm", "undershoot")
    rq["value"] = rq["value"] - 1.0
    rq["slack"] = rq["limit"] - rq["value"]
    msg = _fails(_write(tmp_path, PID2, cert))
    assert "[step-plus-0.6mm step 0] undershoot value" in msg, msg


def test_changed_saturated_time(tmp_path):
    cert = _cert(PID2)
    sc = cert["verification"]["scenarios"][0]
    assert sc["metrics"]["saturated_time_s"] > 0
    sc["metrics"]["saturated_time_s"] += 0.004
    msg = _fails(_write(tmp_path, PID2, cert))
    assert "metrics.saturated_time_s" in msg, msg


def test_changed_setpoint_weight(tmp_path):
    """c = 0 -> 0.5 in the parameters only: the reference path of the realisation no longer matches."""
    cert = _cert(PID2)
    cert["controller"]["c"] = 0.5
    msg = _fails(_write(tmp_path, PID2, cert))
    assert "reference path Kc (Kp b + Ki I + Kd c D)" in msg, msg
    assert "Dr = Kc (Kp b + Kd g c)" in msg and "reference weight of the filter mode" in msg, msg
    assert "setpoint weight c (spec)" in msg, msg


def test_changed_filter_reference_weight_in_realisation(tmp_path):
    """Br of the filter state 0 -> 0.3 (c = 0 kept): the D part now sees the reference."""
    cert = _cert(PID2)
    B = cert["controller"]["state_space"]["B"]
    assert B[1][0] == 0.0
    B[1][0] = 0.3
    msg = _fails(_write(tmp_path, PID2, cert))
    assert "reference weight of the filter mode" in msg and "reference path" in msg, msg
    assert "C(z) of state_space" not in msg, msg          # the feedback path is untouched


def test_changed_saturated_mode_factor(tmp_path):
    cert = _cert(PID2)
    cert["controller"]["saturated_mode_factor"] = 0.2
    msg = _fails(_write(tmp_path, PID2, cert))
    assert "saturated_mode_factor (= 1 - Ts Ka Kc Ki)" in msg, msg


def test_changed_pid_anti_windup_vector(tmp_path):
    """aw of the integrator doubled: 1 - Ts Ka Kc Ki is no longer the clamped integrator's eigenvalue."""
    cert = _cert(PID2)
    aw = cert["controller"]["state_space"]["anti_windup"]
    aw[0] = aw[0] * 2.0
    msg = _fails(_write(tmp_path, PID2, cert))
    assert "eigenvalues of A - anti_windup C" in msg, msg


def test_changed_lqr_saturated_mode(tmp_path):
    cert = _cert(LQR)
    c = cert["controller"]
    c["saturated_mode_spectral_radius"] = 0.5
    c["saturated_mode_eigenvalues"][0][0] += 0.01
    msg = _fails(_write(tmp_path, LQR, cert))
    assert "saturated_mode_spectral_radius" in msg and "saturated_mode_eigenvalues" in msg, msg


def test_lqr_anti_windup_sign(tmp_path):
    """The integrator entry of the LQR's anti-windup vector back to +Ka: the clamped integrator diverges."""
    cert = _cert(LQR)
    aw = cert["controller"]["state_space"]["anti_windup"]
    i = next(i for i, v in enumerate(aw) if v < 0)
    aw[i] = -aw[i]
    msg = _fails(_write(tmp_path, LQR, cert))
    assert "1 - Ka Ki (clamped integrator" in msg and "saturated_mode_sound" in msg, msg


def test_verdict_of_infeasible_certificate(tmp_path):
    cert = _cert(REACH)
    assert cert["verdict"] == "infeasible_as_expected"
    cert["verdict"], cert["passed"], cert["expected_infeasible_ok"] = "pass", True, False
    msg = _fails(_write(tmp_path, REACH, cert))
    assert "verdict: checker 'infeasible_as_expected' vs certificate 'pass'" in msg, msg


def test_reachability_excuse_on_a_passing_requirement(tmp_path):
    cert = _cert(REACH)
    _req(cert, "step-1mm", "overshoot")["excused_by"] = "steady_state_reachability"
    msg = _fails(_write(tmp_path, REACH, cert))
    assert "overshoot passes" in msg and "only a failed requirement can be excused" in msg, msg


def test_reachability_excuse_removed(tmp_path):
    cert = _cert(REACH)
    _req(cert, "step-1mm", "settling_time").pop("excused_by")
    msg = _fails(_write(tmp_path, REACH, cert))
    assert "settling_time fails and steady_state_reachability entails it" in msg, msg
    assert "verdict: checker 'fail' vs certificate 'infeasible_as_expected'" in msg, msg


def test_reachability_excuse_on_a_loop_requirement(tmp_path):
    cert = _cert(REACH)
    cert["verification"]["frequency"]["requirements"][1]["excused_by"] = "steady_state_reachability"
    msg = _fails(_write(tmp_path, REACH, cert))
    assert "no proof excuses a loop requirement" in msg, msg


# ------------------------------------------------------------------------------------------------
# settling-time physical-limit proofs (no committed certificate uses one: compile tests/data's)
# ------------------------------------------------------------------------------------------------
PROOF = "proof-settling-pid"
PROOF_SPEC = ROOT / "tests" / "data" / f"{PROOF}.yaml"


@pytest.fixture(scope="module")
def proof_cert(tmp_path_factory) -> Path:
    """``synth compile tests/data/proof-settling-pid.yaml`` into a temporary directory (subprocess)."""
    return _compiled(tmp_path_factory.mktemp("proof-settling"), PROOF_SPEC.relative_to(ROOT))


def _proof_variant(tmp_path: Path, proof_cert: Path, spec_edit=None):
    """A copy of the compiled certificate and, if ``spec_edit`` (old, new) is given, of an edited spec
    with the certificate's spec hash updated to it (a spec-consistent edit)."""
    import hashlib
    cert = json.loads(proof_cert.read_text(encoding="utf-8"))
    spec = PROOF_SPEC
    if spec_edit is not None:
        text = PROOF_SPEC.read_text(encoding="utf-8")
        assert spec_edit[0] in text
        spec = tmp_path / f"{PROOF}.yaml"
        spec.write_text(text.replace(*spec_edit), encoding="utf-8")
        cert["spec_sha256"] = hashlib.sha256(spec.read_bytes()).hexdigest()
    return cert, spec


def test_settling_proof_certificate_passes(proof_cert):
    cert = json.loads(proof_cert.read_text(encoding="utf-8"))
    assert cert["verdict"] == "infeasible_as_expected"
    assert _req(cert, "step-0.6mm", "settling_time")["excused_by"] == "settling_time_physical_limit"
    report = check_certificate(proof_cert, spec_path=PROOF_SPEC)
    assert any("checker's LP proves it" in n for n in report.notes), report.notes
    (_where, lp), = report.stats["settling_lp"]
    assert lp["proven"] and lp["feasibility_status"] == 2 and lp["min_violation"] > 0, lp


def test_settling_excuse_moved_to_overshoot(tmp_path, proof_cert):
    """excused_by moved from the settling time onto the overshoot entry, made to fail."""
    cert, spec = _proof_variant(tmp_path, proof_cert)
    st = _req(cert, "step-0.6mm", "settling_time")
    ov = _req(cert, "step-0.6mm", "overshoot")
    ov["excused_by"] = st.pop("excused_by")
    ov["passed"] = False
    msg = _fails(_write(tmp_path, PROOF, cert), spec_path=spec)
    assert "overshoot passed" in msg, msg                                  # it does not fail
    assert "but carries excused_by 'settling_time_physical_limit'" in msg, msg
    assert "settling_time fails and settling_time_physical_limit entails it" in msg, msg
    assert "verdict: checker 'fail' vs certificate 'infeasible_as_expected'" in msg, msg


def test_settling_excuse_moved_to_a_failing_overshoot(tmp_path, proof_cert):
    """Spec-consistent: overshoot_max 20 % -> 4 % (the design's 4.96 % now fails), the certificate's
    overshoot entry updated and excused by the settling proof: the LP proves nothing about overshoot."""
    cert, spec = _proof_variant(tmp_path, proof_cert, ("overshoot_max: 20 %", "overshoot_max: 4 %"))
    st = _req(cert, "step-0.6mm", "settling_time")
    ov = _req(cert, "step-0.6mm", "overshoot")
    ov["limit"], ov["passed"] = 4.0, False
    ov["slack"] = 4.0 - ov["value"]
    ov["excused_by"] = st.pop("excused_by")
    msg = _fails(_write(tmp_path, PROOF, cert), spec_path=spec)
    assert "overshoot limit (from the spec)" not in msg and "overshoot passed" not in msg, msg
    assert ("overshoot fails" in msg and "is excused_by 'settling_time_physical_limit', but a settling-time proof "
            "excuses only the settling_time" in msg), msg
    assert "verdict: checker 'fail' vs certificate 'infeasible_as_expected'" in msg, msg


def test_settling_proof_of_a_reachable_limit(tmp_path, proof_cert):
    """Spec-consistent: settling_time_max 0.3 s -> 1.5 s (the design's 2.08 s still fails) with the
    diagnosis moved along: the checker's LP finds an input that settles by 1.5 s, so no proof."""
    cert, spec = _proof_variant(tmp_path, proof_cert, ("settling_time_max: 0.3 s", "settling_time_max: 1.5 s"))
    st = _req(cert, "step-0.6mm", "settling_time")
    st["limit"], st["slack"] = 1.5, 1.5 - st["value"]
    d, = cert["diagnosis"]
    d["limit_s"] = 1.5
    msg = _fails(_write(tmp_path, PROOF, cert), spec_path=spec)
    assert "the checker's LP finds an input within [-3.0, 3.0] V that settles" in msg, msg
    assert "is excused_by 'settling_time_physical_limit', but" in msg, msg
    assert "verdict: checker 'fail' vs certificate 'infeasible_as_expected'" in msg, msg


# ------------------------------------------------------------------------------------------------
# commanded_voltage_max / saturated_time_max (no committed spec asks them: compile one)
# ------------------------------------------------------------------------------------------------
VOLT_SPEC = """\
# finger 1, a saturating step, with a commanded-voltage and a saturated-time requirement
plant: ipmc1-position
controller: {family: pid, engine: {population: 16, generations: 15, local_evaluations: 120}}
actuator: {min: -3 V, max: 3 V}
requirements:
  overshoot_max: 20 %
  settling_time_max: 7.5 s
  phase_margin_min: 60 deg
  commanded_voltage_max: 50 V
scenarios:
  - name: step-0.8mm
    duration: 10 s
    reference: [{at: 1 s, value: 0.8 mm}]
    requirements: {saturated_time_max: 2 s}
"""


@pytest.fixture(scope="module")
def volt_cert(tmp_path_factory):
    base = tmp_path_factory.mktemp("volt")
    spec = base / "volt-pid.yaml"
    spec.write_text(VOLT_SPEC, encoding="utf-8")
    return _compiled(base, spec), spec


def test_voltage_requirements_certificate_passes(volt_cert):
    path, spec = volt_cert
    cert = json.loads(path.read_text(encoding="utf-8"))
    names = {r["name"] for r in cert["verification"]["scenarios"][0]["requirements"]}
    assert {"commanded_voltage", "saturated_time"} <= names, names
    check_certificate(path, spec_path=spec)


@pytest.mark.parametrize("name", ["commanded_voltage", "saturated_time"])
def test_changed_voltage_requirement_value(tmp_path, volt_cert, name):
    path, spec = volt_cert
    cert = json.loads(path.read_text(encoding="utf-8"))
    rq = _req(cert, "step-0.8mm", name, step=None)
    rq["value"] = rq["value"] * 0.9 + 0.1
    rq["slack"] = rq["limit"] - rq["value"]
    msg = _fails(_write(tmp_path, "volt-pid", cert), spec_path=spec)
    assert f"[step-0.8mm] {name} value" in msg, msg


def test_commanded_voltage_limit_made_to_fail(tmp_path, volt_cert):
    """Spec-consistent: commanded_voltage_max 50 V -> 1 V with the entry's limit updated, still marked passed."""
    import hashlib
    path, _ = volt_cert
    cert = json.loads(path.read_text(encoding="utf-8"))
    new = tmp_path / "volt-pid.yaml"
    new.write_text(VOLT_SPEC.replace("commanded_voltage_max: 50 V", "commanded_voltage_max: 1 V"), encoding="utf-8")
    cert["spec_sha256"] = hashlib.sha256(new.read_bytes()).hexdigest()
    rq = _req(cert, "step-0.8mm", "commanded_voltage", step=None)
    assert rq["value"] > 1.0
    rq["limit"], rq["slack"] = 1.0, 1.0 - rq["value"]
    msg = _fails(_write(tmp_path, "volt-pid", cert), spec_path=new)
    assert "commanded_voltage passed" in msg, msg
    assert "verdict: checker 'fail' vs certificate 'pass'" in msg, msg


def test_non_finite_number_as_json_constant(tmp_path):
    """Non-finite numbers are the strings "inf", "-inf", "nan"; a bare Infinity token is not strict JSON."""
    text = (ROOT / "controllers" / f"{REACH}.json").read_text(encoding="utf-8")
    assert '"inf"' in text
    p = tmp_path / f"{REACH}.json"
    p.write_text(text.replace('"inf"', "Infinity", 1), encoding="utf-8")
    msg = _fails(p)
    assert "not strict JSON" in msg, msg


# ------------------------------------------------------------------------------------------------
# peak sensitivity, crossover, design corners, Monte-Carlo member summaries
# ------------------------------------------------------------------------------------------------
def _freq_req(cert: dict, name: str, plant=None) -> dict:
    return next(r for r in cert["verification"]["frequency"]["requirements"]
                if r["name"] == name and (plant is None or r.get("plant") == plant))


def test_changed_peak_sensitivity_value(tmp_path):
    """Ms lowered by 0.05 in the requirement and in verification.frequency alike (slack kept consistent)."""
    cert = _cert(PID)
    rq = _freq_req(cert, "peak_sensitivity")
    old = rq["value"]
    rq["value"] = old - 0.05
    rq["slack"] = rq["limit"] - rq["value"]
    cert["verification"]["frequency"]["peak_sensitivity"] = rq["value"]
    msg = _fails(_write(tmp_path, PID, cert))
    m = re.search(r"\[loop\] peak_sensitivity value \(Ms = max \|1/\(1 \+ L\)\|\): checker (\S+) vs certificate (\S+) ",
                  msg)
    assert m, msg
    assert abs(float(m.group(1)) - old) < 1e-9 * old and float(m.group(2)) == old - 0.05, msg
    assert "[loop] peak_sensitivity: checker" in msg, msg          # verification.frequency.peak_sensitivity
    assert "slack" not in msg, msg                                  # the slack was edited consistently


def test_changed_controller_moves_peak_sensitivity(tmp_path):
    """Controller gain x1.05 in every description (realisation, num/den, PID parameters): consistent, so
    only the recomputed loop catches it; Ms moves, in the requirement and in verification.frequency."""
    cert = _cert(PID)
    c = cert["controller"]
    ss = c["state_space"]
    ss["C"] = [v * 1.05 for v in ss["C"]]
    ss["D"] = [v * 1.05 for v in ss["D"]] if isinstance(ss["D"], list) else ss["D"] * 1.05
    c["num"] = [v * 1.05 for v in c["num"]]
    for k in ("Kp", "Ki", "Kd"):
        c[k] = c[k] * 1.05
    msg = _fails(_write(tmp_path, PID, cert))
    assert "C(z) of state_space" not in msg and "reference path" not in msg, msg
    assert "[loop] peak_sensitivity value (Ms = max |1/(1 + L)|)" in msg, msg
    assert "[loop] peak_sensitivity: checker" in msg, msg


def test_peak_sensitivity_limit_made_to_fail(tmp_path):
    """Spec-consistent: peak_sensitivity_max 2 -> 1.2 (the design's Ms 1.24 now fails), the certificate's
    entry limit and slack updated, still marked passed: the verdict must turn."""
    import hashlib
    spec_src = ROOT / "specs" / f"{PID}.yaml"
    text = spec_src.read_text(encoding="utf-8")
    assert "peak_sensitivity_max: 2 " in text
    spec = tmp_path / f"{PID}.yaml"
    spec.write_text(text.replace("peak_sensitivity_max: 2 ", "peak_sensitivity_max: 1.2 "), encoding="utf-8")
    cert = _cert(PID)
    cert["spec_sha256"] = hashlib.sha256(spec.read_bytes()).hexdigest()
    rq = _freq_req(cert, "peak_sensitivity")
    assert rq["value"] > 1.2 and rq["passed"] is True
    rq["limit"], rq["slack"] = 1.2, 1.2 - rq["value"]
    msg = _fails(_write(tmp_path, PID, cert), spec_path=spec)
    assert "peak_sensitivity passed" in msg, msg
    assert "peak_sensitivity limit" not in msg and "peak_sensitivity value" not in msg, msg
    assert "verdict: checker 'fail' vs certificate 'pass'" in msg, msg


def test_changed_crossover_value(tmp_path):
    cert = _cert(PID)
    rq = _freq_req(cert, "crossover")
    rq["value"] = rq["value"] * 0.9
    rq["slack"] = rq["limit"] - rq["value"]
    msg = _fails(_write(tmp_path, PID, cert))
    assert "[loop] crossover value (highest f with |L| >= 1, Hz)" in msg, msg


ROBUST = "ipmc3-force-robust"            # gain set with design_corners: true (the quickest -robust lock to check)


def test_changed_design_corner(tmp_path):
    """The hi design corner's numerator scaled by 1.19/1.2: no longer the x1.2000 corner of the gain set."""
    cert = _cert(ROBUST)
    row = next(r for r in cert["plants"] if r["name"].endswith("~gain[hi]x1.2000"))
    row["num"] = [v * 1.19 / 1.2 for v in row["num"]]
    msg = _fails(_write(tmp_path, ROBUST, cert))
    assert "design corner of gain-20pct" in msg and "is not the hi corner's" in msg, msg


def test_member_failing_crossover_marked_passed(tmp_path):
    """A Monte-Carlo member whose loop fails the crossover requirement relabelled as passing."""
    cert = _cert(PID)
    unc = next(u for u in cert["verification"]["uncertainty"] if u["perturb"] == "pole_radius")
    m = next(m for m in unc["members"] if any(f.startswith("loop: crossover") for f in m["failures"]))
    m["passed"], m["failures"], m["worst_relative_slack"] = True, [], 0.01
    msg = _fails(_write(tmp_path, PID, cert))
    assert f"{m['member']}] member passed (it fails loop requirements)" in msg, msg
    assert "worst_relative_slack (at most the smallest loop relative slack)" in msg, msg
    assert "passed_members" in msg, msg


_FRESH_SETS = """
import json, sys
from synth.certificate import design_from_certificate
from synth.jsonio import dumps, to_plain
from synth.spec.load import load_problem
from synth.verify.montecarlo import verify_uncertainty
cert = json.load(open(sys.argv[1]))
problem = load_problem(cert["spec"])
cert["verification"]["uncertainty"] = to_plain(verify_uncertainty(problem, design_from_certificate(cert, problem)))
open(sys.argv[2], "w").write(dumps(cert))
"""


@pytest.fixture(scope="module")
def with_breakdown(tmp_path_factory):
    """ipmc1-position-pid's lock with its uncertainty sets as synth writes them today (with the failure
    breakdown), made by synth in a subprocess: this module imports nothing of synth."""
    import subprocess
    import sys
    out = tmp_path_factory.mktemp("breakdown") / f"{PID}.json"
    subprocess.run([sys.executable, "-c", _FRESH_SETS, str(ROOT / "controllers" / f"{PID}.json"), str(out)],
                   cwd=ROOT, check=True, timeout=300)
    return json.loads(out.read_text())


def test_the_failure_breakdown_is_re_derived(tmp_path, with_breakdown):
    cert = copy.deepcopy(with_breakdown)
    assert any(u.get("breakdown", {}).get("by_requirement") for u in cert["verification"]["uncertainty"])
    check_certificate(_write(tmp_path, PID, cert))
    u = next(u for u in cert["verification"]["uncertainty"] if u["breakdown"]["by_requirement"])
    row = u["breakdown"]["by_requirement"][0]
    row["members"] += 1
    msg = _fails(_write(tmp_path, PID, cert))
    assert f"breakdown {row['requirement']} members" in msg, msg
    cert = copy.deepcopy(with_breakdown)
    u = next(u for u in cert["verification"]["uncertainty"] if u["breakdown"]["by_requirement"])
    u["breakdown"]["unreachable"]["names"].append(u["members"][0]["member"])
    msg = _fails(_write(tmp_path, PID, cert))
    assert "breakdown.unreachable.names" in msg, msg


_TIME_CONSTANT_SET = """
import json, sys
from synth.certificate import design_from_certificate
from synth.jsonio import dumps, to_plain
from synth.plant.uncertainty import perturbed_plants
from synth.spec.load import load_problem
from synth.spec.schema import UncertaintySet
from synth.verify.montecarlo import uncertainty_report, verify_members
cert = json.load(open(sys.argv[1]))
problem = load_problem(sys.argv[3])
cfg = UncertaintySet(perturb="time_constant", amount="20 %", samples=12, seed=4)
rows = verify_members(problem, cert, perturbed_plants(problem.plant, "time_constant", 12, 4, amount=0.2))
cert["verification"]["uncertainty"] = [to_plain(uncertainty_report(cfg.label, problem.plant.name, cfg, rows))]
cert["spec"] = sys.argv[4]
open(sys.argv[2], "w").write(dumps(cert))
"""


def test_time_constant_members_are_checked_against_the_definition(tmp_path):
    """A spec of ipmc3-position-pid with a time-constant set (12 members), its report made by synth in a
    subprocess: the checker rebuilds every member's poles; a member whose poles were moved by another factor
    than its name says, or only some of them, is found."""
    import subprocess
    import sys
    spec = tmp_path / "tc.yaml"
    spec.write_text((ROOT / "specs" / "ipmc3-position-pid.yaml").read_text()
                    + "uncertainty:\n  - {perturb: time_constant, amount: 20 %, samples: 12, seed: 4}\n")
    out = tmp_path / "c.json"
    cert_in = ROOT / "controllers" / "ipmc3-position-pid.json"
    subprocess.run([sys.executable, "-c", _TIME_CONSTANT_SET, str(cert_in), str(out), str(spec), str(spec)],
                   cwd=ROOT, check=True, timeout=300)
    cert = json.loads(out.read_text())
    import hashlib
    cert["spec_sha256"] = hashlib.sha256(spec.read_bytes()).hexdigest()
    good = _write(tmp_path, "tc", cert)
    rep = check_certificate(good, spec_path=spec)
    assert rep is not None
    bad = copy.deepcopy(cert)
    m = bad["verification"]["uncertainty"][0]["members"][3]
    new = "x1.1999" if not m["member"].endswith("x1.1999") else "x0.8001"
    m["member"] = re.sub(r"x\d\.\d{4}$", new, m["member"])
    msg = _fails(_write(tmp_path, "tc", bad), spec_path=spec)
    assert "does not round to the name's" in msg, msg
