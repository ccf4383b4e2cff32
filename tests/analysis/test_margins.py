"""Margins over every crossover; checked against python-control where it applies and against the dissertation."""
import control as ct
import numpy as np
import pytest

from synth.analysis.loop import analyze_loop
from synth.analysis.margins import loop_margins
from synth.plant.library import load_plant


def _pm(name, num=(1.0,), den=(1.0,)):
    p = load_plant(name)
    return analyze_loop(p.num, p.den, num, den, p.Ts, p.band_hz)


def test_open_loop_phase_margins_quoted_for_the_three_fingers():
    # line 684: 40.1 deg, 180 deg and infinite
    a1 = _pm("ipmc1-position")
    assert round(a1.margins.phase_margin_deg, 1) == 40.1
    assert len(a1.margins.crossovers) == 2  # the 49 Hz crossover is found too
    assert all(not c.in_band for c in a1.margins.crossovers)
    a2 = _pm("ipmc2-position")
    assert a2.margins.phase_margin_deg == pytest.approx(180, abs=0.5)
    a3 = _pm("ipmc3-position")
    assert a3.margins.phase_margin_deg is None and a3.margins.crossovers == []


def test_eap_pid_of_table_5_1_near_60_deg_at_0_17_hz():
    Kp, Ki, Kd, Ts = 0.64894, 11.68817, 0.00003, 0.004
    num = [Kp + 2 * Kd / Ts, Ki * Ts - 4 * Kd / Ts, -Kp + Ki * Ts + 2 * Kd / Ts]  # (5-1) as printed
    a = _pm("eap-position", num, [1, 0, -1])
    c = min((c for c in a.margins.crossovers if c.in_band), key=lambda c: c.hz)
    assert 0.17 <= c.hz <= 0.18
    assert 55 <= c.phase_margin_deg <= 62
    assert a.stable


@pytest.mark.parametrize("name,num,den", [
    ("eap-position", [0.66394, 0.01675268, -0.58718732], [1, 0, -1]),
    ("ipmc3-position", [0.5, -0.49], [1, -1]),
    ("ipmc2-force", [-331, 2056, -1715], [1, -1.67, 0.6703]),
])
def test_agrees_with_python_control_on_single_crossover_loops(name, num, den):
    p = load_plant(name)
    L = ct.tf(num, den, p.Ts) * ct.tf(p.num, p.den, p.Ts)
    gm, pm, wg, wp = ct.margin(L)
    m = loop_margins(np.polymul(num, p.num), np.polymul(den, p.den), p.Ts)
    in_band = [c for c in m.crossovers if c.hz < 0.4 / p.Ts]
    assert m.phase_margin_deg == pytest.approx(pm, abs=1e-3)
    assert m.gain_crossover_hz == pytest.approx(wp / (2 * np.pi), rel=1e-4)
    if np.isfinite(gm):
        assert m.gain_margin_db == pytest.approx(20 * np.log10(gm), abs=1e-3)
    assert in_band


def test_margin_of_known_loop_by_hand():
    # L(z) = k/(z - 1) at Ts = 1: |L| = 1 where 2 sin(w/2) = k; angle L = -(pi + w)/2 there
    k = 1.0
    m = loop_margins([k], [1, -1], 1.0)
    w = 2 * np.arcsin(k / 2)
    assert m.gain_crossover_hz == pytest.approx(w / (2 * np.pi), rel=1e-9)
    assert m.phase_margin_deg == pytest.approx(np.degrees(np.pi - (np.pi + w) / 2), abs=1e-6)
    # phase crossover at Nyquist: L(-1) = -k/2 -> GM = 20 log10(2/k)
    assert m.gain_margin_db == pytest.approx(20 * np.log10(2 / k), abs=1e-9)


def test_sensitivity_disk_from_peak_sensitivity():
    m = loop_margins([0.5], [1, -1], 1.0)
    ms = m.peak_sensitivity
    assert m.sensitivity_disk_gain_range[1] == pytest.approx(ms / (ms - 1))
    assert m.sensitivity_disk_phase_margin_deg == pytest.approx(np.degrees(2 * np.arcsin(1 / (2 * ms))))
    assert m.sensitivity_disk_phase_margin_deg <= m.min_abs_phase_margin_deg + 1e-9
