"""MPC: the QP law (OSQP's embedded law), its unconstrained shortcut, offset-free tracking, hard limits."""
import copy
import json
import math
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sla

from synth.families.mpc import (EMBEDDED_FORM, EMBEDDED_SETTINGS, OSQP_RHO_DEFAULT, OSQP_RHO_GRID, MPCConfig,
                                choose_osqp_rho, embedded_law_problems, mpc_design, qp_error_bound, rebuild)
from synth.sim.closedloop import simulate
from synth.sim.runner import simulate_runner
from synth.spec.load import load_problem

ROOT = Path(__file__).resolve().parents[2]


def moved(obj):
    """Every finite nonzero float moved by three units in the last place (what another machine's rounding does)."""
    if isinstance(obj, float) and math.isfinite(obj) and obj != 0.0:
        return float(np.nextafter(np.nextafter(np.nextafter(obj, math.inf), math.inf), math.inf))
    if isinstance(obj, dict):
        return {k: moved(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [moved(v) for v in obj]
    return obj


@pytest.fixture(scope="module")
def problem():
    return load_problem("specs/ipmc1-position-mpc.yaml")


def _design(problem, N=25):
    return mpc_design(problem, MPCConfig(family="mpc"), N, 1.0, 1e-4, 1.0)


def test_shortcut_is_the_qp_solution_when_bounds_are_inactive(problem):
    d = _design(problem)
    c = d.runner
    c.reset()
    # the plan without limits is one matrix product of [xf[:n]; r - d_hat; u_prev]; its QP linear term is -H U
    U = c.KU @ np.r_[np.full(c.n, 0.01), 0.05, 0.0]
    f = -(c.Hfull @ U)
    assert np.allclose(sla.cho_solve(c.Hchol, -f), U)
    assert np.all(np.abs(U) < 3)
    c.solver.update(q=f)
    res = c.solver.solve(raise_error=False)
    assert res.info.status_val == 1
    assert np.allclose(res.x, U, atol=1e-4)


def test_runner_equals_its_linear_equivalent_inside_the_limits(problem):
    d = _design(problem)
    G = problem.plant_ss()
    t = np.arange(2500) * problem.Ts
    r = np.where(t >= 1, 0.05, 0.0)
    a = simulate_runner(G, d.runner, t, r, u_limits=(-3, 3))
    b = simulate(G, d.controller, t, r, u_limits=(-3, 3))
    assert d.runner.stats.osqp_calls == 0
    assert np.max(np.abs(a.y - b.y)) < 1e-9


def test_offset_free_and_hard_limits_on_an_unreachable_step(problem):
    d = _design(problem)
    G = problem.plant_ss()
    t = np.arange(5000) * problem.Ts
    small = simulate_runner(G, d.runner, t, np.full(5000, 0.1), u_limits=(-3, 3))
    assert small.y[-1] == pytest.approx(0.1, abs=1e-9)
    big = simulate_runner(G, d.runner, t, np.full(5000, 1.0), u_limits=(-3, 3))
    assert np.max(big.u_cmd) <= 3 + 1e-9 and np.min(big.u_cmd) >= -3 - 1e-9   # the QP itself respects the limits
    assert big.y[-1] == pytest.approx(3 * problem.plant.dc_gain, rel=1e-3)   # largest reachable position
    assert d.runner.stats.failures == 0


def test_certificate_fields(problem):
    d = _design(problem, 50)
    assert d.parameters["horizon"] == 50 and d.parameters["terminal_cost"] == "DARE"
    assert d.parameters["osqp_settings"]["warm_starting"] is True
    law = d.parameters["law"]
    for k in ("A", "B", "C", "Q", "P", "rho", "sigma", "horizon", "u_min", "u_max", "observer", "solver", "embedded"):
        assert k in law
    # the embedded law: what OSQP's generated code runs (no adaptive rho, no polishing); nothing depends on the
    # machine's speed (no adaptive rho; the time limit is OSQP's 1e10 s and embedded code has no timer)
    assert law["embedded"]["form"] == EMBEDDED_FORM and law["embedded"]["iteration_limit"] == 4000
    assert law["embedded"]["snap_V"] == pytest.approx(1e-6 + 1e-6 * 3)
    for k, v in EMBEDDED_SETTINGS.items():
        assert law["solver"][k] == v and type(law["solver"][k]) is type(v), k
    assert law["solver"]["time_limit"] >= 1e9 and law["solver"]["max_iter"] == 4000
    # a law built directly (not by the engine) runs OSQP's default rho, and says it was given, not chosen
    assert "rho" not in EMBEDDED_SETTINGS and law["solver"]["rho"] == OSQP_RHO_DEFAULT == 0.1
    assert law["embedded"]["rho"]["value"] == 0.1 and law["embedded"]["rho"]["chosen"].startswith("given")
    assert embedded_law_problems(law, 4000) == []
    assert d.parameters["osqp_settings"] == law["solver"]


def test_the_rho_grid():
    assert len(OSQP_RHO_GRID) == 11 and OSQP_RHO_GRID[0] == 1e-4 and OSQP_RHO_GRID[-1] == 10.0
    assert OSQP_RHO_DEFAULT in OSQP_RHO_GRID and list(OSQP_RHO_GRID) == sorted(OSQP_RHO_GRID)
    ratios = [b / a for a, b in zip(OSQP_RHO_GRID, OSQP_RHO_GRID[1:])]
    assert all(3.0 - 1e-12 <= q <= 10 / 3 + 1e-12 for q in ratios)  # log spaced, two per decade


SMALL_SPEC = """plant: ipmc1-position
controller: {family: mpc, osqp_max_iter: 1000}
actuator: {min: -3 V, max: 3 V}
requirements: {settling_time_max: 7.5 s, settling_band: 5 %}
scenarios:
"""


def _small(tmp_path, scenarios):
    spec = tmp_path / "s.yaml"
    spec.write_text(SMALL_SPEC + "".join(f"  - {s}\n" for s in scenarios))
    return load_problem(spec)


def _run_all(problem, d, rho):
    """Every scenario at one rho, in full: (worst, total, solves, failures, scenarios with a QP)."""
    from synth.verify.verifier import simulate_scenario
    d.runner.use_osqp_rho(rho)
    worst = total = solves = fails = 0
    with_qp = []
    for sc in problem.scenarios:
        simulate_scenario(problem, d, sc)
        st = d.runner.stats
        worst, total = max(worst, st.osqp_iters_max), total + sum(i for _, i, _ in st.qp_log)
        solves, fails = solves + st.osqp_calls, fails + st.failures
        if st.osqp_calls:
            with_qp.append(sc.name)
    return worst, total, solves, fails, with_qp


def test_rho_is_the_grid_s_fewest_worst_case_iterations_and_a_stopped_rho_could_not_win(tmp_path):
    problem = _small(tmp_path, ["{name: big, duration: 3 s, reference: [{at: 0.2 s, value: 0.8 mm}]}",
                                "{name: small, duration: 3 s, reference: [{at: 0.2 s, value: 50 um}]}"])
    d = mpc_design(problem, problem.controller, 25, 1.0, 1e-4, 1.0)
    grid = (1e-3, 1e-2, 0.1, 0.3, 1.0, 10.0)
    rho, rec = choose_osqp_rho(problem, d, grid=grid)
    full = {r: _run_all(problem, d, r) for r in grid}  # every rho in full, no run stopped
    want = min(grid, key=lambda r: (full[r][0], full[r][1], grid.index(r)))
    assert rho == want and rec["grid"] == list(grid) and [e["rho"] for e in rec["candidates"]] == list(grid)
    assert rec["scenarios_with_qp"] == full[rho][4] == ["big"]  # the closed-form scenario ran once only
    stopped = 0
    for e in rec["candidates"]:
        w, t, n, f, _ = full[e["rho"]]
        if "qp_iterations_max" in e:  # a complete run: the law's figures at that rho, exactly
            assert (e["qp_iterations_max"], e["qp_iterations_total"], e["qp_solves"], e["qp_failures"]) == (w, t, n, f)
        else:  # stopped: its worst case exceeds the limit, which is at least the chosen rho's
            stopped += 1
            assert w > e["qp_iterations_max_above"] >= full[rho][0]
    assert stopped >= 3 and rec["probe_limits"][0] == 100
    # the law built with it states it, and its verification is the chosen run
    d2 = mpc_design(problem, problem.controller, 25, 1.0, 1e-4, 1.0, osqp_rho=rho, rho_choice=rec)
    law = d2.parameters["law"]
    assert law["solver"]["rho"] == rho and law["embedded"]["rho"]["value"] == rho
    assert law["embedded"]["rho"]["candidates"] == rec["candidates"]
    assert embedded_law_problems(law, 1000) == []
    assert _run_all(problem, d2, rho)[:4] == full[rho][:4]
    # rebuilt from a certificate's entry: the certified rho, whatever the grid would choose now
    entry = dict(d2.parameters, law=json.loads(json.dumps(law)))
    entry["law"]["solver"]["rho"] = entry["law"]["embedded"]["rho"]["value"] = 0.07
    again = rebuild(problem, entry)
    assert again.runner.settings["rho"] == 0.07 and again.parameters["law"]["solver"]["rho"] == 0.07
    assert again.parameters["law"]["embedded"]["rho"]["candidates"] == rec["candidates"]


def test_without_a_qp_sample_rho_stays_the_default(tmp_path):
    problem = _small(tmp_path, ["{name: small, duration: 3 s, reference: [{at: 0.2 s, value: 50 um}]}"])
    d = mpc_design(problem, problem.controller, 25, 1.0, 1e-4, 1.0)
    rho, rec = choose_osqp_rho(problem, d)
    assert rho == OSQP_RHO_DEFAULT and "no QP sample" in rec["chosen"]
    assert rec["candidates"] == [{"rho": 0.1, "qp_iterations_max": 0, "qp_iterations_total": 0, "qp_solves": 0,
                                  "qp_failures": 0}]


def test_a_law_that_is_not_the_embedded_one_is_named():
    law = json.loads((ROOT / "controllers" / "ipmc3-position-mpc.json").read_text())["controller"]["law"]
    assert embedded_law_problems(law, 4000) == []
    assert embedded_law_problems(moved(law), 4000) == []  # a lock moved by a few ulps still holds
    assert any("max_iter" in m for m in embedded_law_problems(law, 3000))
    old = copy.deepcopy(law)
    del old["embedded"]
    old["solver"].update(polishing=True, adaptive_rho=True)
    msgs = embedded_law_problems(old, 4000)
    assert len(msgs) == 5 and "law.embedded.form is missing" in msgs[0], msgs
    assert any("solver.polishing is True" in m for m in msgs) and any("adaptive_rho is True" in m for m in msgs)
    assert any("law.embedded.rho is missing" in m for m in msgs)
    # rho is the design's: any positive number, stated alike in solver.rho and embedded.rho.value
    for r in (1e-4, 0.01, 0.1, 7.5):
        other = copy.deepcopy(law)
        other["solver"]["rho"] = other["embedded"]["rho"]["value"] = r
        assert embedded_law_problems(other, 4000) == [], r
    for r in (0.0, -0.1, "0.1", True, None):
        bad = copy.deepcopy(law)
        bad["solver"]["rho"] = r
        assert any("solver.rho is" in m and "positive" in m for m in embedded_law_problems(bad, 4000)), r
    bad = copy.deepcopy(law)
    bad["embedded"]["rho"]["value"] = law["solver"]["rho"] * 2
    assert any("law.embedded.rho.value is" in m for m in embedded_law_problems(bad, 4000))


def test_verify_refuses_a_lock_whose_law_is_not_the_embedded_one(tmp_path):
    from synth.lock import check_locked
    cert = json.loads((ROOT / "controllers" / "ipmc3-position-mpc.json").read_text())
    cert["controller"]["law"]["solver"]["polishing"] = True
    (tmp_path / "ipmc3-position-mpc.json").write_text(json.dumps(cert))
    res = check_locked(ROOT / "specs" / "ipmc3-position-mpc.yaml", tmp_path)
    assert not res.ok and res.verification is None  # refused before anything is re-simulated
    assert "is not the embedded OSQP law" in res.messages[0] and "recompile with --relock" in res.messages[0]


def test_reset_restarts_the_solver_and_a_run_does_not_depend_on_what_ran_before(problem):
    d = _design(problem)
    G = problem.plant_ss()
    t = np.arange(1500) * problem.Ts
    big = np.where(t >= 0.2, 0.8, 0.0)
    other = np.where(t >= 0.2, -0.7, 0.0)
    a = simulate_runner(G, d.runner, t, big, u_limits=(-3, 3))
    log = list(d.runner.stats.qp_log)
    assert d.runner.stats.osqp_calls > 10
    simulate_runner(G, d.runner, t, other, u_limits=(-3, 3))  # leaves other duals in the solver
    b = simulate_runner(G, d.runner, t, big, u_limits=(-3, 3))
    assert np.array_equal(a.u, b.u) and d.runner.stats.qp_log == log


def test_qp_error_bound_holds_against_the_exact_qp(problem):
    """Every QP sample's voltage is within qp_error_bound of the QP's exact solution (OSQP at 1e-12, polished)."""
    d = _design(problem)
    c = d.runner
    k = c.qp_error_constants()
    assert k["derived"] and k["snap"] == c.snap
    seen = []
    orig = c.solver.update

    def update(q=None, **kw):
        seen.append(np.array(q))
        return orig(q=q, **kw)
    c.solver.update = update
    G = problem.plant_ss()
    t = np.arange(1500) * problem.Ts
    tr = simulate_runner(G, c, t, np.where(t >= 0.2, 0.8, 0.0), u_limits=(-3, 3))
    c.solver.update = orig
    assert len(seen) == c.stats.osqp_calls > 10 and c.stats.failures == 0
    exact = c.fresh_solver()
    exact.update_settings(eps_abs=1e-12, eps_rel=1e-12, polishing=True, max_iter=100000)
    worst = 0.0
    for (kk, _, _), q in zip(c.stats.qp_log, seen):
        ref = exact.solve(raise_error=False) if exact.update(q=q) is None else None
        assert ref.info.status_val == 1
        u_star = float(np.clip(ref.x[0], -3, 3))
        b = qp_error_bound(k, float(np.max(np.abs(q))))
        assert abs(tr.u[kk] - u_star) <= b, (kk, tr.u[kk], u_star, b)
        worst = max(worst, abs(tr.u[kk] - u_star) / b)
    assert worst < 0.5
    assert qp_error_bound(dict(k, derived=False), 1.0) == math.inf
    # the bound holds for any positive rho (the law's, in the constants), for no other
    assert k["rho"] == c.settings["rho"] and qp_error_bound(dict(k, rho=3.0), 1.0) == qp_error_bound(k, 1.0)
    assert qp_error_bound(dict(k, rho=0.0), 1.0) == math.inf


def test_linear_equivalent_in_closed_form_equals_the_batch_and_the_law(problem):
    from synth.families.mpc import Prediction, _plant, mpc_linear_batch
    d = mpc_design(problem, MPCConfig(family="mpc"), 25, 1.0, 1e-3, 0.3)
    G = _plant(problem)
    b = mpc_linear_batch(problem, MPCConfig(family="mpc"), Prediction(G.A, G.B, G.C, 25), [1.0], [1e-3], [0.3])
    lin = d.controller
    assert np.allclose(b.A[0], lin.A, atol=1e-9) and np.allclose(b.By[0], lin.B[:, 1], atol=1e-9)
    assert np.allclose(b.C[0], lin.C, atol=1e-9) and abs(b.Dy[0] - lin.D[1]) < 1e-9
    # one step of the QP law inside the limits is the linear law
    c = d.runner
    c.reset()
    u = c.step(0.01, 0.002)
    xi = np.zeros(lin.n)
    assert u == pytest.approx(float(lin.C @ xi + lin.D[0] * 0.01 + lin.D[1] * 0.002), abs=1e-12)


def test_observer_noise_figures_against_python_control(problem):
    """The MPC observer's bandwidth and noise gains, recomputed with python-control from the certified law."""
    import control as ct
    d = _design(problem, 25)
    fig = d.parameters["observer_noise"]
    obs = d.parameters["law"]["observer"]
    Aa, Ca = np.array(obs["A"]), np.array(obs["C"])
    M = np.array(obs["M"])  # current form: xf = xa + M (y_m - Ca xa)
    F = np.eye(Aa.shape[0]) - np.outer(M, Ca)
    est = ct.ss(Aa @ F, (Aa @ M).reshape(-1, 1), (Ca @ F).reshape(1, -1), float(Ca @ M), problem.Ts)
    wn, _, _ = ct.damp(est, doprint=False)
    assert sorted(fig["observer_poles_hz"]) == pytest.approx(sorted(wn / (2 * np.pi)), rel=1e-9)
    assert fig["bandwidth_hz"] == pytest.approx(max(wn) / (2 * np.pi), rel=1e-9)
    assert fig["estimate_gain_dc"] == pytest.approx(1.0, rel=1e-9)  # offset-free: the disturbance takes the offset
    assert fig["estimate_gain_nyquist"] == pytest.approx(abs(est(-1.0)), rel=1e-9)
    lin = d.controller
    fb = ct.ss(lin.A, lin.B[:, 1:2], lin.C.reshape(1, -1), lin.D[1], problem.Ts)
    assert fig["feedback_gain_nyquist_V_per_unit"] == pytest.approx(abs(fb(-1.0)), rel=1e-7)
