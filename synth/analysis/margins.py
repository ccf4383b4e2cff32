"""Stability margins of a discrete loop over *every* crossover up to the Nyquist frequency.

python-control's :func:`control.stability_margins` reports one phase margin; the
IPMC position models have lightly damped modes far above the identified band where
|L| crosses 1 again, so a margin must be taken over all crossovers. This module
finds every gain crossover (|L| = 1) and phase crossover (angle L = 180 deg) on a
dense grid, refines each with a bracketing root finder, and reports them all.

Conventions (the same as python-control, so both agree where both apply):
the phase margin at a crossover is ``remainder(angle(L), 360) - 180`` in degrees,
in [-180, 180); its magnitude is the angular distance of L from -1. The loop's
phase margin is the crossover value of smallest magnitude. The gain margin at a
phase crossover is ``-20 log10 |L|`` dB; the loop's gain margin is the one of
smallest magnitude.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import brentq, minimize_scalar

__all__ = ["Crossover", "PhaseCrossover", "LoopMargins", "loop_margins", "frequency_grid", "loop_response", "factors"]


@dataclass(frozen=True)
class Crossover:
    """A gain crossover: |L(e^{j 2 pi f Ts})| = 1."""

    hz: float
    phase_margin_deg: float
    in_band: bool

    def to_dict(self) -> dict:
        return {"hz": self.hz, "phase_margin_deg": self.phase_margin_deg, "in_band": self.in_band}


@dataclass(frozen=True)
class PhaseCrossover:
    """A phase crossover: L real and negative."""

    hz: float
    gain_margin_db: float

    def to_dict(self) -> dict:
        return {"hz": self.hz, "gain_margin_db": self.gain_margin_db}


@dataclass(frozen=True)
class LoopMargins:
    """Margins of a loop L over all crossovers.

    Attributes
    ----------
    crossovers : list of Crossover
        Every gain crossover in (0, Nyquist], ascending in frequency.
    phase_margin_deg : float or None
        Crossover phase margin of smallest magnitude, deg; None if |L| never crosses 1.
    gain_crossover_hz : float or None
        Frequency of that crossover, Hz.
    gain_margin_db : float or None
        Phase-crossover gain margin of smallest magnitude, dB; None if there is none.
    phase_crossover_hz : float or None
        Frequency of that phase crossover, Hz.
    peak_sensitivity : float
        Ms = max |1/(1+L)| over the grid.
    peak_sensitivity_hz : float
        Where Ms occurs, Hz.
    sensitivity_disk_gain_range : tuple of float
        Gain interval [Ms/(Ms+1), Ms/(Ms-1)] guaranteed by Ms (factor, not dB): the disk |L + 1| >= 1/Ms, not
        the balanced disk margin (:mod:`synth.analysis.peaks`).
    sensitivity_disk_phase_margin_deg : float
        Phase margin guaranteed by Ms, 2 asin(1/(2 Ms)), deg.
    """

    crossovers: list = field(default_factory=list)
    phase_crossovers: list = field(default_factory=list)
    phase_margin_deg: float | None = None
    gain_crossover_hz: float | None = None
    gain_margin_db: float | None = None
    phase_crossover_hz: float | None = None
    peak_sensitivity: float = float("nan")
    peak_sensitivity_hz: float = float("nan")
    sensitivity_disk_gain_range: tuple = (float("nan"), float("nan"))
    sensitivity_disk_phase_margin_deg: float = float("nan")
    out_of_band_crossovers: int = 0
    loop_gain_top_hz: float = 0.0  # highest frequency with |L| >= 1 (the last crossover, or Nyquist if |L| >= 1 there)

    @property
    def min_abs_phase_margin_deg(self) -> float:
        """Smallest angular distance of L from -1 at any crossover, deg (inf if none)."""
        if not self.crossovers:
            return math.inf
        return min(abs(c.phase_margin_deg) for c in self.crossovers)

    def to_dict(self) -> dict:
        return {
            "phase_margin_deg": self.phase_margin_deg,
            "gain_crossover_hz": self.gain_crossover_hz,
            "gain_margin_db": self.gain_margin_db,
            "phase_crossover_hz": self.phase_crossover_hz,
            "crossovers": [c.to_dict() for c in self.crossovers],
            "phase_crossovers": [c.to_dict() for c in self.phase_crossovers],
            "peak_sensitivity": self.peak_sensitivity,
            "peak_sensitivity_hz": self.peak_sensitivity_hz,
            "sensitivity_disk_gain_range": list(self.sensitivity_disk_gain_range),
            "sensitivity_disk_phase_margin_deg": self.sensitivity_disk_phase_margin_deg,
            "out_of_band_crossovers": self.out_of_band_crossovers,
            "loop_gain_top_hz": self.loop_gain_top_hz,
        }


def factors(p) -> tuple:
    """A polynomial (descending powers of z), or a product of polynomials given as a tuple of them, as that tuple.

    A loop L = C G is best evaluated as its factors' values multiplied: the expanded product of two
    polynomials with roots clustered near z = 1 (a plant's slow poles, a controller's integrator and
    observer) is conditioned like the product of their conditions, which near the crossover of
    ipmc1-force's LQR is 3.5e9 against 1.1e5 and 3.2e4 for the factors (|L| to 4e-8 instead of 1e-11).
    """
    if isinstance(p, tuple) and p and all(np.ndim(x) == 1 for x in p):
        return tuple(np.asarray(x, float) for x in p)
    return (np.atleast_1d(np.asarray(p, float)),)


def loop_response(num, den, f, Ts):
    """Frequency response of num(z)/den(z) at frequencies ``f`` (Hz) for sample time ``Ts`` (s).

    ``num`` and ``den`` are polynomials, or tuples of polynomial factors (:func:`factors`), each
    factor evaluated on its own.
    """
    z = np.exp(2j * np.pi * np.asarray(f, float) * Ts)
    with np.errstate(all="ignore"):
        out = np.ones_like(z)
        for p in factors(num):
            out = out * np.polyval(p, z)
        for p in factors(den):
            out = out / np.polyval(p, z)
        return out


def frequency_grid(Ts: float, num=(), den=(), n: int = 6000, f_min: float = 1e-4) -> np.ndarray:
    """Dense grid from ``f_min`` to the Nyquist frequency, thickened near pole and zero angles (``num``,
    ``den``: polynomials or tuples of factors)."""
    nyq = 0.5 / Ts
    parts = [np.logspace(np.log10(f_min), np.log10(nyq), n), np.linspace(f_min, nyq, n)]
    roots = [r for p in (factors(num) + factors(den) if len(num) or len(den) else ()) if p.size > 1
             for r in np.roots(p)]
    for r in roots:
        if r != 0 and np.isfinite(r):
            fr = abs(np.angle(r)) / (2 * np.pi * Ts)
            bw = max(abs(1 - abs(r)) / (2 * np.pi * Ts), 1e-4)
            if f_min < fr <= nyq:
                parts.append(np.clip(fr + bw * np.linspace(-8, 8, 161), f_min, nyq))
    f = np.unique(np.concatenate(parts))
    return f[(f >= f_min) & (f <= nyq)]


def _in_band(f_hz: float, band_hz) -> bool | None:
    """Whether a frequency lies in the identified band (None when the plant states no band)."""
    return None if band_hz is None else bool(band_hz[0] <= f_hz <= band_hz[1])


def loop_margins(num, den, Ts: float, band_hz=(0.0, math.inf), f_min: float = 1e-4) -> LoopMargins:
    """All gain and phase crossovers of the loop L(z) = num(z)/den(z).

    Parameters
    ----------
    num, den : array_like or tuple of array_like
        Loop transfer function coefficients, descending powers of z; or tuples of factors
        (C's and G's polynomials), evaluated factor by factor (:func:`factors`).
    Ts : float
        Sample time, s.
    band_hz : tuple of float or None
        Band in which the plant model is trusted, Hz; crossovers outside are flagged (None: no
        band stated, every flag None).
    f_min : float
        Lowest frequency searched, Hz.

    Returns
    -------
    LoopMargins
    """
    num, den = factors(num), factors(den)
    nyq = 0.5 / Ts
    f = frequency_grid(Ts, num, den, f_min=f_min)
    L = loop_response(num, den, f, Ts)

    def logmag(x):
        return float(np.log(np.abs(loop_response(num, den, x, Ts))))

    def imag(x):
        return float(np.imag(loop_response(num, den, x, Ts)))

    lm = np.log(np.abs(L))
    finite = np.isfinite(lm)
    xovers = []
    for i in np.nonzero(finite[:-1] & finite[1:] & (np.sign(lm[:-1]) != np.sign(lm[1:])))[0]:
        if lm[i] == 0:
            fc = f[i]
        else:
            fc = brentq(logmag, f[i], f[i + 1], xtol=1e-12 * max(f[i], 1.0), maxiter=200)
        Lc = loop_response(num, den, fc, Ts)
        pm = float(np.remainder(np.degrees(np.angle(Lc)), 360.0) - 180.0)
        xovers.append(Crossover(float(fc), pm, _in_band(fc, band_hz)))
    # exact hit at the last grid point (Nyquist) counts once
    if finite[-1] and lm[-1] == 0 and (not xovers or xovers[-1].hz != f[-1]):
        Lc = L[-1]
        xovers.append(Crossover(float(f[-1]), float(np.remainder(np.degrees(np.angle(Lc)), 360) - 180),
                                _in_band(f[-1], band_hz)))

    im = np.imag(L)
    pxs = []
    ok = np.isfinite(im)
    for i in np.nonzero(ok[:-1] & ok[1:] & (np.sign(im[:-1]) != np.sign(im[1:])))[0]:
        fp = f[i] if im[i] == 0 else brentq(imag, f[i], f[i + 1], xtol=1e-12 * max(f[i], 1.0), maxiter=200)
        Lp = loop_response(num, den, fp, Ts)
        if np.real(Lp) < 0:
            pxs.append(PhaseCrossover(float(fp), float(-20 * np.log10(abs(Lp)))))
    Ln = loop_response(num, den, nyq, Ts)
    # a zero of L at z = -1 (num(-1) at rounding level: a bilinear filter's) maps Nyquist onto the origin, not onto
    # the negative real axis: no phase crossover there (its "margin" would be the rounding's sign and 700 dB)
    zero_at_nyquist = any(abs(np.polyval(p, -1.0)) <= 1e-12 * float(np.sum(np.abs(p))) for p in num)
    if np.isfinite(Ln) and np.real(Ln) < 0 and abs(np.imag(Ln)) < 1e-9 * max(1.0, abs(Ln)) and not zero_at_nyquist:
        if not pxs or abs(pxs[-1].hz - nyq) > 1e-9:
            pxs.append(PhaseCrossover(float(nyq), float(-20 * np.log10(abs(Ln)))))

    pm = gc = gm = pc = None
    if xovers:
        c = min(xovers, key=lambda c: abs(c.phase_margin_deg))
        pm, gc = c.phase_margin_deg, c.hz
    if pxs:
        p = min(pxs, key=lambda p: abs(p.gain_margin_db))
        gm, pc = p.gain_margin_db, p.hz

    S = np.abs(1.0 / (1.0 + L))
    S[~np.isfinite(S)] = 0.0
    k = int(np.argmax(S))
    ms, ms_f = float(S[k]), float(f[k])
    lo, hi = f[max(k - 1, 0)], f[min(k + 1, len(f) - 1)]
    if hi > lo:
        res = minimize_scalar(lambda x: -abs(1.0 / (1.0 + loop_response(num, den, x, Ts))),
                              bounds=(lo, hi), method="bounded", options={"xatol": 1e-10})
        if -res.fun > ms:
            ms, ms_f = float(-res.fun), float(res.x)
    if ms > 1:
        dgm = (ms / (ms + 1), ms / (ms - 1))
        dpm = float(np.degrees(2 * np.arcsin(min(1.0, 1 / (2 * ms)))))
    else:
        dgm, dpm = (ms / (ms + 1), math.inf), 180.0 if ms <= 0.5 else float(np.degrees(2 * np.arcsin(1 / (2 * ms))))
    if finite[-1] and abs(L[-1]) >= 1:
        top = float(nyq)
    else:
        top = float(xovers[-1].hz) if xovers else (float(nyq) if abs(L[0]) >= 1 else 0.0)
    return LoopMargins(
        loop_gain_top_hz=top,
        crossovers=xovers, phase_crossovers=pxs, phase_margin_deg=pm, gain_crossover_hz=gc,
        gain_margin_db=gm, phase_crossover_hz=pc, peak_sensitivity=ms, peak_sensitivity_hz=ms_f,
        sensitivity_disk_gain_range=dgm, sensitivity_disk_phase_margin_deg=dpm,
        out_of_band_crossovers=sum(1 for c in xovers if not c.in_band),
    )
