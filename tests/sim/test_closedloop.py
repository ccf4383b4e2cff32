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


def test_dead_time_runs_as_a_delay_line_and_equals_python_control():
    """G0(z) z^-N simulated as G0 behind a ring buffer of N voltages is the delayed model, linear or saturated."""
    from synth.plant.library import delayed
    p = load_plant("ipmc1-position")
    N = 7
    Gd = delayed(p.tf, N)
    G = tf_to_ss(Gd.num, Gd.den)
    assert G.delay_form[1] == N and G.delay_form[0].n == 4 and G.n == 4 + N  # the whole realisation stays as it was
    C = tf_to_ss([0.3, 0.0135 - 0.3], [1, -1])
    t = np.arange(4000) * p.Ts
    r = np.where(t >= 0.5, 0.5, 0.0)
    tr = simulate(G, C, t, r)
    T = ct.feedback(ct.tf([0.3, 0.0135 - 0.3], [1, -1], p.Ts) * ct.tf(Gd.num, Gd.den, p.Ts), 1)
    ref = ct.forced_response(T, t, r).outputs
    assert np.max(np.abs(tr.y - ref)) <= 1e-9 * max(1.0, np.max(np.abs(ref)))
    sat = simulate(G, C, t, r, u_limits=(-0.5, 0.5))
    regs = simulate(tf_to_ss(Gd.num, Gd.den, input_delay=0), C, t, r, u_limits=(-0.5, 0.5))
    assert np.any(np.abs(sat.u) >= 0.5) and np.array_equal(sat.y, regs.y) and np.array_equal(sat.u, regs.u)


def test_dead_time_with_feedthrough_acts_on_the_delayed_input():
    """D u_{k-N}: no algebraic loop with dead time; the same run as the shift-register realisation, to rounding."""
    from synth.plant.library import delayed
    p = load_plant("eap-position")   # direct feedthrough
    Gd = delayed(p.tf, 3)
    G = tf_to_ss(Gd.num, Gd.den)
    G0, N = G.delay_form
    assert N == 3 and G0.D != 0 and G.D == 0
    C = tf_to_ss([2.0, -1.9], [1, -1])
    t = np.arange(3000) * p.Ts
    r = np.where(t >= 0.1, 1.0, 0.0)
    a = simulate(G, C, t, r, u_limits=(-3, 3))
    b = simulate(tf_to_ss(Gd.num, Gd.den, input_delay=0), C, t, r, u_limits=(-3, 3))
    assert np.max(np.abs(a.y - b.y)) <= 1e-12 * max(1.0, np.max(np.abs(b.y)))
    assert np.max(np.abs(a.u - b.u)) <= 1e-12 * max(1.0, np.max(np.abs(b.u)))


def test_batch_with_different_delays_and_orders_equals_single_runs():
    from synth.plant.library import delayed
    p1, p3 = load_plant("ipmc1-position"), load_plant("ipmc3-position")
    plants = [tf_to_ss(p1.num, p1.den), tf_to_ss(*_nd(delayed(p3.tf, 12))), tf_to_ss(*_nd(delayed(p1.tf, 1)))]
    C = tf_to_ss([0.6, 0.0135 - 0.6], [1, -1])
    t = np.arange(2000) * 0.004
    r = np.ones_like(t) * 0.3
    y, u, _ = simulate_batch(plants, C, r, u_limits=(-3, 3))
    for i, G in enumerate(plants):
        single = simulate(G, C, t, r, u_limits=(-3, 3))
        np.testing.assert_allclose(single.y, y[i], rtol=1e-12, atol=1e-15)


def _nd(tf):
    return tf.num, tf.den


@pytest.mark.parametrize("num,den,N", [
    ([1.0], [1.0, -0.5, 0, 0, 0], 3),        # z^-3 / (z - 0.5)
    ([1.0, 0.2], [1.0, -0.5, 0, 0], 2),      # (z + 0.2) z^-2 / (z - 0.5): the undelayed part has feedthrough
    ([1.0, 0.2, 0.1], [1.0, -0.5, 0, 0], 1),  # relative degree 1: one zero of den is dead time, the other a pole
    ([1.0, 0.2], [1.0, -0.5], 0),            # no trailing zeros
    ([0.0, 0.0], [1.0, 0.0], 0),             # an all-zero numerator
])
def test_the_dead_time_factor_of_a_transfer_function(num, den, N):
    from synth.sim.closedloop import delay_factor
    assert delay_factor(num, den) == N
    G = tf_to_ss(num, den)
    assert (G.delay_form is None) == (N == 0)
    if N:
        assert G.delay_form[1] == N and G.delay_form[0].n == len(den) - 1 - N
    with pytest.raises(ValueError):
        tf_to_ss(num, den, input_delay=N + 1)


def test_the_plant_exposes_its_undelayed_model():
    p = load_plant("tests/data/plants/lag-dead-time.yaml")
    U = p.undelayed_tf
    assert p.input_delay_samples == 10 and len(U.den) == 2 and np.array_equal(U.den, p.den[:2])
    G0, N = tf_to_ss(p.num, p.den).delay_form
    W = tf_to_ss(U.num, U.den)
    assert N == p.input_delay_samples and np.array_equal(G0.A, W.A) and np.array_equal(G0.C, W.C)
