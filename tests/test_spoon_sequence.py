"""The position-only pick-hold-drop of the spoon fingers (Fig. 6-14): zero to 20 s, step, hold to 40 s, step back."""
import json
from pathlib import Path

import numpy as np
import pytest
from scipy.signal import lfilter

from synth.cli import main
from synth.plant.library import load_plant

ROOT = Path(__file__).resolve().parents[1]
SEQ = ROOT / "sequences" / "spoon-pick-hold-drop.yaml"
TS = 0.004


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("spoonseq")
    code = main(["sequence", str(SEQ.relative_to(ROOT)), "--out", str(out)])
    cert = json.loads((out / SEQ.stem / "sequence.json").read_text())
    return code, cert, out / SEQ.stem


def test_every_finger_and_phase_is_verified(run):
    code, cert, out = run
    assert code == 0 and cert["passed"] and cert["kind"] == "position-sequence"
    assert [f["position_plant"] for f in cert["fingers"]] == [
        "ipmc1-position-spoon", "ipmc2-position-spoon", "ipmc3-position-spoon-signfix"]
    assert len(cert["assumptions"]) == 2 and "1 V" in cert["assumptions"][0]
    for f in cert["fingers"]:
        names = [r["name"] for r in f["requirements"]]
        for must in ("initialise.position_error", "grasp.overshoot", "grasp.undershoot", "grasp.rise_time",
                     "grasp.settling_time", "hold.position_error", "release.overshoot", "release.undershoot",
                     "release.rise_time", "release.settling_time"):
            assert must in names, (f["name"], must)
        assert f["passed"] and all(r["passed"] for r in f["requirements"])
        assert f["metrics"]["saturated_time_s"] == 0.0  # a 1 V hold never meets the +/-3 V limits
    assert (out / "sequence.png").is_file()


def test_steps_are_the_positions_a_steady_volt_holds_at_20_and_40_s(run):
    _, cert, out = run
    for f in cert["fingers"]:
        d = np.genfromtxt(out / f["csv"], delimiter=",", names=True)
        t, r = d["t"], d["r_position"]
        assert t[-1] == pytest.approx(60.0) and np.allclose(np.diff(t), TS)
        k = load_plant(f["position_plant"]).dc_gain
        assert f["grasp_to"] == pytest.approx(k * 1.0, rel=1e-12) and f["release_to"] == 0.0
        assert np.all(r[t < 20 - 1e-9] == 0) and np.all(r[t > 40 - 1e-9] == 0)
        assert np.allclose(r[(t > 20 - 1e-9) & (t < 40 - 1e-9)], k)
        assert f["metrics"]["u_hold_V"] == pytest.approx(1.0, abs=1e-6)  # the hold voltage the step was sized by


def test_csv_recomputed_from_the_published_model_and_the_committed_controller(run):
    _, cert, out = run
    for f in cert["fingers"]:
        d = np.genfromtxt(out / f["csv"], delimiter=",", names=True)
        g = load_plant(f["position_plant"])
        u = d["u"]
        assert np.all(np.abs(u) <= 3 + 1e-12) and np.allclose(u, d["u_cmd"])  # never saturated
        # plant: y(k) from u up to k-1 (strictly proper)
        y = lfilter(g.num, g.den, np.concatenate([[0.0], u[:-1]]))
        assert np.allclose(y, d["position"], atol=1e-9 * max(1.0, np.max(np.abs(y))))
        # controller of the lock, from its state space (two inputs r, y_m), sample by sample
        ss = json.loads((ROOT / f["position_controller"]).read_text())["controller"]["state_space"]
        A, B, C, D, aw = (np.asarray(ss[k], float) for k in ("A", "B", "C", "D", "anti_windup"))
        x, mine = np.zeros(A.shape[0]), np.empty(len(u))
        for k in range(len(u)):
            w = np.array([d["r_position"][k], d["position"][k]])
            uc = C @ x + D @ w
            mine[k] = min(max(uc, -3.0), 3.0)
            x = A @ x + B @ w + aw * (mine[k] - uc)
        assert np.allclose(mine, u, atol=1e-9)


def test_grasp_step_matches_the_spec_certificate_step_from_rest(run):
    _, cert, _ = run
    for f in cert["fingers"]:
        lock = json.loads((ROOT / f["position_controller"]).read_text())
        sc = next(s for s in lock["verification"]["scenarios"] if s["name"] == "step-1V-position")
        st = sc["metrics"]["steps"][0]
        for label in ("grasp", "release"):  # a linear, unsaturated loop: the same relative metrics
            m = f["metrics"][label]
            assert m["settling_time_s"] == pytest.approx(st["settling_time_s"], abs=1e-6)
            assert m["rise_time_s"] == pytest.approx(st["rise_time_s"], abs=1e-6)
            assert m["overshoot_pct"] == pytest.approx(st["overshoot_pct"], abs=1e-6)


def test_hold_voltage_outside_the_actuator_is_a_located_error(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text(SEQ.read_text().replace("grasp_hold_voltage: 1 V", "grasp_hold_voltage: 3.5 V")
                   .replace("specs/", str(ROOT / "specs") + "/"))
    code = main(["sequence", str(bad), "--out", str(tmp_path / "o"), "--controllers", str(ROOT / "controllers")])
    err = capsys.readouterr().err
    assert code == 2 and "not strictly inside the actuator limits" in err and "bad.yaml:" in err
    assert "Traceback" not in err and not (tmp_path / "o").exists()


@pytest.mark.parametrize("old, new, key", [
    ("release_at: 40 s", "release_at: 20.002 s", "release_at"),   # grasp and release in the same sample
    ("grasp_at: 20 s", "grasp_at: 1e-9 s", "grasp_at"),            # no sample of rest before the grasp
])
def test_a_phase_without_samples_is_a_located_error(tmp_path, capsys, old, new, key):
    text = SEQ.read_text()
    assert old in text
    bad = tmp_path / "bad.yaml"
    bad.write_text(text.replace(old, new).replace("specs/", str(ROOT / "specs") + "/"))
    code = main(["sequence", str(bad), "--out", str(tmp_path / "o"), "--controllers", str(ROOT / "controllers")])
    err = capsys.readouterr().err
    assert code == 2 and f"phases.{key}" in err and "bad.yaml:" in err and "Traceback" not in err
