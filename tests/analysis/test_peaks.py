"""Closed-loop peaks: Mt, the balanced disk margin and the noise gain by their definitions, against python-control."""
import json
import math
from pathlib import Path

import numpy as np
import pytest

from synth.analysis.peaks import UnmodelledDynamics, disk_margin_from_alpha, loop_peaks
from synth.plant.library import load_plant

ROOT = Path(__file__).resolve().parents[2]


def _lock_loop(name: str):
    c = json.loads((ROOT / "controllers" / f"{name}.json").read_text(encoding="utf-8"))
    p = load_plant(c["plant"])
    return p, c["controller"]["num"], c["controller"]["den"]


@pytest.mark.parametrize("name", ["ipmc1-position-pid", "ipmc2-position-lqr", "ipmc3-position-mpc"])
def test_against_python_control(name):
    """control.disk_margins (skew 0) and |feedback(L, 1)| on a grid of their own (log and linear, dense around where
    ours binds): the same alpha, phase, gain and Mt; ours, refined between grid points, at or above theirs (a grid
    can only miss a peak)."""
    import control
    p, num, den = _lock_loop(name)
    k = loop_peaks(p.num, p.den, num, den, p.Ts)
    L = control.tf(np.polymul(num, p.num), np.polymul(den, p.den), p.Ts)
    nyq = 0.5 / p.Ts
    near = [np.clip(h * (1 + np.linspace(-1e-2, 1e-2, 2001)), 1e-4, nyq)
            for h in (k.disk_margin_hz, k.complementary_peak_hz, k.noise_gain_hz)]
    f = np.unique(np.concatenate([np.logspace(-4, np.log10(nyq), 3000), np.linspace(1e-4, nyq, 3000)] + near))
    dm, dgm, dpm = control.disk_margins(L, 2 * np.pi * f, skew=0.0)
    assert k.disk_margin_alpha == pytest.approx(dm, rel=1e-6) and k.disk_margin_alpha <= dm * (1 + 1e-9)
    assert k.disk_margin_deg == pytest.approx(dpm, rel=1e-6)
    assert k.disk_margin_gain_db[1] == pytest.approx(dgm, rel=1e-6) and k.disk_margin_gain_db[0] == -k.disk_margin_gain_db[1]
    # T from C and G each evaluated by python-control: feedback(L, 1) expands C G into one polynomial, which on
    # ipmc1-position-pid's loop near its Mt loses 2.8e-9 of |T| (exact rational arithmetic), more than the 1e-9 below
    zf = np.exp(2j * np.pi * f * p.Ts)
    Lz = control.tf(num, den, p.Ts)(zf) * control.tf(p.num, p.den, p.Ts)(zf)
    T = np.abs(Lz / (1 + Lz))
    assert k.complementary_peak == pytest.approx(T.max(), rel=1e-6) and k.complementary_peak >= T.max() * (1 - 1e-9)
    C = control.tf(num, den, p.Ts)
    CS = np.abs(control.feedback(C, control.tf(p.num, p.den, p.Ts))(np.exp(2j * np.pi * f * p.Ts)))
    assert k.noise_gain == pytest.approx(CS.max(), rel=1e-6) and k.noise_gain >= CS.max() * (1 - 1e-9)


def test_closed_forms():
    """C = k, G = 1/(z - 1), Ts = 1: C S = k (z - 1)/(z - 1 + k) peaks at Nyquist, 2k/(2 - k); T = k/(z - 1 + k) at
    z = 1 (|T| -> 1, approached at the lowest frequency searched); (S - T)/2 = (z - 1 - k)/(2 (z - 1 + k))."""
    k = 0.5
    pk = loop_peaks([1.0], [1.0, -1.0], [k], [1.0], 1.0)
    assert pk.noise_gain == pytest.approx(2 * k / (2 - k), rel=1e-12) and pk.noise_gain_hz == 0.5
    assert pk.complementary_peak == pytest.approx(1.0, abs=1e-6)
    f = np.linspace(1e-4, 0.5, 200001)
    z = np.exp(2j * np.pi * f)
    assert 1 / pk.disk_margin_alpha == pytest.approx(np.max(np.abs((z - 1 - k) / (2 * (z - 1 + k)))), rel=1e-9)


def test_disk_margin_from_alpha():
    deg, (lo, hi) = disk_margin_from_alpha(1.0)
    assert deg == pytest.approx(math.degrees(2 * math.atan(0.5))) and hi == pytest.approx(20 * math.log10(3)) and lo == -hi
    assert disk_margin_from_alpha(2.0) == (90.0, (-math.inf, math.inf))


def test_unmodelled_weight_and_its_peak():
    """|W| is in_band up to the band's top, beyond from `from` times it, geometric in between; max |W T| is found
    with it (the weight's corners are grid points)."""
    w = UnmodelledDynamics(0.2, 2.0, 4.0)
    m = w.magnitude([1e-3, 5.0, 10.0, 20.0, 100.0], 5.0)
    assert m == pytest.approx([0.2, 0.2, np.sqrt(0.2 * 2.0), 2.0, 2.0], rel=1e-12)
    p, num, den = _lock_loop("ipmc1-position-pid")
    pk = loop_peaks(p.num, p.den, num, den, p.Ts, w, p.band_hz[1])
    f = np.linspace(1e-4, 0.5 / p.Ts, 400001)
    z = np.exp(2j * np.pi * f * p.Ts)
    L = np.polyval(np.polymul(num, p.num), z) / np.polyval(np.polymul(den, p.den), z)
    wt = w.magnitude(f, p.band_hz[1]) * np.abs(L / (1 + L))
    assert pk.unmodelled_peak == pytest.approx(wt.max(), rel=1e-6) and pk.unmodelled_peak >= wt.max() * (1 - 1e-12)


def test_stacked_peaks_are_each_block_alone_and_at_least_the_grid(same_numbers):
    """Two plants and every peak refined in one golden-section search give what each block gives searched alone
    (the search works row by row), and never less than the grid's largest sample."""
    from synth.analysis.margins import frequency_grid
    from synth.analysis.peaks import PeakBlock, closed_loop_magnitude, stacked_peaks
    rng = np.random.default_rng(3)
    Ts = 0.004
    k = 1.0 + rng.random(6)  # six proportional-integral controllers C(z) = k (z - 0.99) / (z - 1)

    def c_at(rows, z):
        return k[rows] * (z - 0.99) / (z - 1.0)
    w = UnmodelledDynamics(0.2, 2.0, 2.0)
    blocks = []
    for name in ("ipmc1-position", "ipmc3-position"):
        p = load_plant(name)
        f = frequency_grid(Ts, p.num, p.den, n=300)
        z = np.exp(2j * np.pi * f * Ts)
        G = np.polyval(p.num, z) / np.polyval(p.den, z)
        Cg = c_at(np.repeat(np.arange(6), f.size), np.tile(z, 6)).reshape(6, f.size)
        blocks += [PeakBlock(n, Cg, G, f, np.asarray(p.num, float), np.asarray(p.den, float),
                             *((w, 10.0) if n == "unmodelled_dynamics" else ()))
                   for n in ("peak_sensitivity", "complementary_peak", "disk_margin", "unmodelled_dynamics")]
    together = stacked_peaks(blocks, c_at, Ts)
    for blk, v in zip(blocks, together):
        (alone,) = stacked_peaks([blk], c_at, Ts)
        same_numbers(v.tolist(), alone.tolist())
        if blk.name == "complementary_peak":
            assert np.all(v >= closed_loop_magnitude(blk.name, blk.Cg, blk.Gg[None, :]).max(axis=1))
    assert not np.allclose(together[0], together[4], rtol=1e-3)  # the two plants' blocks differ: a real stack
