"""The interval of plant-gain factors over which a loop stays stable, from its phase crossovers.

A gain member of an uncertainty set is the plant times a factor k, so its loop is k L with
L = C G. The closed-loop characteristic polynomial is den_L(z) + k num_L(z); as k moves, its
roots cross the unit circle only where den_L(e^{jw}) + k num_L(e^{jw}) = 0, i.e. where
L(e^{jw}) = -1/k: at a phase crossover (L real and negative, f = 0 and Nyquist included, where
L is real), at the factor k = 1/|L|. Between two consecutive such factors the number of
unstable roots cannot change, so the loop is stable on the whole open interval around k = 1
whose ends are the nearest of those factors below and above 1 (0 when there is none below,
infinity when there is none above) — given that it is stable at k = 1.

The phase crossovers are found twice: as the unit-circle roots of the polynomial whose roots
are exactly the points where L is real (z^n [num(z) den(1/z) - den(z) num(1/z)], n the degree
of den_L), and on the dense grid of :func:`synth.analysis.margins.loop_margins`. The result
is then checked with the closed loop's roots (or a caller's spectral radius: the whole
realisation, hidden modes included) at k = 1, just inside both ends and at points between;
a check that fails (a crossover both searches missed) moves that end to where bisection on the
spectral radius finds the boundary, and the record says so.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .margins import loop_margins, loop_response

__all__ = ["GainInterval", "gain_interval", "loop_spectral_radius"]

# a phase crossover: |Im L| below this fraction of |L| at the refined frequency
REAL_TOL = 1e-7
# unit-circle roots of the crossover polynomial: within this of |z| = 1
CIRCLE_TOL = 1e-6
# a pole of L on the unit circle at a candidate frequency: |den_L| below this fraction of the sum of |coefficients|
POLE_TOL = 1e-9
# "just inside" an end: this fraction of the way from the end towards k = 1 (on a log scale for the upper end)
INSIDE = 1e-6
# interior points checked with the closed-loop roots between the two ends
INTERIOR_CHECKS = 24
# an end with no crossover: checked out to this factor (upper) and down to its inverse (lower)
FAR = 1e6


@dataclass(frozen=True)
class GainInterval:
    """The open interval (low, high) of plant-gain factors k, containing 1, over which k L is stable.

    Attributes
    ----------
    low, high : float
        Ends of the interval (dimensionless factors of the plant gain); ``low`` 0 and ``high``
        inf when no phase crossover bounds that side.
    low_hz, high_hz : float or None
        The phase crossover at which the closed loop has a pole on the unit circle at that end,
        Hz (None: no end, or an end found by bisection).
    crossovers : list of tuple
        Every phase crossover (L real and negative) in [0, Nyquist], ``(hz, 1/|L|)`` ascending in Hz.
    checked : list of float
        The factors at which the closed-loop spectral radius was computed besides k = 1: just inside
        both ends and geometrically spaced between them.
    proven_by : str
        How the ends were found and checked, in words.
    """

    low: float
    high: float
    low_hz: float | None
    high_hz: float | None
    crossovers: list = field(default_factory=list)
    checked: list = field(default_factory=list)
    proven_by: str = ""

    def covers(self, lo: float, hi: float) -> bool:
        """Whether every factor of the closed range [lo, hi] lies inside the open interval."""
        return self.low < lo and hi < self.high

    def to_dict(self) -> dict:
        return {"low": self.low, "high": self.high, "low_hz": self.low_hz, "high_hz": self.high_hz,
                "phase_crossovers": [{"hz": f, "factor": k} for f, k in self.crossovers],
                "proven_by": self.proven_by}


def loop_spectral_radius(num, den):
    """max |root| of den(z) + k num(z) as a function of k: the closed loop of k L = k num/den."""
    num = np.asarray(num, float)
    den = np.asarray(den, float)
    n = max(len(num), len(den))
    a = np.concatenate([np.zeros(n - len(den)), den])
    b = np.concatenate([np.zeros(n - len(num)), num])

    def rho(k: float) -> float:
        c = np.trim_zeros(a + k * b, "f")
        return float(np.max(np.abs(np.roots(c)))) if c.size > 1 else 0.0
    return rho


def _real_frequencies(num, den, Ts: float) -> list:
    """Frequencies in [0, Nyquist] (Hz) where L = num/den is real: unit-circle roots of the crossover polynomial."""
    n = len(den) - 1
    if n < 1:
        return [0.0, 0.5 / Ts]
    b = np.concatenate([np.zeros(len(den) - len(num)), num])  # num padded to den's degree
    r = np.polymul(b, den[::-1])                               # num(z) z^n den(1/z)
    q = np.trim_zeros(r - r[::-1], "f")                        # ... minus den(z) z^n num(1/z)
    out = [0.0, 0.5 / Ts]
    if q.size > 1:
        for z in np.roots(q):
            if abs(abs(z) - 1.0) <= CIRCLE_TOL and z.imag >= 0:
                out.append(float(np.angle(z)) / (2 * math.pi * Ts))
    return out


def _refine(num, den, Ts: float, f: float) -> float:
    """A crossover frequency refined on Im L (a sign change within 1e-6 of the Nyquist range), else as given."""
    from scipy.optimize import brentq
    nyq = 0.5 / Ts
    if f <= 0 or f >= nyq:
        return f
    h = 1e-6 * nyq
    a, b = max(f - h, 0.0), min(f + h, nyq)

    def im(x):
        return float(np.imag(loop_response(num, den, x, Ts)))
    ia, ib = im(a), im(b)
    if np.isfinite(ia) and np.isfinite(ib) and ia * ib < 0:
        return float(brentq(im, a, b, xtol=1e-14 * nyq, maxiter=200))
    return f


def _bisect(rho, inside: float, outside: float, log: bool) -> float:
    """The boundary between a stable factor ``inside`` and an unstable ``outside`` (bisection on rho < 1)."""
    for _ in range(200):
        mid = math.sqrt(inside * outside) if log and inside > 0 and outside > 0 else 0.5 * (inside + outside)
        if rho(mid) < 1.0:
            inside = mid
        else:
            outside = mid
        if abs(outside - inside) <= 1e-13 * max(abs(outside), abs(inside)):
            break
    return outside


def gain_interval(num, den, Ts: float, spectral_radius=None) -> GainInterval | None:
    """The open interval of plant-gain factors k containing 1 over which the loop k L stays stable.

    Parameters
    ----------
    num, den : array_like
        The loop L = C G, descending powers of z (the products of the controller's and the
        plant's polynomials, nothing cancelled).
    Ts : float
        Sample time, s.
    spectral_radius : callable, optional
        ``k -> max |closed-loop pole|`` of the loop with the plant times k (default: the roots
        of den + k num). The whole closed-loop realisation makes hidden modes count.

    Returns
    -------
    GainInterval or None
        None when the loop is not stable at k = 1 (no interval contains 1).
    """
    num = np.trim_zeros(np.atleast_1d(np.asarray(num, float)), "f")
    den = np.trim_zeros(np.atleast_1d(np.asarray(den, float)), "f")
    rho = spectral_radius or loop_spectral_radius(num, den)
    if not rho(1.0) < 1.0:
        return None
    nyq = 0.5 / Ts
    cand = _real_frequencies(num, den, Ts)
    cand += [c.hz for c in loop_margins(num, den, Ts).phase_crossovers]
    found = []
    for f in sorted(set(cand)):
        f = _refine(num, den, Ts, min(max(f, 0.0), nyq))
        z = np.exp(2j * math.pi * f * Ts)
        if abs(np.polyval(den, z)) <= POLE_TOL * float(np.sum(np.abs(den))):
            continue  # a pole of L on the unit circle (an integrator): a closed-loop pole there at k = 0 only
        L = complex(loop_response(num, den, f, Ts))
        if not (math.isfinite(L.real) and math.isfinite(L.imag)) or L.real >= 0 or abs(L) == 0:
            continue
        if abs(L.imag) > REAL_TOL * abs(L):
            continue
        k = 1.0 / abs(L)
        if not any(abs(f - g) <= 1e-9 * nyq and abs(k - kk) <= 1e-9 * k for g, kk in found):
            found.append((float(f), float(k)))
    found.sort()
    below = [(k, f) for f, k in found if k < 1.0]
    above = [(k, f) for f, k in found if k > 1.0]
    lo, lo_hz = max(below) if below else (0.0, None)
    hi, hi_hz = min(above) if above else (math.inf, None)

    # the closed loop's roots at k = 1, just inside both ends and between them
    def points(lo_, hi_):
        a = lo_ + INSIDE * (1.0 - lo_) if lo_ > 0 else 1.0 / FAR
        b = math.exp(math.log(hi_) - INSIDE * math.log(hi_)) if math.isfinite(hi_) else FAR
        inner = list(np.geomspace(a, b, INTERIOR_CHECKS)[1:-1])
        return [a] + inner + [b]
    how = []
    checked = points(lo, hi)
    for _ in range(3):  # an end moved by bisection is checked again (at most twice more)
        bad = [k for k in checked if not rho(k) < 1.0]
        if not bad:
            break
        under = [k for k in bad if k < 1.0]
        over = [k for k in bad if k > 1.0]
        if under:
            lo, lo_hz = _bisect(rho, 1.0, max(under), log=True), None
            how.append(f"lower end {lo:.6g} by bisection on the closed-loop spectral radius")
        if over:
            hi, hi_hz = _bisect(rho, 1.0, min(over), log=True), None
            how.append(f"upper end {hi:.6g} by bisection on the closed-loop spectral radius")
        checked = points(lo, hi)
    else:
        return None  # no consistent interval: say nothing rather than something unproven

    def end(k, f, side):
        if f is None:
            return None
        return f"{side} {k:.6g} at {f:.6g} Hz (L = -1/{k:.6g})"
    ends = [e for e in (end(lo, lo_hz, "lower"), end(hi, hi_hz, "upper")) if e]
    text = "phase crossovers (L real and negative over [0, Nyquist]): " + (", ".join(ends) if ends else
                                                                           "none bounds it")
    if lo == 0.0 and lo_hz is None and not any("lower" in h for h in how):
        text += "; no crossover below 1 (lower end 0)"
    if not math.isfinite(hi):
        text += "; no crossover above 1 (no upper end)"
    if how:
        text += "; " + "; ".join(how)
    text += f"; closed-loop poles inside the unit circle at k = 1 and at {len(checked)} factors from just inside the " \
            "lower end to just inside the upper end"
    return GainInterval(float(lo), float(hi), lo_hz, hi_hz, found, [float(k) for k in checked], text)
