"""The dissertation's PID forms, realised with a separate integrator for back-calculation."""
import math

import numpy as np
import pytest

from synth.families.pid import pid_realization, pid_tf
from synth.sim.closedloop import simulate, DiscreteSS


def test_zoh_form_denominator_is_that_of_6_2():
    num, den = pid_tf(1.6667, 2261, 3002.5, -43.5732, 0.004, 0.01, "zoh")
    # (6-2) prints z^2 - 1.67 z + 0.6703 = (z - 1)(z - e^(-0.4)) rounded
    assert den == pytest.approx([1, -(1 + math.exp(-0.4)), math.exp(-0.4)])
    assert np.round(den, 4).tolist() == [1.0, -1.6703, 0.6703]


def test_tustin_form_is_5_1_as_printed():
    Kp, Ki, Kd, Ts = 0.64894, 11.68817, 0.00003, 0.004
    num, den = pid_tf(1.0, Kp, Ki, Kd, Ts, form="tustin")
    assert den == pytest.approx([1, 0, -1])
    assert num == pytest.approx([Kp + 2 * Kd / Ts, Ki * Ts - 4 * Kd / Ts, -Kp + Ki * Ts + 2 * Kd / Ts])
    # and with Table 5-1's gains it is close to (5-2): kc (z - p_d1)(z - p_d2)/(z^2 - 1), kc = 0.66225
    roots = np.sort(np.roots(num))
    assert roots == pytest.approx(np.sort([-0.9583, 0.9279]), abs=0.01)


@pytest.mark.parametrize("form,Kd", [("zoh", -0.004), ("tustin", 0.00003), ("zoh", 0.0)])
def test_realisation_matches_transfer_function(form, Kd):
    Ts = 0.004
    num, den = pid_tf(1.3, 0.5, 2.0, Kd, Ts, 0.01, form)
    ss, aw = pid_realization(1.3, 0.5, 2.0, Kd, 50.0, Ts, 0.01, form)
    t = np.arange(400) * Ts
    e = np.sin(7 * t) + (t > 0.3)
    zero = DiscreteSS(np.zeros((1, 1)), np.zeros(1), np.zeros(1), 0.0)
    u = simulate(zero, ss, t, e).u           # plant output 0: the controller sees e = r
    from scipy.signal import lfilter
    assert np.allclose(u, lfilter(num, den, e), atol=1e-9)
    assert aw[0] == pytest.approx(Ts * 50.0)


def test_batch_realisation_equals_the_single_one():
    from synth.families.pid import pid_batch
    Ts = 0.004
    b = pid_batch([1.3, 0.4], [2.0, 9.0], [-0.004, 0.01], [0.01, 0.05], [50.0, 3.0], Ts)
    for i, (Kp, Ki, Kd, T, Ka) in enumerate([(1.3, 2.0, -0.004, 0.01, 50.0), (0.4, 9.0, 0.01, 0.05, 3.0)]):
        ss, aw = pid_realization(1.0, Kp, Ki, Kd, Ka, Ts, T, "zoh")
        assert np.allclose(b.A[i], ss.A) and np.allclose(b.C[i], ss.C) and b.Dr[i] == pytest.approx(ss.D)
        assert np.allclose(b.Br[i], ss.B) and np.allclose(b.By[i], -ss.B) and np.allclose(b.Baw[i], aw)
        z = np.exp(2j * np.pi * np.array([0.1, 3.0, 60.0]) * Ts)
        num, den = pid_tf(1.0, Kp, Ki, Kd, Ts, T, "zoh")
        assert np.allclose(b.feedback.at(np.full(3, i), z), np.polyval(num, z) / np.polyval(den, z))


def test_saturated_mode_factor_definition():
    from synth.families.pid import saturated_mode_factor
    assert saturated_mode_factor(1.0, 10.0, 5.0, 0.004) == pytest.approx(1 - 0.004 * 5.0 * 10.0)


# ------------------------------------------------------------------------------------------------------------------
# measurement filter F(s) = 1/(T_f s + 1)^2 on y_m
# ------------------------------------------------------------------------------------------------------------------
FILTERED = "tests/data/filtered-pid.yaml"


@pytest.mark.parametrize("form", ["zoh", "tustin"])
def test_measurement_filter_is_the_form_s_discretisation_of_the_second_order_lag(form):
    import control
    from synth.families.pid import measurement_filter, measurement_filter_tf
    Ts, Tf = 0.01, 0.03
    F = measurement_filter(form, Ts, Tf)
    num, den = measurement_filter_tf(form, Ts, Tf)
    ref = control.sample_system(control.tf([1.0], [Tf * Tf, 2 * Tf, 1.0]), Ts, method="zoh" if form == "zoh"
                                else "bilinear")
    z = np.exp(2j * np.pi * np.array([0.0, 0.5, 5.0, 20.0, 49.9]) * Ts)
    mine = np.asarray(F.C) @ np.linalg.solve(z[:, None, None] * np.eye(2) - F.A, np.broadcast_to(F.B, (5, 2))[..., None])
    assert np.allclose(mine[:, 0] + F.D, np.polyval(num, z) / np.polyval(den, z), rtol=1e-12)
    assert np.allclose(np.polyval(num, z) / np.polyval(den, z), ref(z), rtol=1e-10)
    # each state is a stage's output: at rest all of them sit at y
    x = np.linalg.solve(np.eye(2) - F.A, F.B * 0.7)
    assert np.allclose(x, 0.7)


@pytest.mark.parametrize("form,Kd,b,c", [("zoh", -0.004, 1.0, 1.0), ("zoh", 0.01, 0.8, 0.0), ("tustin", 0.0, 1.0, 1.0)])
def test_filtered_pid_is_the_pid_on_the_filtered_measurement(form, Kd, b, c):
    """The realisation against a sample loop written out by hand: y_f from the filter's own recursion, the PID on
    (r, y_f) with back-calculation, a saturating plant run; num/den is C(z) F(z); the batch is the same controller."""
    from scipy.signal import lfilter
    from synth.families.pid import (_design, measurement_filter_tf, pid_batch, with_measurement_filter,
                                    measurement_filter)
    Ts, T, Tf, Kp, Ki, Ka = 0.01, 0.02, 0.03, 2.0, 12.0, 4.0
    ss0, aw0 = pid_realization(1.0, Kp, Ki, Kd, Ka, Ts, T, form, b, c)
    ss, aw = with_measurement_filter(ss0, aw0, measurement_filter(form, Ts, Tf))
    a, h = math.exp(-Ts / 0.2), 2.0 * (1 - math.exp(-Ts / 0.2))  # plant 2/(0.2 s + 1), zoh
    plant = DiscreteSS(np.array([[a]]), np.array([h]), np.array([1.0]), 0.0)
    t = np.arange(300) * Ts
    r = np.where(t >= 0.1, 1.5, 0.0)
    noise = np.random.default_rng(1).normal(0, 0.01, t.size)
    tr = simulate(plant, ss, t, r, u_limits=(-2.0, 2.0), noise=noise, anti_windup=aw)
    assert np.any(tr.u == 2.0)  # the anti-windup acts
    # by hand: the PID of (6-1)/(5-1) on y_f, one sample at a time
    fnum, fden = measurement_filter_tf(form, Ts, Tf)
    ym = tr.y + noise
    yf = lfilter(np.concatenate([np.zeros(len(fden) - len(fnum)), fnum]), fden, ym)  # descending powers of z
    ad, g = (math.exp(-Ts / T), 1 / T) if form == "zoh" else (-1.0, 2 / Ts)
    xi = xd = 0.0
    u_hand = np.zeros(t.size)
    for k in range(t.size):
        u_cmd = Kp * (b * r[k] - yf[k]) + Ki * xi + Kd * g * (c * r[k] - yf[k]) + Kd * g * (ad - 1) * xd
        u_hand[k] = min(max(u_cmd, -2.0), 2.0)
        xi += Ts * (r[k] - yf[k]) + Ts * Ka * (u_hand[k] - u_cmd)
        xd = ad * xd + (c * r[k] - yf[k])
    assert np.allclose(tr.u, u_hand, atol=1e-9)
    # the certificate's C(z): the filtered feedback path; the engine's batch: the same controller and response
    class _P:
        Ts = 0.01
    d = _design(_P, 1.0, Kp, Ki, Kd, Ka, form, T, {}, "t", b, c, Tf)
    z = np.exp(2j * np.pi * np.array([0.05, 2.0, 30.0]) * Ts)
    k = d.controller
    X = np.linalg.solve(z[:, None, None] * np.eye(k.n) - k.A, np.broadcast_to(k.B[:, 1], (3, k.n))[..., None])
    fb = -(X[..., 0] @ k.C + k.D[1])  # u = -C_fb(z) y_m
    assert np.allclose(np.polyval(d.num, z) / np.polyval(d.den, z), fb, rtol=1e-10)
    bt = pid_batch([Kp], [Ki], [Kd], [T], [Ka], Ts, form, [b], [c], [Tf])
    assert np.allclose(bt.feedback.at(np.zeros(3, int), z), fb, rtol=1e-10)
    if Kd != 0.0:  # the batch keeps the derivative state (the single design drops it when Kd = 0)
        assert np.allclose(bt.A[0], d.controller.A) and np.allclose(bt.C[0], d.controller.C)
        assert np.allclose(bt.Br[0], d.controller.B[:, 0]) and np.allclose(bt.By[0], d.controller.B[:, 1])
        assert np.allclose(bt.Baw[0], d.anti_windup) and np.allclose([bt.Dr[0], bt.Dy[0]], d.controller.D)
    # clamped, the controller's dynamics are the integrator's factor, the derivative pole and the filter's
    ev = np.sort_complex(np.linalg.eigvals(d.controller.A - np.outer(d.anti_windup, d.controller.C)))
    pf = math.exp(-Ts / Tf) if form == "zoh" else (2 * Tf - Ts) / (2 * Tf + Ts)
    want = np.sort_complex(np.array([1 - Ts * Ka * Ki] + ([ad] if Kd else []) + [pf, pf], complex))
    assert np.allclose(ev, want, atol=1e-7)
    assert d.parameters["T_f"] == Tf and "T_f" in d.parameters["measurement_filter"]


def test_searched_filter_box_and_unfiltered_box_unchanged():
    from synth.families.pid import measurement_filter_box, pid_space
    from synth.spec.load import load_problem
    pr = load_problem(FILTERED)
    plain = pr.controller.model_copy(update={"measurement_filter": False})
    searched = pr.controller.model_copy(update={"measurement_filter": True})
    n0, lo0, hi0, *_ = pid_space(pr, plain)
    n1, lo1, hi1, *_ = pid_space(pr, searched)
    n2, lo2, hi2, *_ = pid_space(pr, pr.controller)
    assert n1[:7] == n0 and n1[7] == "log10 T_f/s" and len(n0) == 7
    assert np.array_equal(lo1[:7], lo0) and np.array_equal(hi1[:7], hi0)
    # [Ts, max(tau, 10 Ts)]: the lag's 0.2 s time constant
    assert measurement_filter_box(pr) == pytest.approx((0.01, 0.2), rel=1e-9)
    assert (10 ** lo1[7], 10 ** hi1[7]) == pytest.approx((0.01, 0.2), rel=1e-9)
    assert 10 ** lo2[7] == 10 ** hi2[7] == pytest.approx(0.02)


def test_filtered_pid_compiles_verifies_and_attenuates_noise(tmp_path):
    """The filtered spec compiles and its certificate verifies; on the noisy scenario the filter lowers the noise
    in the voltage against the same gains without it (measured: rms of u_noisy - u_clean)."""
    from dataclasses import replace
    import synth
    from synth.certificate import design_from_certificate
    from synth.families.pid import _design
    from synth.spec.load import load_problem
    from synth.verify.verifier import simulate_scenario
    res = synth.compile(synth.load_spec(FILTERED), out_dir=tmp_path / "build", controllers_dir=tmp_path)
    assert res.verdict == "pass", res.messages
    c = res.certificate_dict["controller"]
    assert c["T_f"] == 0.02 and len(c["state_space"]["A"]) in (3, 4)
    assert synth.verify_certificate(tmp_path / "filtered-pid.json", FILTERED).ok
    pr = load_problem(FILTERED)
    d = design_from_certificate(res.certificate_dict, pr)
    p = d.parameters
    bare = _design(pr, p["Kc"], p["Kp"], p["Ki"], p["Kd"], p["Ka"], p["form"], p["T"], {}, "t", p["b"], p["c"])
    noisy = pr.scenarios[0]
    clean = replace(noisy, noise=np.zeros_like(noisy.noise))
    rms = {}
    for name, des in (("filtered", d), ("unfiltered", bare)):
        du = simulate_scenario(pr, des, noisy).u - simulate_scenario(pr, des, clean).u
        rms[name] = float(np.sqrt(np.mean(du ** 2)))
    print(f"noise in u, rms: filtered {rms['filtered']:.4g} V, unfiltered {rms['unfiltered']:.4g} V")
    assert rms["filtered"] < 0.5 * rms["unfiltered"], rms


def test_explain_shows_the_measurement_filter():
    from synth.explain import explain
    x = explain(FILTERED)
    v, = [v for v in x["variables"] if "T_f" in v["name"]]
    assert v["fixed"] and v["value"] == pytest.approx(0.02)
    chk, = [c for c in x["checks"] if c["check"] == "measurement filter"]
    assert "1/(T_f s + 1)^2" in chk["definition"] and chk["source"].endswith("filtered-pid.yaml:7")


@pytest.mark.parametrize("Tf", [None, 0.03])
def test_tustin_pi_batch_keeps_no_mode_on_the_unit_circle(Tf):
    """A (5-1) PID without a D term: the batch's unused derivative state sits at z = 0, not at (5-1)'s pole z = -1
    (a closed-loop pole on the unit circle that made every such candidate unstable to the engine)."""
    from synth.families.pid import pid_batch
    b = pid_batch([1.0, 1.0], [5.0, 5.0], [0.0, 1e-4], [0.01, 0.01], [1.0, 1.0], 0.01, "tustin",
                  Tf=None if Tf is None else [Tf, Tf])
    ev0, ev1 = (np.linalg.eigvals(b.A[i]) for i in (0, 1))
    assert np.min(np.abs(ev0 + 1.0)) > 0.5 and np.min(np.abs(ev1 + 1.0)) < 1e-12


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_a_bilinear_filter_s_zero_at_nyquist_is_no_phase_crossover(sign):
    """With a (5-1) PI and its bilinear measurement filter the loop has a double zero at z = -1: L(-1) is rounding
    (of either sign), Nyquist maps onto the origin, and no phase crossover (a 700 dB 'margin') is reported there."""
    from synth.analysis.margins import loop_margins
    from synth.families.pid import measurement_filter_tf
    Ts = 0.01
    fnum, fden = measurement_filter_tf("tustin", Ts, 0.03)
    num = np.polymul(np.polymul([1.2, 1.2 * (0.05 - 1)], fnum), [0.0975])   # PI (z - 0.95) 1.2 / (z - 1), plant
    num[-1] += sign * 1e-17 - np.polyval(num, -1.0)                         # L(-1) of either sign, at rounding
    assert np.sign(np.polyval(num, -1.0)) == sign
    den = np.polymul(np.polymul([1.0, -1.0], fden), [1.0, -0.9512])
    m = loop_margins(num, den, Ts)
    assert all(p.hz < 0.5 / Ts * (1 - 1e-9) for p in m.phase_crossovers), m.phase_crossovers
