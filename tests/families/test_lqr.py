"""Integrator-augmented LQR with observer (Section 5.4)."""
import numpy as np
import pytest

from synth.families.lqr import LQRConfig, LQRWeights, lqr_design
from synth.sim.closedloop import closed_loop_matrices
from synth.spec.load import load_problem


@pytest.fixture(scope="module")
def ct_problem():
    return load_problem("specs/ipmc-position-ct-lqr.yaml")


def test_section_5_4_integral_gain_reproduced(ct_problem):
    # Q = 0.001 I (5 x 5), R = 1 on ipmc-position-ct, ZOH at 4 ms: published Ki = 0.031286
    cfg = LQRConfig(family="lqr", weights=LQRWeights(structure="identity", q=0.001, q_i=0.001, r=1.0))
    d = lqr_design(ct_problem, 0.001, 0.001, cfg, factor=10.0, Ka=0.0)
    assert d.parameters["Ki"] == pytest.approx(0.031286, rel=0.01)
    assert len(d.parameters["Kx"]) == 4


def test_observer_poles_are_controller_poles_divided_by_factor(ct_problem):
    cfg = LQRConfig(family="lqr", weights=LQRWeights(structure="identity", q=0.001, q_i=0.001))
    d = lqr_design(ct_problem, 0.001, 0.001, cfg, factor=10.0, Ka=0.0)
    ctrl = np.array([complex(*p) for p in d.parameters["controller_poles"]])
    obs = np.array([complex(*p) for p in d.parameters["observer_poles"]])
    assert len(obs) == 4
    for p in obs:
        assert np.min(np.abs(ctrl / 10 - p)) < 1e-6 * max(1, abs(p)) + 1e-9


def test_closed_loop_is_separation_of_controller_and_observer(ct_problem):
    cfg = LQRConfig(family="lqr", weights=LQRWeights(structure="identity", q=0.001, q_i=0.001))
    d = lqr_design(ct_problem, 0.001, 0.001, cfg, factor=10.0, Ka=0.0)
    A, *_ = closed_loop_matrices(ct_problem.plant_ss(), d.controller)
    eig = np.linalg.eigvals(A)
    expected = [complex(*p) for p in d.parameters["controller_poles"] + d.parameters["observer_poles"]] + [0.0]
    for p in expected:
        assert np.min(np.abs(eig - p)) < 1e-6


def test_batch_gains_equal_the_single_design(ct_problem):
    from synth.families.lqr import lqr_batch
    cfg = ct_problem.controller
    X = np.array([[0.1, -1.0, 0.3, 0.5], [-2.0, -3.0, 0.9, 0.2]])
    b, bad = lqr_batch(ct_problem, cfg, X)
    for i, x in enumerate(X):
        ki = lqr_design(ct_problem, 10 ** x[0], 10 ** x[1], cfg, factor=10 ** x[2], Ka=0.0).parameters["Ki"]
        d = lqr_design(ct_problem, 10 ** x[0], 10 ** x[1], cfg, factor=10 ** x[2], Ka=(1 - x[3]) / ki)
        scale = np.max(np.abs(d.controller.A))
        assert np.max(np.abs(b.A[i] - d.controller.A)) <= 1e-9 * scale
        assert np.allclose(b.Baw[i], d.anti_windup, rtol=1e-9, atol=1e-12)
        assert bad[i] == 0.0 and d.parameters["saturated_mode_sound"]


def test_saturated_mode_integrator_factor(ct_problem):
    cfg = LQRConfig(family="lqr", weights=LQRWeights(structure="identity", q=0.001, q_i=0.001))
    d0 = lqr_design(ct_problem, 0.001, 0.001, cfg, factor=10.0, Ka=0.0)
    # Ka = 0: the integrator winds up while clamped (eigenvalue 1): not sound
    assert not d0.parameters["saturated_mode_sound"]
    Ki = d0.parameters["Ki"]
    d = lqr_design(ct_problem, 0.001, 0.001, cfg, factor=10.0, Ka=0.5 / Ki)
    ev = [complex(*e) for e in d.parameters["saturated_mode_eigenvalues"]]
    assert min(abs(e - 0.5) for e in ev) < 1e-9 and d.parameters["saturated_mode_sound"]


def test_observer_noise_figures_against_python_control(ct_problem):
    """The certificate's observer bandwidth and noise gains, recomputed with python-control from the design."""
    import control as ct
    cfg = LQRConfig(family="lqr", weights=LQRWeights(structure="identity", q=0.001, q_i=0.001))
    d = lqr_design(ct_problem, 0.001, 0.001, cfg, factor=10.0, Ka=0.0)
    fig = d.parameters["observer_noise"]
    Ts = ct_problem.Ts
    G = ct_problem.plant_ss()
    A, C = G.A, G.C.reshape(1, -1)
    L = np.array(d.parameters["L"]).reshape(-1, 1)
    est = ct.ss(A - L @ C, L, C, 0.0, Ts)                 # y_m -> y_hat, voltage held
    wn, _, _ = ct.damp(est, doprint=False)                # rad/s, from the poles' logarithms
    assert sorted(fig["observer_poles_hz"]) == pytest.approx(sorted(wn / (2 * np.pi)), rel=1e-9)
    assert fig["bandwidth_hz"] == pytest.approx(max(wn) / (2 * np.pi), rel=1e-9)
    assert fig["fastest_time_constant_s"] == pytest.approx(1 / max(wn), rel=1e-9)
    assert fig["estimate_gain_dc"] == pytest.approx(abs(ct.dcgain(est)), rel=1e-9)
    assert fig["estimate_gain_nyquist"] == pytest.approx(abs(est(-1.0)), rel=1e-9)
    ss = d.controller                                      # the feedback path from the realisation, not num/den
    fb = ct.ss(ss.A, ss.B[:, 1:2], ss.C.reshape(1, -1), ss.D[1], Ts)
    assert fig["feedback_gain_nyquist_V_per_unit"] == pytest.approx(abs(fb(-1.0)), rel=1e-7)
    # the observer is 10 times faster than the loop: its poles are the controller's slowest divided by 10
    assert fig["bandwidth_hz"] > 10 * min(abs(np.log(complex(*p))) for p in d.parameters["controller_poles"]) \
        / (2 * np.pi * Ts) * 0.999
