"""The interval of plant-gain factors over which a loop stays stable, from its phase crossovers."""
import math

import numpy as np
import pytest

from synth.analysis import gain_interval as gi_mod
from synth.analysis.gain_interval import gain_interval, loop_spectral_radius

TS = 0.01


def test_an_unstable_plant_is_stable_between_its_two_phase_crossovers():
    """L = 0.5/(z - 1.2): den + k num = z - 1.2 + 0.5 k has its root inside for 0.4 < k < 4.4; the ends are where
    L is real and negative, at f = 0 (L = -2.5) and at Nyquist (L = -1/4.4)."""
    gi = gain_interval([0.5], [1.0, -1.2], TS)
    assert gi.low == pytest.approx(0.4, rel=1e-12) and gi.high == pytest.approx(4.4, rel=1e-12)
    assert gi.low_hz == 0.0 and gi.high_hz == pytest.approx(0.5 / TS)
    assert gi.covers(0.5, 4.0) and not gi.covers(0.3, 1.2)
    assert "lower 0.4 at 0 Hz" in gi.proven_by and "upper 4.4 at 50 Hz" in gi.proven_by


def test_a_loop_with_an_integrator_has_no_lower_end_and_an_unstable_one_no_interval():
    """C = 0.2/(z - 1) on G = 0.5/(z - 0.5): the integrator is a pole of L on the circle at 0 Hz (a closed-loop
    pole there at k = 0 only), so nothing bounds the interval below; above, a phase crossover does, where a
    complex pair of closed-loop poles is on the unit circle."""
    num, den = np.polymul([0.2], [0.5]), np.polymul([1.0, -1.0], [1.0, -0.5])
    gi = gain_interval(num, den, TS)
    rho = loop_spectral_radius(num, den)
    assert gi.low == 0.0 and gi.low_hz is None
    assert rho(gi.high * (1 - 1e-9)) < 1 <= rho(gi.high * (1 + 1e-9))
    r = np.roots(np.polyadd(den, gi.high * num))
    on = r[np.argmin(np.abs(np.abs(r) - 1))]
    assert abs(np.angle(on)) / (2 * np.pi * TS) == pytest.approx(gi.high_hz, rel=1e-9)
    assert gain_interval(num * 20, den, TS) is None  # k = 1 is already beyond the end: no interval contains 1


def test_a_crossover_both_searches_miss_is_caught_by_the_closed_loop_roots(monkeypatch):
    """With the crossover searches blinded, the root checks inside the (then unbounded) interval fail and bisection
    on the spectral radius finds the true ends; the record says so."""
    monkeypatch.setattr(gi_mod, "_real_frequencies", lambda num, den, Ts: [])

    class _NoCrossings:
        phase_crossovers = ()
    monkeypatch.setattr(gi_mod, "loop_margins", lambda num, den, Ts: _NoCrossings())
    gi = gain_interval([0.5], [1.0, -1.2], TS)
    assert gi.low == pytest.approx(0.4, rel=1e-9) and gi.high == pytest.approx(4.4, rel=1e-9)
    assert gi.low_hz is None and gi.high_hz is None and "bisection" in gi.proven_by
    assert math.isfinite(gi.high)
