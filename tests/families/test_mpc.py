"""MPC: the QP law, its unconstrained shortcut, offset-free tracking, hard limits."""
import numpy as np
import pytest
import scipy.linalg as sla

from synth.families.mpc import MPCConfig, mpc_design
from synth.sim.closedloop import simulate
from synth.sim.runner import simulate_runner
from synth.spec.load import load_problem


@pytest.fixture(scope="module")
def problem():
    return load_problem("specs/ipmc1-position-mpc.yaml")


def _design(problem, N=25):
    return mpc_design(problem, MPCConfig(family="mpc"), N, 1.0, 1e-4, 1.0)


def test_shortcut_is_the_qp_solution_when_bounds_are_inactive(problem):
    d = _design(problem)
    c = d.runner
    c.reset()
    f = c.linear_term(np.r_[np.full(c.n, 0.01), 0.0], 0.05, 0.0)
    U = -sla.cho_solve(c.Hchol, f)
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
