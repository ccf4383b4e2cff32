"""The two-mode finger model and bumpless switching."""
import numpy as np
import pytest
from scipy.signal import lfilter

from synth.families.pid import pid_realization
from synth.plant.library import load_plant
from synth.sim.closedloop import tf_to_ss, two_input
from synth.sim.hybrid import bumpless_state, simulate_finger


def _pid(Kp, Ki, Kd, Ka=0.0):
    return pid_realization(1.0, Kp, Ki, Kd, Ka, 0.004, 0.01, "zoh")


def test_bumpless_state_matches_the_target_and_starts_the_derivative_at_rest():
    ss, _ = _pid(0.6, 4.0, 0.003)
    w = np.array([0.1, 0.04])  # r, ym: error 0.06
    x = bumpless_state(ss, w, 1.7)
    B2, D2 = two_input(ss)
    assert float(ss.C @ x + D2 @ w) == pytest.approx(1.7, abs=1e-12)
    # at rest for a constant input: only the integrator moves, the derivative state is steady
    xn = ss.A @ x + B2 @ w
    assert xn[1] == pytest.approx(x[1], abs=1e-12)
    assert xn[0] != pytest.approx(x[0])


def test_finger_contact_force_and_release_follow_the_model():
    Gp_p, Gf_p = load_plant("ipmc1-position"), load_plant("ipmc1-force")
    Gp, Gf = tf_to_ss(Gp_p.num, Gp_p.den), tf_to_ss(Gf_p.num, Gf_p.den)
    pc, paw = _pid(0.5, 3.0, 0.0, 50.0)
    fc, faw = _pid(2000.0, 30000.0, 0.0, 0.0)
    t = np.arange(0, 30, 0.004)
    k_rel = int(20 / 0.004)
    r_pos = np.where(t >= 1, 0.3, 0.0)
    r_pos[k_rel:] = 0.0
    r_f = np.where(t >= 10, 1e-3, 1e-4)
    r_f[k_rel:] = 0.0
    tr = simulate_finger(t, Gp, Gf, pc, paw, fc, faw, 0.2, r_pos, r_f, k_rel, (-3, 3), unload_force=1e-5)
    kc = tr.contact_k
    assert kc is not None and t[kc] > 1
    # before contact: the tip is the free deflection of the position model driven by u
    p = lfilter(Gp_p.num, Gp_p.den, np.concatenate([[0.0], tr.u[:-1]]))  # strictly proper: u(k-1) onwards
    assert np.allclose(tr.free_deflection, p, atol=1e-9)
    assert np.all(tr.force[:kc] == 0) and tr.position[kc] == 0.2
    # in contact: F = max(0, Gf (u - u_c)) from rest at contact
    du = tr.u[kc:] - tr.u[kc - 1]
    f = lfilter(Gf_p.num, Gf_p.den, np.concatenate([[0.0], du[:-1]]))
    lost = tr.lost_k
    assert lost is not None and lost > k_rel
    assert np.allclose(tr.force[kc:lost], np.maximum(f[: lost - kc], 0.0), atol=1e-12)
    # the switches are bumpless: the applied voltage does not jump
    assert [s[1:] for s in tr.switches] == [(0, 1), (1, 0)]
    for k, _, _ in tr.switches:
        assert abs(tr.u[k] - tr.u[k - 1]) < 1e-9
    assert tr.retract_k >= k_rel and np.all(tr.mode[tr.retract_k:] == 0)


def test_bumpless_state_without_a_diagonal_basis_or_an_integrator():
    from synth.sim.closedloop import DiscreteSS
    jordan = DiscreteSS(np.array([[0.5, 1.0], [0.0, 0.5]]), np.array([0.0, 1.0]), np.array([1.0, 0.3]), 0.2)
    integ = DiscreteSS(np.array([[1.0, 1.0], [0.0, 1.0]]), np.array([0.0, 1.0]), np.array([1.0, 0.0]), 0.0)
    w = np.array([0.3, 0.1])
    for ss in (jordan, integ):
        x = bumpless_state(ss, w, -0.8)
        _, D2 = two_input(ss)
        assert float(ss.C @ x + D2 @ w) == pytest.approx(-0.8, abs=1e-12)


# --- every family takes over bumplessly; the computation delay holds in the two-mode loop ---------------------
def _committed(stem):
    """The committed design of specs/<stem>.yaml, rebuilt from its lock (an MPC as its QP law)."""
    from synth.certificate import design_from_certificate, read_certificate
    from synth.spec.load import load_problem
    problem = load_problem(f"specs/{stem}.yaml")
    return problem, design_from_certificate(read_certificate(f"controllers/{stem}.json"), problem)


@pytest.fixture(scope="module")
def lqr_and_mpc():
    from synth.families import loop_controller
    out = {}
    for fam in ("lqr", "mpc"):
        problem, design = _committed(f"ipmc1-position-{fam}")
        out[fam] = (problem, design, loop_controller(design, (problem.u_min, problem.u_max)))
    return out


@pytest.mark.parametrize("fam", ["lqr", "mpc"])
def test_an_lqr_and_an_mpc_take_over_at_the_applied_voltage(lqr_and_mpc, fam):
    """start_at: the first output is the voltage applied before the switch (a linear law, unsaturated: to
    rounding); with r == y the law then holds it (at rest); with r != y it starts there and moves."""
    _, design, ctrl = lqr_and_mpc[fam]
    assert (design.runner is not None) == (fam == "mpc")
    for r, y, u in [(0.2, 0.2, 1.3), (0.0, 0.0, -0.7), (0.25, 0.2, 1.1), (0.0, 0.2, 0.9)]:
        ctrl.reset()
        ctrl.start_at(r, y, u)
        assert abs(ctrl.step(r, y) - u) < 1e-9
        outs = [ctrl.step(r, y) for _ in range(50)]
        if r == y:
            assert max(abs(v - u) for v in outs) < 1e-9
        else:
            assert max(abs(v - u) for v in outs) > 1e-3
    if fam == "mpc":  # the unconstrained closed form every time: no QP was needed to hold or leave u
        assert ctrl.stats.osqp_calls == 0


@pytest.mark.parametrize("fam", ["lqr", "mpc"])
def test_a_finger_switches_bumplessly_into_and_out_of_an_lqr_or_an_mpc(lqr_and_mpc, fam):
    """The committed position LQR or MPC in the approach and the retract, a force PID between: both switches bumpless."""
    problem, _, ctrl = lqr_and_mpc[fam]
    Gp = problem.plant_ss()
    f = load_plant("ipmc1-force")
    Gf = tf_to_ss(f.num, f.den)
    fc, faw = _pid(2000.0, 30000.0, 0.0, 0.0)
    from synth.sim.hybrid import run_finger
    from synth.sim.sample import LinearRunner
    t = np.arange(0, 16, 0.004)
    k_rel = int(10 / 0.004)
    r_pos = np.where(t >= 1, 0.25, 0.0)
    r_pos[k_rel:] = 0.0
    r_f = np.where(t >= 5, 5e-4, 1e-4)
    r_f[k_rel:] = 0.0
    tr = run_finger(t, Gp, Gf, ctrl, LinearRunner(fc, faw, (-3, 3)), 0.2, r_pos, r_f, k_rel, (-3, 3), 1e-5)
    assert [s[1:] for s in tr.switches] == [(0, 1), (1, 0)]
    for k, _, _ in tr.switches:
        assert abs(tr.u[k] - tr.u[k - 1]) < 1e-9
    assert np.all(np.abs(tr.u[tr.switches[0][0] - 1]) < 3)  # unsaturated at the switch: the linear case
    assert abs(tr.position[-1]) < 0.01  # and the retract under the LQR / MPC settles at 0 mm


def test_the_computation_delay_holds_in_the_two_mode_loop():
    """One delay line of N samples between the controllers and the strip, in either mode: the free deflection
    is Gp driven by u_{k-N}, the force Gf driven by u_{k-N} - u_c from contact, u_c the voltage then at the strip."""
    Gp_p, Gf_p = load_plant("ipmc1-position"), load_plant("ipmc1-force")
    Gp, Gf = tf_to_ss(Gp_p.num, Gp_p.den), tf_to_ss(Gf_p.num, Gf_p.den)
    pc, paw = _pid(0.3, 2.0, 0.0, 50.0)
    fc, faw = _pid(1000.0, 15000.0, 0.0, 0.0)
    t = np.arange(0, 20, 0.004)
    k_rel = int(12 / 0.004)
    r_pos = np.where(t >= 1, 0.3, 0.0)
    r_pos[k_rel:] = 0.0
    r_f = np.where(t >= 6, 5e-4, 1e-4)
    r_f[k_rel:] = 0.0
    N = 3
    tr = simulate_finger(t, Gp, Gf, pc, paw, fc, faw, 0.2, r_pos, r_f, k_rel, (-3, 3), 1e-5, computation_delay=N)
    v = np.concatenate([np.zeros(N), tr.u[:-N]])  # what reaches the strip
    p = lfilter(Gp_p.num, Gp_p.den, np.concatenate([[0.0], v[:-1]]))
    assert np.allclose(tr.free_deflection, p, atol=1e-9)
    kc, lost = tr.contact_k, tr.lost_k
    assert kc is not None and lost is not None
    dv = v[kc:] - v[kc - 1]
    f = lfilter(Gf_p.num, Gf_p.den, np.concatenate([[0.0], dv[:-1]]))
    assert np.allclose(tr.force[kc:lost], np.maximum(f[: lost - kc], 0.0), atol=1e-12)
    for k, _, _ in tr.switches:
        assert abs(tr.u[k] - tr.u[k - 1]) < 1e-9
    # without the delay the same controllers give another trajectory: the line is in the loop
    tr0 = simulate_finger(t, Gp, Gf, pc, paw, fc, faw, 0.2, r_pos, r_f, k_rel, (-3, 3), 1e-5)
    assert tr0.contact_k != kc or np.max(np.abs(tr0.u - tr.u)) > 1e-3


def test_an_mpc_whose_plan_meets_a_limit_at_the_switch_leaves_a_small_jump_the_qp_decides(lqr_and_mpc):
    """Past the linear case: the closed form's plan beyond +/-3 V, the QP solves, and its first move is not
    exactly u -- the jump the sequence reports and holds to switch_jump_max."""
    _, _, ctrl = lqr_and_mpc["mpc"]
    ctrl.reset()
    ctrl.start_at(0.8, 0.0, 2.99)
    v = ctrl.step(0.8, 0.0)
    assert ctrl.stats.osqp_calls == 1 and -3 <= v <= 3
    assert 1e-6 < abs(v - 2.99) < 0.05
