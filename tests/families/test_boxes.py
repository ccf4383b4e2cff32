"""Search boxes that fit the plant and say when they bind (synth.families.base: run_engine, bounds_hit)."""
import math
import shutil
from pathlib import Path

import numpy as np

from synth.families.base import BOUND_TOL, INVARIANT, MAX_BOX_EXTENSIONS, bounds_hit, default_bound, user_bound
from synth.pipeline import compile_spec

DATA = Path(__file__).resolve().parents[1] / "data"


def _project(tmp_path, text=None):
    (tmp_path / "plants").mkdir()
    shutil.copy(DATA / "plants" / "slow-lag.yaml", tmp_path / "plants")
    spec = tmp_path / "slow-lag-pi.yaml"
    spec.write_text(text if text is not None else (DATA / "slow-lag-pi.yaml").read_text())
    return spec


def test_a_design_on_a_default_bound_is_searched_again_with_the_bound_moved_out(tmp_path):
    """The slow lag's fastest PI needs Kp K0 near 1e3, beyond the default box's 1e2: the engine moves the bound out
    two decades, searches again, and the design it returns lies inside the final box, which the certificate records."""
    cert = compile_spec(_project(tmp_path), tmp_path / "b", None, report=False).certificate
    box = cert["solver"]["box"]
    kp = box["coordinates"].index("log10 |Kp| K0")
    assert {"coordinate": "log10 |Kp| K0", "side": "upper", "from": 2.0, "to": 4.0, "round": 1} in box["extensions"]
    assert box["upper"][kp] == 4.0 and box["extension_limit"] == MAX_BOX_EXTENSIONS
    x = cert["solver"]["x"][kp]
    assert 2.0 < x < 4.0 - BOUND_TOL * (4.0 - box["lower"][kp])  # beyond the old bound, off the new one
    assert cert["verdict"] == "pass" and box["bounds_hit"] == []


def test_a_design_on_a_bound_the_spec_set_is_reported_in_the_certificate_and_on_the_console(tmp_path, capsys):
    text = (DATA / "slow-lag-pi.yaml").read_text().replace("derivative: false,", "derivative: false, gains: {Kp: [1, 10]},")
    spec = _project(tmp_path, text)
    from synth.cli import main
    assert main(["compile", str(spec), "--out", str(tmp_path / "b"), "--no-lock", "--no-report"]) == 0
    out = capsys.readouterr().out
    import json
    cert = json.loads((tmp_path / "b" / "slow-lag-pi" / "controller.json").read_text())
    box = cert["solver"]["box"]
    hit = [h for h in box["bounds_hit"] if h["coordinate"] == "log10 |Kp| K0"]
    assert hit and hit[0]["side"] == "upper" and hit[0]["kind"] == "user" and math.isclose(hit[0]["bound"], 1.0)
    assert not [e for e in box["extensions"] if e["coordinate"] == "log10 |Kp| K0"]  # the spec's bound never moves
    assert "the design lies on the upper bound of log10 |Kp| K0" in out and "a wider box may" in out


def test_bounds_hit_lists_the_spec_s_bounds_and_defaults_at_their_limit_never_invariants():
    names = ["a", "b", "c"]
    lo, hi = np.array([0.0, 0.0, 0.0]), np.array([1.0, 1.0, 0.98])
    kinds = [(user_bound(), user_bound()), (default_bound(1.0), default_bound(1.0)), (INVARIANT, INVARIANT)]
    x = np.array([1.0 - 0.5 * BOUND_TOL, 0.0, 0.98])
    hits = bounds_hit(names, lo, hi, kinds, x)
    assert [(h["coordinate"], h["side"], h["kind"]) for h in hits] == [("a", "upper", "user"), ("b", "lower", "default")]
    assert bounds_hit(names, lo, hi, kinds, np.array([1.0 - 2 * BOUND_TOL, 0.5, 0.98])) == []


def test_default_weights_of_lqr_and_mpc_are_drawn_in_the_plant_s_gain_scale(tmp_path):
    """A force loop of about 1e-3 N/V: the default LQR weights sit near 1e6 and the MPC's rho near 1e-12, a
    position loop's stay where they were; a range the spec gives is its own."""
    from synth.families.lqr import lqr_space
    from synth.families.mpc import mpc_space
    from synth.families.scales import plant_scales
    from synth.spec.load import load_problem
    base = ("actuator: {min: -3 V, max: 3 V}\nrequirements: {phase_margin_min: 60 deg}\n"
            "scenarios: [{name: s, duration: 5 s, reference: [{at: 1 s, value: 0.01 N}]}]\n")
    (tmp_path / "lqr.yaml").write_text("plant: ipmc1-force\ncontroller: {family: lqr}\n" + base)
    (tmp_path / "mpc.yaml").write_text("plant: ipmc1-force\ncontroller: {family: mpc}\n" + base)
    (tmp_path / "set.yaml").write_text("plant: ipmc1-force\ncontroller: {family: lqr, weights: {q: [1, 10]}}\n" + base)
    pr = load_problem(tmp_path / "lqr.yaml")
    K0 = abs(plant_scales(pr)[0])
    assert 5e-4 < K0 < 5e-3
    names, lo, hi, kinds = lqr_space(pr, pr.controller)
    assert np.allclose([lo[0], hi[0]], [math.log10(1e-4 / K0 ** 2), math.log10(1e2 / K0 ** 2)])
    assert np.allclose([lo[1], hi[1]], [math.log10(1e-6 / K0 ** 2), math.log10(1e1 / K0 ** 2)])
    assert kinds[0][0].kind == "default" and kinds[3][1].kind == "invariant"
    pm = load_problem(tmp_path / "mpc.yaml")
    names, lo, hi, kinds = mpc_space(pm, pm.controller)
    i = names.index("log10 rho")
    assert np.allclose([lo[i], hi[i]], [math.log10(1e-6 * K0 ** 2), math.log10(1e-1 * K0 ** 2)])
    ps = load_problem(tmp_path / "set.yaml")
    names, lo, hi, kinds = lqr_space(ps, ps.controller)
    assert (lo[0], hi[0]) == (0.0, 1.0) and kinds[0][0].kind == "user"


def test_a_robust_design_screens_the_loop_requirements_first_unless_told():
    """The global phase ranks loop-infeasible candidates last (unsimulated) for a robust design's many plants only,
    and the spec's ``engine.loop_first`` overrides the rule either way."""
    from synth.families.base import LOOP_FIRST_PLANTS, EngineOptions, screens_loop_first
    auto = EngineOptions()
    assert auto.loop_first is None
    assert not screens_loop_first(auto, 1) and not screens_loop_first(auto, LOOP_FIRST_PLANTS - 1)
    assert screens_loop_first(auto, LOOP_FIRST_PLANTS) and screens_loop_first(auto, 11)
    assert not screens_loop_first(EngineOptions(loop_first=False), 11)
    assert screens_loop_first(EngineOptions(loop_first=True), 1)
