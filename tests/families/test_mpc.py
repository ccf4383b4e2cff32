"""MPC: the QP law (OSQP's embedded law), its unconstrained shortcut, offset-free tracking, hard limits."""
import copy
import json
import math
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sla

from synth.families.mpc import (EMBEDDED_FORM, EMBEDDED_SETTINGS, MPCConfig, embedded_law_problems, mpc_design,
                                qp_error_bound)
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
    assert embedded_law_problems(law, 4000) == []
    assert d.parameters["osqp_settings"] == law["solver"]


def test_a_law_that_is_not_the_embedded_one_is_named():
    law = json.loads((ROOT / "controllers" / "ipmc3-position-mpc.json").read_text())["controller"]["law"]
    assert embedded_law_problems(law, 4000) == []
    assert embedded_law_problems(moved(law), 4000) == []  # a lock moved by a few ulps still holds
    assert any("max_iter" in m for m in embedded_law_problems(law, 3000))
    old = copy.deepcopy(law)
    del old["embedded"]
    old["solver"].update(polishing=True, adaptive_rho=True)
    msgs = embedded_law_problems(old, 4000)
    assert len(msgs) == 4 and "law.embedded.form is missing" in msgs[0], msgs
    assert any("solver.polishing is True" in m for m in msgs) and any("adaptive_rho is True" in m for m in msgs)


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
