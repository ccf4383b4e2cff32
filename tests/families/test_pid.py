"""The dissertation's PID forms, realised with a separate integrator for back-calculation."""
import math

import numpy as np
import pytest

from synth.families.pid import pid_realization, pid_tf
from synth.sim.closedloop import simulate, StateSpace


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
    zero = StateSpace(np.zeros((1, 1)), np.zeros(1), np.zeros(1), 0.0)
    u = simulate(zero, ss, t, e).u           # plant output 0: the controller sees e = r
    from scipy.signal import lfilter
    assert np.allclose(u, lfilter(num, den, e), atol=1e-9)
    assert aw[0] == pytest.approx(Ts * 50.0)
