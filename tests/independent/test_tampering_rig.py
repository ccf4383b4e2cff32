"""Tampering with the newer certificate fields: the rig's requirements, the measurement filter, the loop peaks,
the amplitude checks (the first half, with the shared helpers, is test_tampering.py).

A file of its own so that ``make test``'s two processes, which take a file at a time, share the checker's work.
"""
from __future__ import annotations

import copy
import json
from pathlib import Path

import pytest

from .checker import ROOT, CertificateMismatch, check_certificate
from .test_tampering import PID, _cert, _compiled, _fails, _req, _write, with_breakdown  # noqa: F401  (a fixture)


# ------------------------------------------------------------------------------------------------
# a rig's requirements: sensor-noise voltage, load steps, computation delay (tests/data/rig-pid.yaml)
# ------------------------------------------------------------------------------------------------
RIG_SPEC = ROOT / "tests" / "data" / "rig-pid.yaml"
RIG_PLANTS = ROOT / "tests" / "data" / "plants"


@pytest.fixture(scope="module")
def rig_cert(tmp_path_factory) -> Path:
    """``synth compile tests/data/rig-pid.yaml`` into a temporary directory (subprocess)."""
    return _compiled(tmp_path_factory.mktemp("rig"), RIG_SPEC.relative_to(ROOT))


# ------------------------------------------------------------------------------------------------
# a PID with a measurement filter (no committed spec has one: compile one)
# ------------------------------------------------------------------------------------------------
FILTERED_SPEC = ROOT / "tests" / "data" / "filtered-pid.yaml"   # T_f fixed at 20 ms, on tests/data/plants/lag-0.2s


@pytest.fixture(scope="module")
def filtered_cert(tmp_path_factory) -> Path:
    """``synth compile tests/data/filtered-pid.yaml`` into a temporary directory (subprocess)."""
    return _compiled(tmp_path_factory.mktemp("filtered"), FILTERED_SPEC.relative_to(ROOT))


def _rig_check(path: Path):
    return check_certificate(path, plant_dir=RIG_PLANTS, spec_path=RIG_SPEC)


def test_rig_certificate_passes(rig_cert):
    cert = json.loads(rig_cert.read_text(encoding="utf-8"))
    assert cert["computation_delay_samples"] == 1 and cert["plants"][0]["den"][-1] == 0.0
    names = {r["name"] for r in cert["verification"]["scenarios"][0]["requirements"]}
    assert {"input_noise_rms", "peak_error", "iae", "recovery_time"} <= names, names
    _rig_check(rig_cert)


@pytest.mark.parametrize("name,metric", [("input_noise_rms", "input_noise_rms_V"), ("peak_error", "load_peak_error"),
                                         ("iae", "load_iae"), ("recovery_time", "load_recovery_time_s")])
def test_changed_rig_requirement_value(tmp_path, rig_cert, name, metric):
    """The value moved, the metric and slack along (a consistent edit): the re-derivation catches it."""
    cert = json.loads(rig_cert.read_text(encoding="utf-8"))
    sc = cert["verification"]["scenarios"][0]
    rq = _req(cert, sc["name"], name, step=None)
    rq["value"] = rq["value"] * 0.9 + 0.01
    rq["slack"] = rq["limit"] - rq["value"]
    sc["metrics"][metric] = rq["value"]
    with pytest.raises(CertificateMismatch) as exc:
        _rig_check(_write(tmp_path, "rig-pid", cert))
    assert f"{name} value" in str(exc.value), str(exc.value)


def test_rig_dropped_computation_delay(tmp_path, rig_cert):
    """The certificate's computation delay and the plant's z^-1 removed: the delay and the model disagree."""
    cert = json.loads(rig_cert.read_text(encoding="utf-8"))
    del cert["computation_delay_samples"]
    row = cert["plants"][0]
    row["den"] = row["den"][:-1]
    del row["input_delay_samples"]
    with pytest.raises(CertificateMismatch) as exc:
        _rig_check(_write(tmp_path, "rig-pid", cert))
    msg = str(exc.value)
    assert "computation_delay_samples (spec vs certificate)" in msg and "plant den" in msg, msg


def test_the_gain_interval_is_re_derived(tmp_path, with_breakdown):
    """The gain set's interval of stable plant-gain factors (phase crossovers) against the checker's bisection on
    the closed-loop roots: an upper end moved by 0.1 % and a flipped verdict on the set's range are both found."""
    cert = copy.deepcopy(with_breakdown)
    u = next(u for u in cert["verification"]["uncertainty"] if u["perturb"] == "gain")
    gi = u["gain_interval"]
    assert gi["set_range_proven_stable"] is True and gi["high"] > 1.2
    gi["high"] *= 1.001
    gi["set_range_proven_stable"] = False
    msg = _fails(_write(tmp_path, PID, cert))
    assert "gain_interval] high" in msg and "gain_interval] set_range_proven_stable" in msg, msg


_ZPK_ROUNDING_MEMBERS = """
import json
from synth.plant.library import load_plant
from synth.plant.uncertainty import perturbed_plants
p = load_plant("ipmc1-force")
ms = perturbed_plants(p, "rounding", 3, 5, digits=4) + perturbed_plants(p, "rounding", 2, 5, digits=4, stream="design")
print(json.dumps([{"member": m.name, "num": m.num.tolist(), "den": m.den.tolist()} for m in ms]))
"""


def test_rounding_members_of_a_pole_zero_table_are_redrawn_from_the_printed_digits():
    """Rounding members of ipmc1-force (used in its zpk form), drawn by synth in a subprocess: the checker
    redraws each from the plant file's printed poles, zeros and gain and accepts them; a member whose
    coefficients were rounded instead (its den moved by 1e-5 in one coefficient) or drawn for another index
    is refused."""
    import subprocess
    import sys
    from .checker import _member_problem, build_plant
    out = subprocess.run([sys.executable, "-c", _ZPK_ROUNDING_MEMBERS], cwd=ROOT, check=True, timeout=120,
                         capture_output=True, text=True).stdout
    rows = json.loads(out)
    base = build_plant(ROOT / "plants" / "ipmc1-force.yaml")
    u = {"perturb": "rounding", "digits": 4, "seed": 5, "plant": "ipmc1-force"}
    for i, r in enumerate(rows[:3]):
        assert _member_problem(u, base, r["member"], r["num"], r["den"], False, i) is None, r["member"]
    for i, r in enumerate(rows[3:]):
        assert _member_problem(u, base, r["member"], r["num"], r["den"], True, i) is None, r["member"]
    r = rows[1]
    den = list(r["den"])
    den[2] += 1e-5
    assert "not the rounding member rebuilt" in _member_problem(u, base, r["member"], r["num"], den, False, 1)
    swapped = rows[2]
    assert "not the rounding member rebuilt" in _member_problem(u, base, r["member"], swapped["num"], swapped["den"],
                                                               False, 1)


# closed-loop peaks (Mt, balanced disk margin, noise gain, max |W T|): checked where a certificate has them
# ------------------------------------------------------------------------------------------------
PEAKS = "ipmc2-position-pid"     # no uncertainty set: a spec copy adds a loop requirement and nothing else


def _with_peaks(weight=None) -> dict:
    """PEAKS's lock with the frequency section synth writes now: the peak fields (computed by synth in-process) and
    the Ms-derived pair under its new names; with ``weight`` (in_band, beyond, from as fractions) also max |W T|."""
    from synth.analysis.peaks import UnmodelledDynamics, loop_peaks
    from synth.plant.library import load_plant
    cert = _cert(PEAKS)
    p, c = load_plant(cert["plant"]), cert["controller"]
    w = UnmodelledDynamics(*weight) if weight else None
    fr = cert["verification"]["frequency"]
    fr.update(loop_peaks(p.num, p.den, c["num"], c["den"], p.Ts, w, p.band_hz[1]).to_dict())
    for old, new in (("disk_gain_margin", "sensitivity_disk_gain_range"),
                     ("disk_phase_margin_deg", "sensitivity_disk_phase_margin_deg")):
        if old in fr:  # a lock written before the Ms-derived pair was renamed (format 2 locks have the new names)
            fr[new] = fr.pop(old)
    return cert


def _failures(msg: str) -> list:
    return [ln for ln in msg.splitlines() if ln.startswith(f"  {PEAKS}.json: [")]


def test_changed_peak_fields(tmp_path):
    """Mt, the disk margin (phase and gain) and the noise gain moved in verification.frequency: each is caught, and
    nothing else (the untouched fields, and the renamed Ms pair, agree with the re-derivation)."""
    cert = _with_peaks()
    fr = cert["verification"]["frequency"]
    fr["complementary_peak"] *= 1.01
    fr["disk_margin_deg"] -= 1.0
    fr["disk_margin_gain_db"][1] += 0.5
    fr["noise_gain"] *= 1.01
    fr["sensitivity_disk_phase_margin_deg"] += 1.0
    msg = _fails(_write(tmp_path, PEAKS, cert))
    for what in ("complementary_peak", "disk_margin_deg", "disk_margin_gain_db[1]", "noise_gain",
                 "sensitivity_disk_phase_margin_deg"):
        assert f"[loop] {what}: checker" in msg, msg
    assert len(_failures(msg)) == 5, msg


def test_changed_unmodelled_dynamics_peak(tmp_path):
    """The spec asks unmodelled_dynamics (10 % in band, 50 % from 4 x its top): the requirement's value and the
    frequency section's max |W T| lowered together are caught; the faithful certificate passes."""
    import hashlib
    text = (ROOT / "specs" / f"{PEAKS}.yaml").read_text(encoding="utf-8")
    assert "\nrequirements:\n" in text
    spec = tmp_path / f"{PEAKS}.yaml"
    spec.write_text(text.replace("\nrequirements:\n", "\nrequirements:\n  unmodelled_dynamics: {in_band: 10 %, "
                                 "beyond: 50 %, from: 4}\n"), encoding="utf-8")
    cert = _with_peaks((0.1, 0.5, 4.0))
    cert["spec_sha256"] = hashlib.sha256(spec.read_bytes()).hexdigest()
    fr = cert["verification"]["frequency"]
    v = fr["unmodelled_dynamics_peak"]
    assert v < 1
    fr["requirements"].append({"name": "unmodelled_dynamics", "limit": 1.0, "value": v, "passed": True, "unit": "",
                               "kind": "max", "slack": 1.0 - v, "detail": "max |W T| < 1"})
    check_certificate(_write(tmp_path, PEAKS, cert), spec_path=spec)
    rq = fr["requirements"][-1]
    rq["value"], rq["slack"] = 0.9 * v, 1.0 - 0.9 * v
    fr["unmodelled_dynamics_peak"] = 0.9 * v
    msg = _fails(_write(tmp_path, PEAKS, cert), spec_path=spec)
    assert "[loop] unmodelled_dynamics value: checker" in msg and "[loop] unmodelled_dynamics_peak: checker" in msg, msg
    assert len(_failures(msg)) == 2, msg


@pytest.mark.parametrize("edit", ["T_f scaled", "T_f removed"])
def test_changed_measurement_filter_time(tmp_path, filtered_cert, edit):
    """The checker rebuilds the filtered PID from the parameters; T_f moved (or dropped) is caught."""
    cert = json.loads(filtered_cert.read_text(encoding="utf-8"))
    assert cert["controller"]["T_f"] == 0.02
    kw = {"plant_dir": FILTERED_SPEC.parent / "plants", "spec_path": FILTERED_SPEC}
    if edit == "T_f scaled":
        check_certificate(filtered_cert, **kw)  # the certificate as written passes
        cert["controller"]["T_f"] = 0.022
    else:
        del cert["controller"]["T_f"]
    msg = _fails(_write(tmp_path, "filtered-pid", cert), **kw)
    assert "feedback path Kc (Kp + Ki I + Kd D) vs -(y_m -> u) of state_space" in msg, msg
    want = ("T_f (spec measurement_filter.time_constant)" if edit == "T_f scaled"
            else "the spec asks for measurement_filter")
    assert want in msg, msg


# amplitude checks (amplitude.py): the source's steps at the design's linear range and scaled up, re-derived
# ------------------------------------------------------------------------------------------------
AMP = "ipmc3-position-pid-1mm"   # small and fast; its rungs' scales all differ (two capped by the reach scale)
AMP_SOURCE = "step-1mm"


def _rung(cert: dict, suffix: str) -> dict:
    return next(s for s in cert["verification"]["scenarios"] if s["name"] == f"{AMP_SOURCE}~{suffix}")


def test_amplitude_checks_of_the_untampered_lock_are_re_derived(tmp_path):
    """The faithful lock passes, and its rungs' scales were compared (not skipped)."""
    from .checker import DIFFS
    check_certificate(_write(tmp_path, AMP, _cert(AMP)))
    assert {"amplitude scale", "amplitude linear_range_scale", "amplitude reach_scale"} <= set(DIFFS)


def test_amplitude_rung_overshoot_altered(tmp_path):
    """A rung's overshoot requirement value (slack along) is not the re-simulated one."""
    cert = _cert(AMP)
    rq = next(r for r in _rung(cert, "2x-linear")["requirements"] if r["name"] == "overshoot")
    rq["value"] *= 1.1
    rq["slack"] = rq["limit"] - rq["value"]
    msg = _fails(_write(tmp_path, AMP, cert))
    assert f"[{AMP_SOURCE}~2x-linear step 0] overshoot value: checker" in msg, msg
    assert msg.startswith("1 disagreement(s)"), msg


def test_amplitude_rung_scale_altered(tmp_path):
    """The linear rung's stated scale moved by 10 %: caught as the scale; the rung is run at the checker's own."""
    cert = _cert(AMP)
    _rung(cert, "linear")["metrics"]["amplitude"]["scale"] *= 0.9
    msg = _fails(_write(tmp_path, AMP, cert))
    assert f"[{AMP_SOURCE}~linear] metrics.amplitude.scale: checker" in msg, msg
    assert msg.startswith("1 disagreement(s)"), msg


def test_amplitude_rung_removed(tmp_path):
    cert = _cert(AMP)
    cert["verification"]["scenarios"].remove(_rung(cert, "4x-linear"))
    msg = _fails(_write(tmp_path, AMP, cert))
    assert (f"[{AMP_SOURCE}~4x-linear] scenario missing from the certificate (an amplitude check of "
            f"'{AMP_SOURCE}': 4 x the linear range") in msg, msg


def test_amplitude_rung_added(tmp_path):
    """A rung at a multiple the spec does not list is an unexpected scenario, named as an amplitude check."""
    cert = _cert(AMP)
    extra = copy.deepcopy(_rung(cert, "4x-linear"))
    extra["name"] = f"{AMP_SOURCE}~8x-linear"
    extra["metrics"]["amplitude"]["multiple"] = 8.0
    cert["verification"]["scenarios"].append(extra)
    msg = _fails(_write(tmp_path, AMP, cert))
    assert f"certificate has amplitude checks the spec does not ask for: ['{AMP_SOURCE}~8x-linear']" in msg, msg
    assert "the spec does not define" not in msg, msg


def test_amplitude_checks_turned_off_in_the_spec(tmp_path):
    """A spec with the checks off (and its reason) asks for no rung: the lock's four are reported with why."""
    import hashlib
    text = (ROOT / "specs" / f"{AMP}.yaml").read_text(encoding="utf-8")
    assert "amplitude_checks" not in text
    spec = tmp_path / f"{AMP}.yaml"
    spec.write_text(text + "\namplitude_checks: {check: false, reason: a test of the checker's rung set}\n",
                    encoding="utf-8")
    cert = _cert(AMP)
    cert["spec_sha256"] = hashlib.sha256(spec.read_bytes()).hexdigest()
    msg = _fails(_write(tmp_path, AMP, cert), spec_path=spec)
    assert "certificate has amplitude checks the spec does not ask for" in msg and "check is false" in msg, msg
    assert msg.startswith("1 disagreement(s)"), msg


def test_amplitude_rung_failures_count_in_the_verdict(tmp_path):
    """The source's scenario block tightens undershoot to 24 %: the source (22.7 %) still meets it, every rung
    (25.0 %) fails it, so the verdict the checker derives is fail, not the lock's infeasible_as_expected."""
    import hashlib
    text = (ROOT / "specs" / f"{AMP}.yaml").read_text(encoding="utf-8")
    old = "    reference: [{at: 1 s, value: 1 mm}]\n"
    assert text.count(old) == 1
    spec = tmp_path / f"{AMP}.yaml"
    spec.write_text(text.replace(old, old + "    requirements: {undershoot_max: 24 %}\n"), encoding="utf-8")
    cert = _cert(AMP)
    cert["spec_sha256"] = hashlib.sha256(spec.read_bytes()).hexdigest()
    msg = _fails(_write(tmp_path, AMP, cert), spec_path=spec)
    for rung in ("linear", "1.2x-linear", "2x-linear", "4x-linear"):
        assert f"[{AMP_SOURCE}~{rung} step 0] undershoot passed" in msg, msg
        assert f"[{AMP_SOURCE}~{rung}] scenario passed: checker False" in msg, msg
    assert f"[{AMP_SOURCE} step 0] undershoot passed" not in msg, msg
    assert "verdict: checker 'fail' vs certificate 'infeasible_as_expected'" in msg, msg
