"""The MPC's compiled loop (synth.families.mpc_loop) is the law sample by sample: same QPs, same answers.

Each case runs one scenario twice, through ``MPCController.step`` (the plain run, OSQP's Python
interface) and through the compiled loop: every QP solve must happen at the same samples with the
same iterations and status, the fallbacks alike, and the trajectories and the law's final state
agree to RUN_AGREEMENT. A shortcut that skipped a QP, changed a warm start or an answer would fail.
"""
import os

import numpy as np
import pytest

from synth.certificate import read_certificate
from synth.families.mpc import MPCController, certified_osqp_rho, disturbance_model
from synth.families.mpc_loop import RUN_AGREEMENT
from synth.plant.uncertainty import perturbed_plants
from synth.robust import default_jobs
from synth.sim.closedloop import tf_to_ss
from synth.sim.runner import simulate_runner
from synth.spec.load import load_problem


def _both(ctrl, G, t, r, **kw):
    plain = simulate_runner(G, ctrl, t, r, **kw)
    log, fails, fb = list(ctrl.stats.qp_log), ctrl.stats.failures, list(ctrl.stats.fallback_samples)
    state = (ctrl.xa.copy(), ctrl.plan.copy(), ctrl.u_prev, ctrl.k)
    fast = simulate_runner(G, ctrl, t, r, timed=False, **kw)
    assert ctrl.stats.qp_log == log and ctrl.stats.failures == fails and ctrl.stats.fallback_samples == fb
    assert ctrl.stats.osqp_calls == len(log) and ctrl.stats.osqp_iters_max == max((i for _, i, _ in log), default=0)
    for a, b in ((plain.y, fast.y), (plain.u, fast.u), (plain.u_cmd, fast.u_cmd)):
        assert np.max(np.abs(a - b)) <= RUN_AGREEMENT
    xa, plan, u_prev, k = state
    assert np.max(np.abs(xa - ctrl.xa)) <= RUN_AGREEMENT and np.max(np.abs(plan - ctrl.plan)) <= RUN_AGREEMENT
    assert abs(u_prev - ctrl.u_prev) <= RUN_AGREEMENT and k == ctrl.k
    return log


def test_a_saturated_run_of_the_committed_law_solves_the_same_qps():
    """The committed ipmc1-position MPC on a member with 15 % less gain: the 0.8 mm step is out of its reach, so
    the voltage saturates and (almost) every sample after the step is a QP; then back inside the limits."""
    problem = load_problem("specs/ipmc1-position-mpc.yaml")
    cert = read_certificate("controllers/ipmc1-position-mpc.json")
    e, cfg, G = cert["controller"], problem.controller, problem.plant_ss()
    # the law alone, as rebuild makes it (its linear equivalent's transfer function is not needed here)
    ctrl = MPCController(G.A, G.B, G.C, problem.Ts, problem.u_min, problem.u_max, e["horizon"], e["q"], e["rho"],
                         e["sigma"], cfg.slew_max, e["disturbance_noise"], cfg.measurement_noise, cfg.osqp_max_iter,
                         disturbance_model(cfg, G.A), osqp_rho=certified_osqp_rho(e)[0])
    low = perturbed_plants(problem.plant, "gain", 6, 0, amount=0.2)[3]
    assert low.name.endswith("x0.8502")
    member = problem.with_plant(low)
    G = member.plant_ss()
    t = np.arange(1000) * problem.Ts
    r = np.where(t >= 0.2, 0.8, 0.0) - np.where(t >= 2.5, 0.7, 0.0)   # 0.8 mm (unreachable), then 0.1 mm
    noise = 1e-3 * np.random.default_rng(0).standard_normal(t.size)
    log = _both(ctrl, G, t, r, u_limits=(problem.u_min, problem.u_max), noise=noise)
    assert len(log) > 500 and all(k < 625 for k, _, _ in log)  # saturated, then the closed form again


@pytest.mark.parametrize("disturbance", ["output", "input"])
def test_every_branch_dead_time_slew_limit_noise_disturbance_load_and_fallbacks(disturbance):
    """A plant with 3 samples of dead time (the delay line; the law's model has them as states), a slew limit (the
    bounds move with the previous voltage), noise, an output disturbance and a load step; with the noise some
    QPs with the slew limit reach the law's iteration limit, and the shifted plan is applied (the fallback)."""
    Ts = 0.01
    G = tf_to_ss(np.array([0.0, 0.02]), np.array([1.0, -1.7, 0.72, 0.0, 0.0, 0.0]))
    assert G.delay_form is not None and G.delay_form[1] == 3
    ctrl = MPCController(G.A, G.B, G.C, Ts, -2.0, 2.0, 12, 1.0, 1e-3, 1e-2, 40.0, 1e-4, 1e-4, 400, disturbance)
    t = np.arange(600) * Ts
    r = np.where(t >= 0.1, 1.0, 0.0) - np.where(t >= 3.0, 0.7, 0.0)
    noise = 1e-3 * np.random.default_rng(1).standard_normal(t.size)
    log = _both(ctrl, G, t, r, u_limits=(-2.0, 2.0), noise=noise, disturbance=np.where(t >= 4.0, 0.05, 0.0),
                load=np.where(t >= 5.0, 0.3, 0.0))
    assert 20 < len(log) < t.size - 100 and ctrl.stats.failures > 10  # QPs, fallbacks and closed-form samples


def test_synth_robust_runs_an_mpc_on_every_core_and_a_linear_controller_in_process():
    assert default_jobs("specs/ipmc1-position-mpc.yaml", "controllers", 100) == min(os.cpu_count() or 1, 10)
    assert default_jobs("specs/ipmc1-position-mpc.yaml", "controllers", 15) == 1     # too few members for a pool
    assert default_jobs("specs/ipmc1-position-pid.yaml", "controllers", 100) == 1    # one batch evaluation
    assert default_jobs("specs/no-such-spec.yaml", "controllers", 100) == 1          # the report says why


@pytest.mark.parametrize("n", [1, 7, 100])
def test_member_chunks_on_a_pool_cover_every_member_once_in_order(n):
    from synth.verify import montecarlo

    class Pool:  # an executor of two workers that records its tasks and runs nothing
        workers = 2
        sizes = []

        def map(self, fn, tasks):
            tasks = list(tasks)
            Pool.sizes = [len(t[2]) for t in tasks]
            return [list(t[2]) for t in tasks]
    problem = load_problem("specs/ipmc1-position-mpc.yaml")
    assert montecarlo.verify_members(problem, {}, list(range(n)), Pool()) == list(range(n))
    assert max(Pool.sizes) <= montecarlo.CHUNK and len(Pool.sizes) <= montecarlo.CHUNKS_PER_WORKER * Pool.workers
