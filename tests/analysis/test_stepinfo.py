"""STEPSPECS definitions on responses whose metrics are known in closed form."""
import math

import numpy as np
import pytest

from synth.analysis.stepinfo import step_metrics


def test_rise_time_of_a_straight_line_is_exact():
    t = np.linspace(0, 2, 201)
    y = np.clip(t, 0, 1)
    m = step_metrics(t, y, yss=1.0, band_pct=5)
    assert m.rise_time_s == pytest.approx(0.8, abs=1e-12)
    assert m.overshoot_pct == 0.0


def test_first_order_settling_time():
    tau = 0.5
    t = np.arange(0, 10, 1e-4)
    y = 1 - np.exp(-t / tau)
    m = step_metrics(t, y, yss=1.0, band_pct=5)
    assert m.settling_time_s == pytest.approx(tau * math.log(20), abs=1e-4)
    assert m.rise_time_s == pytest.approx(tau * math.log(9), abs=1e-4)


def test_second_order_overshoot_matches_formula():
    z, wn = 0.3, 2.0
    t = np.arange(0, 20, 1e-4)
    wd = wn * math.sqrt(1 - z * z)
    y = 1 - np.exp(-z * wn * t) * (np.cos(wd * t) + z / math.sqrt(1 - z * z) * np.sin(wd * t))
    m = step_metrics(t, y, yss=1.0, band_pct=5)
    assert m.overshoot_pct == pytest.approx(100 * math.exp(-z * math.pi / math.sqrt(1 - z * z)), abs=1e-4)
    assert m.peak_time_s == pytest.approx(math.pi / wd, abs=1e-3)


def test_negative_step_is_mirrored():
    t = np.linspace(0, 2, 201)
    m1 = step_metrics(t, np.clip(t, 0, 1), yss=1.0)
    m2 = step_metrics(t, -np.clip(t, 0, 1), yss=-1.0)
    assert m1.rise_time_s == pytest.approx(m2.rise_time_s)
    assert m1.settling_time_s == pytest.approx(m2.settling_time_s)


def test_not_settled_and_not_risen_are_infinite():
    t = np.linspace(0, 1, 11)
    m = step_metrics(t, 0.5 * t, yss=1.0)
    assert math.isinf(m.settling_time_s) and math.isinf(m.rise_time_s)


def test_pre_step_sample_allows_interpolating_a_feedthrough_jump():
    # sample at t = -0.1 at the old level; the first sample at the step is already past 10 %
    t = np.array([-0.1, 0.0, 0.1, 0.2, 0.3, 0.4])
    y = np.array([0.0, 0.2, 0.5, 0.95, 1.0, 1.0])
    m = step_metrics(t, y, yss=1.0, band_pct=5)
    assert m.rise_time_s == pytest.approx((0.1 + 0.4 / 0.45 * 0.1) - (-0.1 + 0.5 * 0.1))


def test_a_diverged_run_has_an_infinite_steady_state_error_and_no_warning():
    """A run that blows up (a member the design cannot hold) reports its error as inf, without numpy's overflow
    warning reaching the user's terminal."""
    import warnings
    t = np.arange(6) * 0.1
    y = np.array([0.0, 1.0, 1e100, 1e300, 1.7e308, 1.79e308])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        m = step_metrics(t, y, yss=1.0, target=1e-3)
    assert m.steady_state_error_pct == -math.inf
