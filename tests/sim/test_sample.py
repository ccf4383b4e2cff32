"""One loop semantics: the numba kernel, the sample-by-sample runner and the gripper's loop give one trajectory."""
import json
from pathlib import Path

import numpy as np

from synth.families.pid import pid_realization
from synth.plant.library import load_plant
from synth.sim.closedloop import simulate, tf_to_ss
from synth.sim.hybrid import simulate_finger
from synth.sim.runner import simulate_runner
from synth.sim.sample import LinearRunner


def _case():
    p = load_plant("ipmc1-position")
    G = tf_to_ss(p.num, p.den)
    # a 2-DOF PID with back-calculation: the committed finger-1 design's gains
    c = json.loads(Path("controllers/ipmc1-position-pid.json").read_text())["controller"]
    ctrl, aw = pid_realization(1.0, c["Kp"], c["Ki"], c["Kd"], c["Ka"], p.Ts, c["T"], "zoh", c["b"], c["c"])
    t = np.arange(3000) * p.Ts
    r = np.where(t >= 0.5, 0.85, 0.0)  # near the largest reachable position: long saturation
    noise = np.random.default_rng(3).normal(0, 1e-3, t.size)
    return p, G, ctrl, aw, t, r, noise


def test_kernel_and_runner_follow_the_same_sample():
    p, G, ctrl, aw, t, r, noise = _case()
    a = simulate(G, ctrl, t, r, u_limits=(-3, 3), anti_windup=aw, noise=noise)
    b = simulate_runner(G, LinearRunner(ctrl, aw, (-3, 3)), t, r, u_limits=(-3, 3), noise=noise)
    assert np.sum(np.abs(a.u) >= 3 - 1e-12) * p.Ts > 0.2  # saturated for a while: the anti-windup path is compared
    assert np.max(np.abs(a.y[-500:] - 0.85)) < 0.01  # and settles: a stable loop, where rounding cannot grow
    # the same arithmetic; only the order of a few sums differs (dot products): equal to rounding
    for x, z in ((a.u, b.u), (a.y, b.y), (a.u_cmd, b.u_cmd)):
        assert np.max(np.abs(x - z)) <= 1e-12


def test_kernel_and_the_gripper_loop_follow_the_same_sample():
    p, G, ctrl, aw, t, r, _ = _case()
    a = simulate(G, ctrl, t, r, u_limits=(-3, 3), anti_windup=aw)
    f = load_plant("ipmc1-force")
    Gf = tf_to_ss(f.num, f.den)
    # the object out of reach: the finger never touches it and runs position control throughout
    tr = simulate_finger(t, G, Gf, ctrl, aw, ctrl, aw, 10.0, r, np.zeros(t.size), t.size, (-3, 3))
    assert tr.contact_k is None
    assert np.max(np.abs(tr.position - a.y)) <= 1e-12 and np.max(np.abs(tr.u - a.u)) <= 1e-12


def _delayed_case():
    """The lag with 10 samples of input dead time (tests/data/plants/lag-dead-time.yaml) and a 2-DOF PID."""
    p = load_plant("tests/data/plants/lag-dead-time.yaml")
    G = tf_to_ss(p.num, p.den)
    ctrl, aw = pid_realization(1.0, 1.2, 1.0, 0.02, 2.0, p.Ts, 0.05, "zoh", 1.0, 0.0)
    t = np.arange(1200) * p.Ts
    r = np.where(t >= 0.5, 1.8, 0.0)  # held by 1.8 V (DC gain 1), reached with +/-2 V saturated for a while
    noise = np.random.default_rng(5).normal(0, 1e-3, t.size)
    return p, G, ctrl, aw, t, r, noise


def test_a_delayed_plant_is_one_trajectory_in_every_simulator():
    """x' = A x + B u_{k-N}: the delay line (kernel, runner, gripper loop) and the shift-register states agree."""
    p, G, ctrl, aw, t, r, noise = _delayed_case()
    assert p.input_delay_samples == 10 and G.delay_form[1] == 10 and G.delay_form[0].n == 1
    lim = (-2.0, 2.0)
    a = simulate(G, ctrl, t, r, u_limits=lim, anti_windup=aw, noise=noise)
    states = tf_to_ss(p.num, p.den, input_delay=0)  # the same model with the dead time as 10 shift-register states
    assert states.delay_form is None and states.n == 11
    s = simulate(states, ctrl, t, r, u_limits=lim, anti_windup=aw, noise=noise)
    assert np.sum(np.abs(a.u) >= 2 - 1e-12) * p.Ts > 0.2 and np.max(np.abs(a.y[-200:] - 1.8)) < 0.01
    # a strictly proper undelayed model: the register only adds exact zeros to the kernel's sums, bit for bit
    for x, z in ((a.y, s.y), (a.u, s.u), (a.u_cmd, s.u_cmd)):
        assert np.array_equal(x, z)
    # u_0 (the noise moves it from the first sample on) reaches the plant's state at sample N + 1, the output then
    assert a.u[0] != 0 and np.all(a.y[:11] == 0) and a.y[11] != 0
    b = simulate_runner(G, LinearRunner(ctrl, aw, lim), t, r, u_limits=lim, noise=noise)
    for x, z in ((a.u, b.u), (a.y, b.y), (a.u_cmd, b.u_cmd)):
        assert np.max(np.abs(x - z)) <= 1e-12
    quiet = simulate(G, ctrl, t, r, u_limits=lim, anti_windup=aw)  # the gripper's loop has no measurement noise
    tr = simulate_finger(t, G, G, ctrl, aw, ctrl, aw, 100.0, r, np.zeros(t.size), t.size, lim)
    assert tr.contact_k is None
    assert np.max(np.abs(tr.position - quiet.y)) <= 1e-12 and np.max(np.abs(tr.u - quiet.u)) <= 1e-12


def test_the_gripper_force_model_starts_at_rest_at_contact_with_its_delay_line_empty():
    """With dead time in the force model the force rises N samples after contact, as with the delay as states."""
    p, G, ctrl, aw, t, r, _ = _delayed_case()
    states = tf_to_ss(p.num, p.den, input_delay=0)
    runs = [simulate_finger(t, Gp, Gf, ctrl, aw, ctrl, aw, 0.5, r, np.full(t.size, 0.3), t.size - 200, (-5.0, 5.0))
            for Gp, Gf in ((G, G), (states, states))]
    a, b = runs
    assert a.contact_k is not None and a.contact_k == b.contact_k
    for x, z in ((a.force, b.force), (a.u, b.u), (a.position, b.position)):
        assert np.max(np.abs(x - z)) <= 1e-12
    assert np.all(a.force[a.contact_k: a.contact_k + 11] == 0) and np.any(a.force > 0)


def test_a_load_step_is_one_trajectory_in_every_simulator():
    """v = u_{k-N} + l: the kernel and the sample-by-sample runner apply the load alike, after the delay line."""
    for p, G, ctrl, aw, t, r, noise in (_case(), _delayed_case()):
        lim = (-3.0, 3.0) if p.input_delay_samples == 0 else (-2.0, 2.0)
        k_load = t.size // 2
        load = np.where(np.arange(t.size) >= k_load, -0.4, 0.0)
        a = simulate(G, ctrl, t, r, u_limits=lim, anti_windup=aw, noise=noise, load=load)
        b = simulate_runner(G, LinearRunner(ctrl, aw, lim), t, r, u_limits=lim, noise=noise, load=load)
        for x, z in ((a.u, b.u), (a.y, b.y), (a.u_cmd, b.u_cmd)):
            assert np.max(np.abs(x - z)) <= 1e-12
        quiet = simulate(G, ctrl, t, r, u_limits=lim, anti_windup=aw, noise=noise)
        assert np.array_equal(quiet.y[:k_load + 1], a.y[:k_load + 1])  # nothing moves before the load's effect
        # the load reaches the output one sample after its step (a strictly proper G0), whatever the dead time
        assert a.y[k_load + 1] != quiet.y[k_load + 1]
