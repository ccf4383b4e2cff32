"""The engine's Mt, disk margin, noise gain and max |W T| are the verifier's: the same values, the same verdicts."""
import json
import math
from dataclasses import replace

import numpy as np
import pytest

from synth.analysis.loop import analyze_loop
from synth.analysis.peaks import UnmodelledDynamics
from synth.families.pid import PIDConfig, _design, pid_batch, pid_space
from synth.search.evaluate import BatchEvaluator
from synth.sim.closedloop import closed_loop_matrices
from synth.spec.load import load_problem
from synth.verify.verifier import peak_requirements


def _candidates(problem, n=12, seed=0):
    """The search box's starts and n random points of it (PID gains)."""
    names, lo, hi, gains, starts, mode, _ = pid_space(problem, PIDConfig(family="pid"))
    X = np.vstack([np.array(starts), lo + (hi - lo) * np.random.default_rng(seed).random((n, lo.size))])
    return gains(X)[:5]


@pytest.fixture(scope="module")
def problem():
    p = load_problem("specs/ipmc1-position-pid.yaml")
    # one scenario is enough: the loop columns do not depend on the runs
    return replace(p, uncertainty=(), scenarios=p.scenarios[:1], requirements=p.requirements.replace(
        complementary_peak_max=1.2, disk_margin_min=50.0, noise_gain_max=6.0,
        unmodelled_dynamics=UnmodelledDynamics(0.2, 2.0, 2.0)))


def test_engine_peaks_equal_the_verifier(problem):
    # random points of the search box (mostly unstable loops), and the lock's gains scaled (stable, each requirement
    # met by some and missed by others)
    lock = json.loads(open("controllers/ipmc1-position-pid.json", encoding="utf-8").read())["controller"]
    s = np.array([0.5, 0.8, 1.0, 1.25, 1.6, 2.5])
    Kp, Ki, Kd, T, Ka = (np.concatenate([a, b]) for a, b in zip(
        _candidates(problem, n=6), (lock["Kp"] * s, lock["Ki"] * s, lock["Kd"] * s, np.full(6, lock["T"]),
                                    np.full(6, lock["Ka"]))))
    res = BatchEvaluator(problem).evaluate(pid_batch(Kp, Ki, Kd, T, Ka, problem.Ts), table=True)
    names = ("complementary_peak", "disk_margin", "noise_gain", "unmodelled_dynamics")
    p = problem.plant
    seen = {"stable": 0, "unstable": 0, "met": 0, "missed": 0}
    for i in range(len(Kp)):
        d = _design(problem, 1.0, Kp[i], Ki[i], Kd[i], Ka[i], "zoh", T[i], {}, "t")
        la = analyze_loop(p.num, p.den, d.num, d.den, p.Ts, p.band_hz, unmodelled=problem.requirements.unmodelled_dynamics)
        A = closed_loop_matrices(problem.plant_ss(), d.controller)[0]
        stable = bool(np.max(np.abs(np.linalg.eigvals(A))) < 1.0)
        seen["stable" if stable else "unstable"] += 1
        want = {r.name: r for r in peak_requirements(problem.requirements, la.peaks, stable, p.output_unit)}
        slack = res.relative_slack()[i]
        for k, c in enumerate(res.columns):
            if c.name not in names:
                continue
            r, val = want[c.name], res.values[i, k]
            if math.isinf(r.value):
                assert val == r.value, (i, c.name, val, r.value)
            else:
                assert val == pytest.approx(r.value, rel=1e-6), (i, c.name, val, r.value)
            assert bool(slack[k] >= 0) == r.passed, (i, c.name, val, r.value)  # the engine's verdict is the verifier's
            seen["met" if r.passed else "missed"] += 1
    assert min(seen.values()) > 0, seen
