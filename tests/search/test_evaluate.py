"""The batch evaluator gives the verifier's values: same kernel, same STEPSPECS core, same definitions."""
import math

import numpy as np
import pytest

from synth.families.pid import _design, pid_batch, pid_space, PIDConfig
from synth.spec.load import load_problem
from synth.search.evaluate import BatchEvaluator, ControllerBatch
from synth.verify.verifier import verify


@pytest.fixture(scope="module")
def problem():
    from dataclasses import replace
    p = load_problem("specs/ipmc1-position-pid.yaml")
    # every loop requirement the evaluator knows, so each is compared with the verifier's value
    return replace(p, uncertainty=(), requirements=p.requirements.replace(
        gain_margin_min=6.0, peak_sensitivity_max=2.0, crossover_max=5.0))


def _candidates(problem, n=12, seed=0):
    cfg = PIDConfig(family="pid")
    names, lo, hi, gains, starts, mode, _ = pid_space(problem, cfg)
    rng = np.random.default_rng(seed)
    X = np.vstack([np.array(starts), lo + (hi - lo) * rng.random((n, lo.size))])
    return gains(X)[:5]


@pytest.fixture(scope="module")
def delayed_problem():
    """The PID spec of the lag with 10 samples of input dead time (tests/data), every loop requirement added."""
    from dataclasses import replace
    p = load_problem("tests/data/lag-dead-time-pid.yaml")
    return replace(p, requirements=p.requirements.replace(gain_margin_min=6.0, crossover_max=2.0))


def test_batch_values_equal_the_verifier(problem):
    _values_equal_the_verifier(problem)


def test_batch_values_equal_the_verifier_with_dead_time(delayed_problem):
    """The kernel's delay line and the verifier's (its plant from problem.plant_ss()) give the same numbers."""
    assert delayed_problem.plant.input_delay_samples == 10
    _values_equal_the_verifier(delayed_problem)


def _values_equal_the_verifier(problem):
    Kp, Ki, Kd, T, Ka = _candidates(problem)
    ev = BatchEvaluator(problem)
    res = ev.evaluate(pid_batch(Kp, Ki, Kd, T, Ka, problem.Ts), table=True)
    checked = 0
    for i in range(len(Kp)):
        v = verify(problem, _design(problem, 1.0, Kp[i], Ki[i], Kd[i], Ka[i], "zoh", T[i], {}, "t"))
        stable = v.frequency_requirements[0].value < 1
        assert bool(res.feasible[i]) == v.passed, i
        for c, val in zip(res.columns, res.values[i]):
            if c.scenario is None:
                r = next(r for r in v.frequency_requirements if r.name == c.name)
                if c.name in ("phase_margin", "gain_margin", "peak_sensitivity") and not stable:
                    assert abs(val) == math.inf
                    continue
                tol = 1e-6 if c.name in ("phase_margin", "gain_margin", "peak_sensitivity", "crossover") else 1e-9
            else:
                s = next(s for s in v.scenarios if s.name == c.scenario)
                r = next(r for r in s.requirements if r.name == c.name and r.step == c.step)
                tol = 1e-9
            if math.isinf(r.value) or math.isinf(val):
                assert (math.isinf(r.value) and math.isinf(val)) or not stable, (c, val, r.value)
            else:
                assert val == pytest.approx(r.value, rel=tol, abs=tol), (c, val, r.value)
            checked += 1
        if v.passed:
            assert res.objective[i] == pytest.approx(v.worst("settling_time"), rel=1e-12)
    assert checked > 100


def test_screening_cuts_runs_and_the_quiet_start_is_exact(problem):
    Kp, Ki, Kd, T, Ka = _candidates(problem, n=4, seed=1)
    b = pid_batch(Kp, Ki, Kd, T, Ka, problem.Ts)
    full = BatchEvaluator(problem).evaluate(b)
    short = BatchEvaluator(problem, screen_s=3.0)
    assert all(sc.t.size < 1000 for sc in short.scenarios)
    res = short.evaluate(b)
    # a run that settled within 3 s after its step and stayed: the same objective either way
    same = full.feasible & (full.objective < 2.0)
    assert np.allclose(res.objective[same], full.objective[same])


def test_members_batch_gives_each_plant_its_own_verdict(problem):
    from synth.plant.uncertainty import perturbed_plants
    members = perturbed_plants(problem.plant, "gain", 6, seed=3, amount=0.5)
    Kp, Ki, Kd, T, Ka = (v[:1] for v in _candidates(problem, n=1))
    d = _design(problem, 1.0, Kp[0], Ki[0], Kd[0], Ka[0], "zoh", T[0], {}, "t")
    res = BatchEvaluator(problem, plants=members, excused=(), unreachable=()).evaluate(
        ControllerBatch.of(d.controller, d.anti_windup), table=True)
    for i, m in enumerate(members):
        v = verify(problem.with_plant(m), d)
        cols = [k for k, c in enumerate(res.columns) if c.plant == i]
        slack = res.relative_slack()[0][cols]
        vals = res.values[0][cols]
        names = [res.columns[k].name for k in cols]
        ok = all((vals[j] < 1) if n == "closed_loop_stable" else slack[j] >= 0 for j, n in enumerate(names))
        assert ok == v.passed


def test_two_degree_of_freedom_batch_equals_its_realisation(problem):
    from synth.families.pid import pid_realization
    from synth.sim.closedloop import simulate
    b = pid_batch([2.0], [9.0], [-0.05], [0.02], [5.0], problem.Ts, "zoh", [0.7], [0.0])
    ss, aw = pid_realization(1.0, 2.0, 9.0, -0.05, 5.0, problem.Ts, 0.02, "zoh", 0.7, 0.0)
    assert np.allclose(b.A[0], ss.A) and np.allclose(b.Br[0], ss.B[:, 0]) and np.allclose(b.By[0], ss.B[:, 1])
    assert b.Dr[0] == pytest.approx(ss.D[0]) and b.Dy[0] == pytest.approx(ss.D[1])
    # c = 0: a reference step gives no derivative kick; the feedback path (and every margin) is unchanged
    t = np.arange(500) * problem.Ts
    r = (t >= 0.1) * 0.1
    G = problem.plant_ss()
    one = simulate(G, ss, t, r, u_limits=(-3, 3), anti_windup=aw)
    k = int(np.argmax(r > 0))
    assert one.u[k] == pytest.approx(0.7 * 2.0 * 0.1 + 9.0 * 0.0 * 0.1, abs=1e-12)


def _long_delay_problem(tmp_path, N=60):
    """1/(s + 1) at Ts = 20 ms with N samples of dead time, a PID spec: N + 3 closed-loop states."""
    (tmp_path / "pyproject.toml").write_text('[project]\nname = "t"\nversion = "0"\n')
    (tmp_path / "plants").mkdir()
    (tmp_path / "plants" / "lag-long.yaml").write_text(
        "name: lag-long\ndescription: lag with dead time\nquantity: position\ninput_unit: V\noutput_unit: mm\n"
        f"sample_time: 0.02\ninput_delay: {N} samples\ndiscretization: zoh\n"
        "published:\n  ct_tf: {num: [1], den: [1, 1], source: test}\nuse: ct_tf\nuse_reason: test\nprovenance: test\n")
    (tmp_path / "s.yaml").write_text(
        "plant: lag-long\ncontroller: {family: pid}\nactuator: {min: -10 V, max: 10 V}\n"
        "requirements: {overshoot_max: 20 %, settling_time_max: 25 s, settling_band: 2 %,"
        " zero_steady_state_error: true, phase_margin_min: 45 deg}\n"
        "scenarios:\n  - {name: step, duration: 30 s, reference: [{at: 1 s, value: 1 mm}]}\n")
    return load_problem(tmp_path / "s.yaml")


def test_long_dead_time_stability_from_the_roots_is_the_eigenvalues(tmp_path):
    """The engine's merit on a long dead time: poles from the characteristic polynomial, decisions the eigenvalues'."""
    from synth.search.evaluate import _closed_loop, _delay_poles
    problem = _long_delay_problem(tmp_path)
    ev = BatchEvaluator(problem)
    G, p = ev.ss[0], ev.plants[0]
    assert G.delay_form[1] == 60 and G.n == 61
    Kp, Ki, Kd, T, Ka = _candidates(problem, n=60, seed=2)
    b = pid_batch(Kp, Ki, Kd, T, Ka, problem.Ts)
    exact, T1e = _closed_loop(b, G, exact=True)
    fast, T1f = _closed_loop(b, G, exact=False, tf=(p.num, p.den))
    assert np.array_equal(exact < 1, fast < 1) and 0 < np.sum(exact < 1) < exact.size
    np.testing.assert_allclose(fast, exact, rtol=1e-10)
    np.testing.assert_allclose(T1f, T1e, rtol=1e-12, atol=1e-12)
    rho, bound, low = _delay_poles(b, (p.num, p.den), 60, np.ones(exact.size, bool))
    # the inclusion holds the eigenvalues' radius: low <= radius <= bound
    assert np.all(exact <= bound * (1 + 1e-12)) and np.all(exact >= low * (1 - 1e-12))
    assert np.sum(np.isfinite(low)) > 0 and np.all(np.isfinite(bound))
    # the engine's merit (roots) and the table's (eigenvalues): the same verdicts and merits to rounding
    m, t = ev.evaluate(b), ev.evaluate(b, table=True)
    assert np.array_equal(m.feasible, t.feasible)
    np.testing.assert_allclose(m.merit, t.merit, rtol=1e-12)


def test_skipping_the_runs_of_loop_infeasible_candidates_keeps_every_other_merit(problem, same_numbers):
    """``skip_loop_infeasible``: a candidate that misses a loop requirement is left unsimulated (infeasible, merit
    above INFEASIBLE_BASE, as its exact merit is); every other candidate's merit is the exact one."""
    from synth.search.evaluate import INFEASIBLE_BASE
    Kp, Ki, Kd, T, Ka = _candidates(problem, n=20, seed=4)
    ev = BatchEvaluator(problem)
    batch = pid_batch(Kp, Ki, Kd, T, Ka, problem.Ts)
    exact = ev.evaluate(batch, table=True)
    skipped = ev.evaluate(batch, skip_loop_infeasible=True)
    loop = [k for k, c in enumerate(exact.columns) if c.scenario is None]
    slack = exact.relative_slack()[:, loop]
    loop_ok = np.all(slack >= 0, axis=1)
    assert 0 < loop_ok.sum() < len(Kp)  # both kinds in the batch
    same_numbers(skipped.merit[loop_ok].tolist(), exact.merit[loop_ok].tolist())
    assert np.all(skipped.merit[~loop_ok] >= INFEASIBLE_BASE) and np.all(exact.merit[~loop_ok] >= INFEASIBLE_BASE)


@pytest.fixture(scope="module")
def robust_pid():
    """ipmc2-position-robust's problem (five plants, a load, noise, amplitude checks) and PIDs around its lock."""
    import json
    p = load_problem("specs/ipmc2-position-robust.yaml")
    k = json.load(open("controllers/ipmc2-position-robust.json"))["controller"]
    rng = np.random.default_rng(11)
    n = 24
    f = np.exp(rng.normal(0.0, 0.08, (5, n)))
    f[:, 0] = 1.0  # the lock's own PID first
    batch = pid_batch(k["Kp"] * f[0], k["Ki"] * f[1], k["Kd"] * f[2], np.full(n, k["T"]), np.full(n, k["Ka"]), p.Ts,
                      k["form"], k["b"] * f[3], k["c"], k["T_f"] * f[4])
    return p, batch


def test_prefix_runs_bound_every_run_requirement_from_below(robust_pid, same_numbers):
    """Runs cut a time after their last event: every run requirement's value (all are maxima, sums, counts or times),
    and the worst settling time, is at most the whole run's."""
    problem, batch = robust_pid
    ev = BatchEvaluator(problem)
    exact = ev.evaluate(batch, table=True)
    col_index = {(c.plant, c.scenario, c.step, c.name): k for k, c in enumerate(ev.columns)}
    run = [k for k, c in enumerate(ev.columns) if c.scenario is not None]
    assert {ev.columns[k].kind for k in run} == {"max"} and any(sc.rung for sc in ev.scenarios)
    for horizon in (0.3, 1.0, 3.0):
        V = np.full_like(exact.values, np.nan)
        settle, other = np.zeros((len(ev.plants), batch.size)), np.zeros((len(ev.plants), batch.size))
        cut = ev._prefix_scenarios(horizon)
        assert any(sc.prefix for sc in cut)
        ev._run_columns(batch, V, col_index, settle, other, cut)
        assert np.all(V[:, run] <= exact.values[:, run])
        assert np.all(settle.max(axis=0) <= exact.objective)
    # the bound is tight once the prefix reaches past every settling: the lock's design settles in 1.40 s
    same_numbers(float(settle.max(axis=0)[0]), float(exact.objective[0]))


def test_merits_bounded_below_a_threshold_are_exact_or_known_no_better(robust_pid, same_numbers):
    """``evaluate(below=m)``: each merit is the exact one, or a lower bound that reaches m (then the exact merit does
    too): what a compass step from a point of merit m needs."""
    problem, batch = robust_pid
    ev = BatchEvaluator(problem)
    exact = ev.evaluate(batch)
    below = float(exact.merit[0]) * 1.02  # the lock's merit and a little: some candidates beat it
    res = ev.evaluate(batch, below=below)
    assert 0 < res.exact.sum() < batch.size
    same_numbers(res.merit[res.exact].tolist(), exact.merit[res.exact].tolist())
    assert np.all(res.merit[~res.exact] >= below) and np.all(exact.merit[~res.exact] >= below)
    assert np.all(res.exact[exact.merit < below])  # a candidate that beats ``below`` always runs whole
    # one that misses a loop requirement is not run at all: its merit counts its loop violation, a lower bound too
    table = ev.evaluate(batch, table=True)
    loop = [k for k, c in enumerate(table.columns) if c.scenario is None]
    missed = ~np.all(table.relative_slack()[:, loop] >= 0, axis=1)
    assert missed.any() and not res.exact[missed].any()
    assert np.all(res.merit[missed] <= exact.merit[missed]) and np.all(res.merit[missed] >= 1e6)
    with pytest.raises(ValueError, match="feasible merit"):
        ev.evaluate(batch, below=2e6)
