"""Closed-loop simulator: exact against python-control when linear, and hand-checkable with saturation."""
import control as ct
import numpy as np
import pytest

from synth.plant.library import load_plant
from synth.sim.closedloop import DiscreteSS, simulate, simulate_batch, tf_to_ss


@pytest.mark.parametrize("name,num,den", [
    ("eap-position", [0.66394, 0.01675268, -0.58718732], [1, 0, -1]),   # plant with direct feedthrough
    ("ipmc1-position", [0.6, 0.0135 - 0.6], [1, -1]),
    ("ipmc2-force", [-331, 2056, -1715], [1, -1.67, 0.6703]),
])
def test_equals_python_control_when_no_saturation(name, num, den):
    p = load_plant(name)
    t = np.arange(5000) * p.Ts
    r = np.where(t >= 0.5, 1e-3 if "force" in name else 0.5, 0.0)
    tr = simulate(tf_to_ss(p.num, p.den), tf_to_ss(num, den), t, r)
    T = ct.feedback(ct.tf(num, den, p.Ts) * ct.tf(p.num, p.den, p.Ts), 1)
    ref = ct.forced_response(T, t, r).outputs
    assert np.max(np.abs(tr.y - ref)) <= 1e-9 * max(1.0, np.max(np.abs(ref)))


def test_saturation_with_and_without_back_calculation_by_hand():
    # plant with zero output: e = r stays constant, so the integrator ramps; u_cmd = Ki*xi.
    Ts, Ki, umax, r = 0.01, 2.0, 1.0, 1.0
    plant = DiscreteSS(np.zeros((1, 1)), np.zeros(1), np.zeros(1), 0.0)
    ctrl = DiscreteSS(np.array([[1.0]]), np.array([Ts]), np.array([Ki]), 0.0)
    t = np.arange(300) * Ts
    plain = simulate(plant, ctrl, t, np.full(300, r), u_limits=(-umax, umax))
    k = np.arange(300)
    assert np.allclose(plain.u_cmd, Ki * Ts * k * r)              # winds up without bound
    assert np.allclose(plain.u, np.minimum(Ki * Ts * k * r, umax))
    Ka = 5.0
    aw = simulate(plant, ctrl, t, np.full(300, r), u_limits=(-umax, umax), anti_windup=np.array([Ts * Ka]))
    # back-calculation equilibrium: e + Ka (umax - u_cmd) = 0  ->  u_cmd = umax + r / Ka
    assert aw.u_cmd[-1] == pytest.approx(umax + r / Ka, rel=1e-6)
    assert np.all(aw.u <= umax) and np.all(aw.u >= -umax)


def test_feedthrough_algebraic_loop_solved_exactly_under_saturation():
    # y = D u (static plant), C = Kp: u_cmd = Kp (r - D sat(u_cmd))
    Kp, D, umax, r = 10.0, 0.5, 1.0, 1.0
    plant = DiscreteSS(np.zeros((1, 1)), np.zeros(1), np.zeros(1), D)
    ctrl = DiscreteSS(np.zeros((1, 1)), np.zeros(1), np.zeros(1), Kp)
    tr = simulate(plant, ctrl, np.arange(3) * 0.1, np.full(3, r), u_limits=(-umax, umax))
    # unsaturated solution would be Kp r/(1 + Kp D) = 1.667 > umax, so u = umax and u_cmd = Kp (r - D umax)
    assert tr.u[0] == umax
    assert tr.u_cmd[0] == pytest.approx(Kp * (r - D * umax))
    assert tr.y[0] == pytest.approx(D * umax)


def test_batch_equals_single_runs_and_pads_orders():
    p1, p3 = load_plant("ipmc1-position"), load_plant("ipmc3-position")
    C = tf_to_ss([0.6, 0.0135 - 0.6], [1, -1])
    t = np.arange(2000) * 0.004
    r = np.ones_like(t) * 0.3
    y, u, _ = simulate_batch([tf_to_ss(p1.num, p1.den), tf_to_ss(p3.num, p3.den)], C, r, u_limits=(-3, 3))
    for i, p in enumerate((p1, p3)):
        single = simulate(tf_to_ss(p.num, p.den), C, t, r, u_limits=(-3, 3))
        np.testing.assert_allclose(single.y, y[i], rtol=1e-12, atol=1e-15)  # two code paths: not bit for bit


def test_measurement_noise_is_seeded_and_enters_the_error_only():
    p = load_plant("ipmc1-position")
    G, C = tf_to_ss(p.num, p.den), tf_to_ss([0.6, 0.0135 - 0.6], [1, -1])
    t = np.arange(1000) * p.Ts
    n = np.random.default_rng(3).normal(0, 0.01, 1000)
    a = simulate(G, C, t, np.full(1000, 0.1), noise=n)
    b = simulate(G, C, t, np.full(1000, 0.1) - n)  # noise on y is the same as -noise on r for the loop
    assert np.allclose(a.y, b.y)
    assert np.allclose(a.u, b.u)


def test_output_disturbance_is_rejected_by_integral_action():
    p = load_plant("ipmc1-position")
    G, C = tf_to_ss(p.num, p.den), tf_to_ss([0.6, 0.0135 - 0.6], [1, -1])
    t = np.arange(20000) * p.Ts
    d = np.where(t >= 1, 0.05, 0.0)
    tr = simulate(G, C, t, np.zeros_like(t), disturbance=d)
    assert tr.y[250] == pytest.approx(0.05)     # the disturbance shows at once (the plant has not reacted)
    assert abs(tr.y[-1]) < 1e-6              # and is removed in steady state
