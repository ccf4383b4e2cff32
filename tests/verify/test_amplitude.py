"""Step requirements at every amplitude (synth.amplitude, synth.verify.amplitude, the engine's columns)."""
import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from synth.amplitude import choose_source, linear_range_scale, reach_scale, rung_scale
from synth.certificate import design_from_certificate
from synth.pipeline import compile_spec
from synth.search.evaluate import BatchEvaluator, ControllerBatch
from synth.sim.closedloop import simulate
from synth.spec.load import load_problem
from synth.verify.verifier import verify

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "tests" / "data"


def test_the_definitions_by_hand():
    # u_cmd reaches +6 and -1.5 V per unit of the profile: +/-3 V allows half of it (the positive side binds)
    assert linear_range_scale([[0.0, 6.0, -1.5]], -3.0, 3.0)[0] == 0.5
    assert linear_range_scale([[0.0, 0.0]], -3.0, 3.0)[0] == math.inf
    assert linear_range_scale([[np.nan, 1.0]], -3.0, 3.0)[0] == 0.0  # a diverged run has no linear range
    # DC gain 0.25 mm/V, +/-3 V: levels up to 0.95 * 0.75 mm need at most 95 % of the range; a 1 mm profile: 0.7125
    assert reach_scale(0.25, [0.0, 1.0], [0.0, 0.0], -3.0, 3.0) == pytest.approx(0.7125)
    assert reach_scale(math.inf, [0.0, 1.0], [0.0, 0.0], -3.0, 3.0) == math.inf
    assert rung_scale(2.0, np.array([0.2, 0.7, 0.0]), 1.2).tolist() == [0.4, 1.0, 1.0]
    assert rung_scale(4.0, 0.2, 0.5) == 0.5


def test_the_source_is_the_largest_judged_step():
    pr = load_problem(ROOT / "specs" / "ipmc1-position-pid.yaml")
    assert choose_source(pr.scenarios) == "step-plus-0.8mm-saturating" == pr.amplitude.source
    assert pr.amplitude.names[0] == "step-plus-0.8mm-saturating~linear"


def test_the_linear_rung_is_the_largest_unsaturated_step():
    """At s_lin the voltage touches a limit and the run is s_lin times the run without limits; every rung's
    windows are the source's scaled by its scale."""
    pr = load_problem(ROOT / "specs" / "ipmc3-position-pid.yaml")
    d = design_from_certificate(json.loads((ROOT / "controllers" / "ipmc3-position-pid.json").read_text()), pr)
    src = next(s for s in pr.scenarios if s.name == pr.amplitude.source)
    free = simulate(pr.plant_ss(), d.controller, src.t, src.r, anti_windup=d.anti_windup)
    s_lin = 3.0 / np.max(np.abs(free.u_cmd))
    v = verify(pr, d)
    lin = next(s for s in v.scenarios if s.name.endswith("~linear"))
    assert lin.metrics["amplitude"]["linear_range_scale"] == pytest.approx(s_lin, rel=1e-12)
    assert np.max(np.abs(lin.u)) == pytest.approx(3.0, rel=1e-12)
    assert np.allclose(lin.y, s_lin * free.y, rtol=0, atol=1e-12 * np.max(np.abs(free.y)))
    for s in v.scenarios:
        a = s.metrics.get("amplitude")
        if a is not None:
            assert a["scale"] == pytest.approx(min((a["multiple"] or 1.0) * s_lin, 1.0, a["reach_scale"]))
            assert {r.name for r in s.requirements} <= {"overshoot", "undershoot", "rise_time", "settling_time"}


@pytest.mark.parametrize("stem", ["ipmc1-position-pid", "ipmc1-position-lqr", "ipmc-position-shared-pid"])
def test_the_engine_scores_the_amplitude_checks_as_verification_does(stem):
    """The engine runs the source with the limits divided by each rung's scale (homogeneity of saturation): the
    same numbers as the verifier's physical runs."""
    pr = load_problem(ROOT / "specs" / f"{stem}.yaml")
    d = design_from_certificate(json.loads((ROOT / "controllers" / f"{stem}.json").read_text()), pr)
    v = verify(pr, d)
    res = BatchEvaluator(pr).evaluate(ControllerBatch.of(d.controller, d.anti_windup), table=True)
    col = {(c.plant, c.scenario, c.step, c.name): k for k, c in enumerate(res.columns)}
    names = [p.name for p in pr.members]
    n = 0
    for s in v.scenarios:
        if "amplitude" not in s.metrics:
            continue
        base, _, plant = s.name.partition("@")
        for r in s.requirements:
            got = res.values[0, col[(names.index(plant) if plant else 0, base, r.step, r.name)]]
            assert got == pytest.approx(r.value, rel=1e-7, abs=1e-9), (s.name, r.name)
            n += 1
    assert n >= 12


def test_a_pid_tuned_on_saturating_steps_alone_fails_its_linear_step_and_the_ladder_finds_one_that_holds(tmp_path):
    """The new user's motor stage: tuned without the checks the PID is nearly bang-bang (2 % overshoot on the 1 rad
    and 0.1 rad steps, both saturating) and overshoots over 20 % on its linear step; with them (the default) the
    engine's design holds 10 % at every amplitude."""
    (tmp_path / "plants").mkdir()
    (tmp_path / "plants" / "motor-stage.yaml").write_text((DATA / "plants" / "motor-stage.yaml").read_text())
    on = tmp_path / "motor-pid.yaml"
    on.write_text((DATA / "motor-pid.yaml").read_text())
    off = tmp_path / "motor-off.yaml"
    off.write_text(on.read_text() + "amplitude_checks: {check: false, reason: \"the design as tuned on the "
                                    "scenarios' sizes alone\"}\n")
    c_off = compile_spec(off, tmp_path / "b", None, report=False, physical_limit=False).certificate
    assert c_off["verdict"] == "pass" and not any("~" in s["name"] for s in c_off["verification"]["scenarios"])
    pr = load_problem(on)
    v = verify(pr, design_from_certificate(c_off, pr))
    lin = next(s for s in v.scenarios if s.name == "step-1rad~linear")
    over = next(r for r in lin.requirements if r.name == "overshoot")
    assert not over.passed and over.value > 15.0
    c_on = compile_spec(on, tmp_path / "b", None, report=False, physical_limit=False).certificate
    assert c_on["verdict"] == "pass"
    rungs = [s for s in c_on["verification"]["scenarios"] if "~" in s["name"]]
    assert [s["name"] for s in rungs] == ["step-1rad~linear", "step-1rad~1.2x-linear", "step-1rad~2x-linear",
                                          "step-1rad~4x-linear"]
    assert all(r["passed"] for s in rungs for r in s["requirements"])
