"""Closed-loop peaks of a discrete loop over (0, Nyquist]: Mt, the balanced disk margin, the noise gain, max |W T|.

With the loop broken at the plant input, L = C G (C the feedback path, u = -C y_m), and

* S = 1 / (1 + L), T = L / (1 + L);
* Mt = max |T| (``complementary_peak``);
* the balanced (skew 0) disk margin alpha = 1 / max |(S - T) / 2|: every gain and phase change of
  the loop inside the disk of the complex factors (1 + d (1 - 0) / 2) / (1 - d (1 + 0) / 2),
  |d| < alpha, keeps it stable. Its phase margin is 2 atan(alpha / 2) (deg) and its gain range
  [(1 - alpha/2) / (1 + alpha/2), (1 + alpha/2) / (1 - alpha/2)] (in dB; the upper end infinite
  when alpha >= 2);
* the noise gain max |C S| (V per output unit): how much of the measurement noise reaches the
  voltage at its worst frequency;
* max |W T| for a multiplicative weight W(f) of unmodelled dynamics: the loop stays stable for
  every plant G (1 + Delta W), |Delta| <= 1, when it is below 1 (and the nominal loop is stable).

Each closed-loop function is evaluated as a ratio of polynomials over the closed-loop
characteristic polynomial den_C den_G + num_C num_G, so a pole of C or G on the unit circle (an
integrator at z = 1) costs nothing. The grid is :func:`synth.analysis.margins.frequency_grid`
(log and linear to the Nyquist frequency, thickened at the poles and zeros of L), thickened at
the closed-loop poles as well (where |T| and |S| peak); its largest local maxima are refined by
bounded scalar maximisation between their grid neighbours.
"""
from __future__ import annotations

import cmath
import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize_scalar

from ..jsonio import to_plain
from .margins import frequency_grid

__all__ = ["UnmodelledDynamics", "LoopPeaks", "loop_peaks", "golden_max", "disk_margin_from_alpha", "REFINED_PEAKS", "PEAK_NAMES",
           "closed_loop_magnitude", "PeakBlock", "stacked_peaks"]

REFINED_PEAKS = 4  # local maxima of the grid refined per quantity (those within 1 % of the largest): a second
#                    resonance may overtake the first


@dataclass(frozen=True)
class UnmodelledDynamics:
    """Relative size of the dynamics the model lacks, as a multiplicative weight over frequency.

    Attributes
    ----------
    in_band : float
        |W| up to the top of the identified band, fraction (0.2 for 20 %).
    beyond : float
        |W| from ``from_factor`` times the top of the band on, fraction.
    from_factor : float
        Where ``beyond`` is reached, as a multiple (> 1) of the top of the band; between the two,
        log |W| is linear in log f.
    """

    in_band: float
    beyond: float
    from_factor: float

    def magnitude(self, f, band_top_hz: float) -> np.ndarray:
        """|W(f)| at frequencies ``f`` (Hz) for a plant identified up to ``band_top_hz`` (Hz); dimensionless."""
        f = np.asarray(f, float)
        with np.errstate(all="ignore"):
            t = (np.log(f) - math.log(band_top_hz)) / math.log(self.from_factor)
        t = np.clip(np.nan_to_num(t, nan=0.0, neginf=0.0, posinf=1.0), 0.0, 1.0)
        return np.exp(math.log(self.in_band) + t * (math.log(self.beyond) - math.log(self.in_band)))

    def to_dict(self, band_top_hz: float) -> dict:
        return {"in_band_pct": 100.0 * self.in_band, "beyond_pct": 100.0 * self.beyond, "from": self.from_factor,
                "band_top_hz": band_top_hz}


def disk_margin_from_alpha(alpha: float) -> tuple:
    """The balanced disk margin's phase margin (deg) and gain range (dB, [lo, hi]) from its size ``alpha``.

    Parameters
    ----------
    alpha : float
        1 / max |(S - T) / 2|, dimensionless.

    Returns
    -------
    deg : float
        2 atan(alpha / 2), deg.
    gain_db : tuple of float
        20 log10 of (1 - alpha/2) / (1 + alpha/2) and (1 + alpha/2) / (1 - alpha/2), dB; (-inf, inf)
        when alpha >= 2 (the disk holds 0 and infinity).
    """
    if not alpha >= 0:  # NaN: no margin
        return math.nan, (math.nan, math.nan)
    deg = math.degrees(2.0 * math.atan(alpha / 2.0)) if math.isfinite(alpha) else 180.0
    if alpha >= 2.0:
        return deg, (-math.inf, math.inf)
    hi = 20.0 * math.log10((1.0 + alpha / 2.0) / (1.0 - alpha / 2.0))
    return deg, (-hi, hi)


@dataclass(frozen=True)
class LoopPeaks:
    """Closed-loop peaks of one loop (see the module docstring), each with the frequency where it binds.

    Attributes
    ----------
    complementary_peak : float
        Mt = max |T|, dimensionless.
    complementary_peak_hz : float
        Where, Hz.
    disk_margin_alpha : float
        Balanced disk margin, 1 / max |(S - T)/2|, dimensionless.
    disk_margin_deg : float
        Its phase margin 2 atan(alpha/2), deg.
    disk_margin_gain_db : tuple of float
        Its gain range [lo, hi], dB.
    disk_margin_hz : float
        Where |(S - T)/2| peaks, Hz.
    noise_gain : float
        max |C S|, V per output unit.
    noise_gain_hz : float
        Where, Hz.
    unmodelled_peak : float or None
        max |W T| (None without a weight), dimensionless.
    unmodelled_peak_hz : float or None
        Where, Hz.
    unmodelled_weight : dict or None
        The weight it was computed with (levels in %, ``from``, the band's top in Hz).
    """

    complementary_peak: float
    complementary_peak_hz: float
    disk_margin_alpha: float
    disk_margin_deg: float
    disk_margin_gain_db: tuple
    disk_margin_hz: float
    noise_gain: float
    noise_gain_hz: float
    unmodelled_peak: float | None = None
    unmodelled_peak_hz: float | None = None
    unmodelled_weight: dict | None = None

    def to_dict(self) -> dict:
        d = {"complementary_peak": self.complementary_peak, "complementary_peak_hz": self.complementary_peak_hz,
             "disk_margin_alpha": self.disk_margin_alpha, "disk_margin_deg": self.disk_margin_deg,
             "disk_margin_gain_db": list(self.disk_margin_gain_db), "disk_margin_hz": self.disk_margin_hz,
             "noise_gain": self.noise_gain, "noise_gain_hz": self.noise_gain_hz}
        if self.unmodelled_peak is not None:
            d["unmodelled_dynamics_peak"] = self.unmodelled_peak
            d["unmodelled_dynamics_hz"] = self.unmodelled_peak_hz
            d["unmodelled_dynamics_weight"] = self.unmodelled_weight
        return to_plain(d)


def _aligned_sum(a, b) -> np.ndarray:
    n = max(len(a), len(b))
    out = np.zeros(n)
    out[n - len(a):] += a
    out[n - len(b):] += b
    return out


def _peak(mag, f, grid_values) -> tuple:
    """Largest value over the grid ``f`` (``grid_values``): its largest local maxima refined between their neighbours
    by bounded maximisation of ``mag`` (a function of one frequency, Hz)."""
    v = np.where(np.isfinite(grid_values), grid_values, np.inf)
    k = int(np.argmax(v))
    best, where = float(v[k]), float(f[k])
    if not math.isfinite(best):
        return best, where
    left = np.concatenate([[True], v[1:] >= v[:-1]])
    right = np.concatenate([v[:-1] >= v[1:], [True]])
    cand = np.flatnonzero(left & right)
    cand = cand[np.argsort(-v[cand], kind="stable")][:REFINED_PEAKS]
    # only maxima within 1 % of the grid's largest are refined: near every pole of the loop and of the closed loop
    # this grid's points are a tenth of the pole's bandwidth apart, where a resonance's samples come within ~0.3 %
    # of its peak, so one further below cannot overtake it between two points
    cand = cand[v[cand] >= (1.0 - 1e-2) * best]
    for i in cand:
        lo, hi = f[max(i - 1, 0)], f[min(i + 1, f.size - 1)]
        if hi > lo:
            res = minimize_scalar(lambda x: -mag(x), bounds=(lo, hi), method="bounded",
                                  options={"xatol": 1e-10})
            if math.isfinite(res.fun) and -res.fun > best:
                best, where = float(-res.fun), float(res.x)
    return best, where


def loop_peaks(plant_num, plant_den, ctrl_num, ctrl_den, Ts: float, unmodelled: UnmodelledDynamics | None = None,
               band_top_hz: float | None = None, f_min: float = 1e-4) -> LoopPeaks:
    """Mt, the balanced disk margin, the noise gain and (with a weight) max |W T| of the loop L = C G.

    Parameters
    ----------
    plant_num, plant_den : array_like
        Plant G(z), descending powers of z (output unit per V).
    ctrl_num, ctrl_den : array_like
        Feedback path C(z), descending powers of z (V per output unit).
    Ts : float
        Sample time, s.
    unmodelled : UnmodelledDynamics, optional
        The weight W of ``unmodelled_dynamics``; needs ``band_top_hz``.
    band_top_hz : float, optional
        Top of the plant's identified band, Hz.
    f_min : float
        Lowest frequency searched, Hz.

    Returns
    -------
    LoopPeaks
    """
    nC, dC = np.atleast_1d(np.asarray(ctrl_num, float)), np.atleast_1d(np.asarray(ctrl_den, float))
    nG, dG = np.atleast_1d(np.asarray(plant_num, float)), np.atleast_1d(np.asarray(plant_den, float))
    numL, denL = np.polymul(nC, nG), np.polymul(dC, dG)
    char = _aligned_sum(denL, numL)  # the closed-loop characteristic polynomial (its roots thicken the grid)
    nyq = 0.5 / Ts
    f = frequency_grid(Ts, (nC, nG), (dC, dG), f_min=f_min)
    parts = [f]
    for r in np.roots(np.trim_zeros(char, "f")) if np.count_nonzero(char) > 1 else []:
        if r != 0 and np.isfinite(r):
            fr = abs(np.angle(r)) / (2 * np.pi * Ts)
            bw = max(abs(1 - abs(r)) / (2 * np.pi * Ts), 1e-4)
            if f_min < fr <= nyq:
                parts.append(np.clip(fr + bw * np.linspace(-8, 8, 161), f_min, nyq))
    if unmodelled is not None and band_top_hz is not None:
        # the weight's corners: log |W| bends there, so a peak of |W T| may sit on one
        parts.append(np.array([x for x in (band_top_hz, unmodelled.from_factor * band_top_hz) if f_min < x <= nyq]))
    f = np.unique(np.concatenate(parts))

    # C and G evaluated each on its own and the peaks formed from them (closed_loop_magnitude): the expanded
    # T = numL / (denL + numL) loses digits near z = 1 (margins.factors). On the grid with np.polyval; between
    # grid points (the refinement) by Horner in Python complex numbers, a scalar at a time (np.polyval's
    # overhead on one point is ten times the arithmetic)
    zg = np.exp(2j * np.pi * f * Ts)
    with np.errstate(all="ignore"):
        Cg = np.polyval(nC, zg) / np.polyval(dC, zg)
        Gg = np.polyval(nG, zg) / np.polyval(dG, zg)
    t_grid = closed_loop_magnitude("complementary_peak", Cg, Gg)
    d_grid = closed_loop_magnitude("disk_margin", Cg, Gg)
    n_grid = closed_loop_magnitude("noise_gain", Cg, Gg)
    coef = {k: [complex(c) for c in v] for k, v in (("nC", nC), ("dC", dC), ("nG", nG), ("dG", dG))}

    def horner(cs, z):
        y = 0j
        for c in cs:
            y = y * z + c
        return y

    def ratio(key, scale=1.0):
        def mag(x):
            z = cmath.exp(2j * math.pi * float(x) * Ts)
            dc, dg = horner(coef["dC"], z), horner(coef["dG"], z)
            if dc == 0 or dg == 0:
                return math.inf
            C = horner(coef["nC"], z) / dc
            L = C * horner(coef["nG"], z) / dg
            big = abs(L) > 1.0
            if key == "T":
                v = 1.0 / (1.0 + 1.0 / L) if big else L / (1.0 + L)
            elif key == "D":
                v = (1.0 / L - 1.0) / (1.0 / L + 1.0) if big else (1.0 - L) / (1.0 + L)
            else:
                v = 1.0 / (1.0 / C + L / C) if abs(C) > 1.0 else C / (1.0 + L)
            return scale * abs(v)
        return mag

    t_mag = ratio("T")
    mt, mt_f = _peak(t_mag, f, t_grid)
    dm, dm_f = _peak(ratio("D", 0.5), f, d_grid)
    ng, ng_f = _peak(ratio("N"), f, n_grid)
    alpha = 1.0 / dm if dm > 0 else math.inf
    deg, gain = disk_margin_from_alpha(alpha)
    up = up_f = wd = None
    if unmodelled is not None:
        if band_top_hz is None:
            raise ValueError("unmodelled_dynamics needs the plant's identified band")
        w_mag = lambda x: float(unmodelled.magnitude(x, band_top_hz)) * t_mag(x)  # noqa: E731
        up, up_f = _peak(w_mag, f, unmodelled.magnitude(f, band_top_hz) * t_grid)
        wd = unmodelled.to_dict(band_top_hz)
    return LoopPeaks(mt, mt_f, alpha, deg, gain, dm_f, ng, ng_f, up, up_f, wd)


# ---------------------------------------------------------------------------------------------------------------
# the synthesis engine's batched form: many controllers on one plant's fixed grid
# ---------------------------------------------------------------------------------------------------------------
PEAK_NAMES = ("complementary_peak", "disk_margin", "noise_gain", "unmodelled_dynamics")  # requirement names
_FLOAT_MAX = float(np.finfo(float).max)


def closed_loop_magnitude(name: str, C, G, W=None) -> np.ndarray:
    """|T|, |(S - T)/2|, |C S| or |W T| (``name`` one of PEAK_NAMES) from C(z) and G(z) at the same points.

    Written in 1/L (or 1/C) where |L| (|C|) exceeds 1, so a pole of C or G near the unit circle
    gives its limit (T -> 1, (S - T)/2 -> -1/2, C S -> 1/G) instead of inf/inf; a non-finite
    result is the largest float (inf) or inf (NaN), as the engine's Ms reads it.
    """
    C = np.asarray(C, complex)
    L = C * G
    with np.errstate(all="ignore"):
        big = np.abs(L) > 1.0
        if name in ("complementary_peak", "unmodelled_dynamics"):
            v = np.where(big, 1.0 / (1.0 + 1.0 / L), L / (1.0 + L))
        elif name == "disk_margin":
            v = np.where(big, (1.0 / L - 1.0) / (2.0 * (1.0 / L + 1.0)), (1.0 - L) / (2.0 * (1.0 + L)))
        elif name == "noise_gain":
            v = np.where(np.abs(C) > 1.0, 1.0 / (1.0 / C + G), C / (1.0 + L))
        else:
            raise ValueError(f"no closed-loop peak named {name!r}")
        v = np.abs(v)
        if W is not None:
            v = v * W
    v = np.asarray(v, float)
    v[v == np.inf] = _FLOAT_MAX
    v[np.isnan(v)] = np.inf
    return v


def golden_max(fun, a, b, best, iters: int = 30):
    """Per row, the largest value of ``fun`` found by a golden-section search on [a, b] (one new point a step), at
    least ``best`` (the grid's largest sample between the bracket's ends).

    Parameters
    ----------
    fun : callable
        ``fun(x)`` -> values at one frequency per row, Hz -> the peaked quantity.
    a, b : ndarray
        The bracket per row, Hz (the grid's neighbours of the largest sample).
    best : ndarray
        The largest sample per row.
    iters : int
        Golden-section steps.
    """
    g = (np.sqrt(5) - 1) / 2
    c1, c2 = b - g * (b - a), a + g * (b - a)
    s1, s2 = fun(c1), fun(c2)
    for _ in range(iters):
        best = np.maximum(best, np.maximum(s1, s2))
        left = s1 > s2  # the peak lies in [a, c2]
        b = np.where(left, c2, b)
        a = np.where(left, a, c1)
        n1 = np.where(left, b - g * (b - a), c2)
        n2 = np.where(left, c1, a + g * (b - a))
        fx = fun(np.where(left, n1, n2))
        s1, s2 = np.where(left, fx, s2), np.where(left, s1, fx)
        c1, c2 = n1, n2
    return np.maximum(best, np.maximum(s1, s2))


@dataclass(frozen=True)
class PeakBlock:
    """One closed-loop peak of one plant for every controller of a batch, before its golden-section refinement.

    Attributes
    ----------
    name : str
        ``peak_sensitivity`` (max |1/(1+L)|) or one of PEAK_NAMES.
    Cg : ndarray (B, F)
        C(z) of every controller on the plant's grid.
    Gg : ndarray (F,)
        G(z) on the grid.
    f : ndarray (F,)
        The grid, Hz.
    num, den : ndarray
        The plant's transfer function, descending powers of z.
    unmodelled : UnmodelledDynamics, optional
        The weight of ``unmodelled_dynamics``, with ``band_top_hz`` (Hz) the top of the plant's identified band.
    """

    name: str
    Cg: np.ndarray
    Gg: np.ndarray
    f: np.ndarray
    num: np.ndarray
    den: np.ndarray
    unmodelled: UnmodelledDynamics | None = None
    band_top_hz: float | None = None


def _sensitivity(L) -> np.ndarray:
    """|1/(1+L)|; the largest float where it is inf, inf where it is NaN (as the engine reads a peak)."""
    with np.errstate(all="ignore"):
        v = np.abs(1.0 / (1.0 + L))
    v[v == np.inf] = _FLOAT_MAX
    v[np.isnan(v)] = np.inf
    return v


def _block_grid(blk: PeakBlock) -> np.ndarray:
    if blk.name == "peak_sensitivity":
        with np.errstate(all="ignore"):
            S = np.abs(1.0 / (1.0 + blk.Cg * blk.Gg[None, :]))
        return np.where(np.isfinite(S), S, np.inf)
    W = blk.unmodelled.magnitude(blk.f, blk.band_top_hz)[None, :] if blk.name == "unmodelled_dynamics" else None
    return closed_loop_magnitude(blk.name, blk.Cg, blk.Gg[None, :], W)


def _row_horner(P, x):
    """Row i of ``P`` (coefficients, descending powers; leading zeros pad a lower degree, exactly) at ``x[i]``."""
    y = np.full_like(x, P[:, 0])
    for j in range(1, P.shape[1]):
        y = y * x + P[:, j]
    return y


def _padded(polys, rows_each: int) -> np.ndarray:
    """The coefficient rows of ``polys`` (one per block) padded to one degree, each repeated ``rows_each`` times."""
    d = max(len(p) for p in polys)
    P = np.zeros((len(polys), d))
    for i, p in enumerate(polys):
        P[i, d - len(p):] = p
    return np.repeat(P, rows_each, axis=0)


def stacked_peaks(blocks, at, Ts: float, iters: int = 30) -> list:
    """The peaks of several :class:`PeakBlock` (plants, requirements) of one batch, refined in one golden-section search.

    Each block is searched between the grid neighbours of each row's largest sample, ``iters`` golden-section
    steps. :func:`golden_max` works row by row, and every step evaluates C, G and the peaked quantity element
    by element (the plants' polynomials by Horner's rule, row by row; each quantity once for all its blocks),
    so stacking gives the numbers each block gives alone, with a handful of array operations per step instead
    of a handful per block (the engine's merit refines two peaks on each of up to a dozen plants).

    Parameters
    ----------
    blocks : sequence of PeakBlock
        All with the same batch of B controllers.
    at : callable
        ``at(rows, z) -> C`` at the points ``z[i]`` of the unit circle for controller ``rows[i]``.
    Ts : float
        Sample time, s.
    iters : int
        Golden-section steps.

    Returns
    -------
    list of ndarray (B,)
        Per block: max |1/(1+L)|, Mt, the disk margin's phase in deg, the noise gain (V per output unit), max |W T|.
    """
    if not blocks:
        return []
    B = blocks[0].Cg.shape[0]
    rows_b = np.arange(B)
    a_l, b_l, best_l = [], [], []
    for blk in blocks:
        V = _block_grid(blk)
        k = np.argmax(V, axis=1)
        a_l.append(blk.f[np.maximum(k - 1, 0)])
        b_l.append(blk.f[np.minimum(k + 1, blk.f.size - 1)])
        best_l.append(V[rows_b, k])
    rows = np.tile(rows_b, len(blocks))
    NUM, DEN = _padded([b.num for b in blocks], B), _padded([b.den for b in blocks], B)
    # the rows of each quantity, and of each weight (the same weight and band: one evaluation)
    by_name = {}
    for j, blk in enumerate(blocks):
        by_name.setdefault(blk.name, []).append(j)
    groups = [(name, np.concatenate([np.arange(j * B, (j + 1) * B) for j in js])) for name, js in by_name.items()]
    weights = {}
    for j, blk in enumerate(blocks):
        if blk.name == "unmodelled_dynamics":
            weights.setdefault((id(blk.unmodelled), blk.band_top_hz), (blk.unmodelled, []))[1].append(j)
    weight_rows = [(w, band, np.concatenate([np.arange(j * B, (j + 1) * B) for j in js]))
                   for (_, band), (w, js) in weights.items()]

    def fun(x):
        z = np.exp(2j * np.pi * x * Ts)
        C = at(rows, z)
        G = _row_horner(NUM, z) / _row_horner(DEN, z)
        W = np.ones_like(x)
        for w, band, r in weight_rows:
            W[r] = w.magnitude(x[r], band)
        out = np.empty(x.shape, float)
        for name, r in groups:
            out[r] = (_sensitivity(C[r] * G[r]) if name == "peak_sensitivity" else
                      closed_loop_magnitude(name, C[r], G[r], W[r] if name == "unmodelled_dynamics" else None))
        return out
    peak = golden_max(fun, np.concatenate(a_l), np.concatenate(b_l), np.concatenate(best_l), iters)
    res = []
    for j, blk in enumerate(blocks):
        v = peak[j * B:(j + 1) * B]
        if blk.name == "disk_margin":
            with np.errstate(all="ignore"):
                v = np.degrees(2.0 * np.arctan(0.5 / v))  # alpha / 2 = 1 / (2 max |(S - T)/2|)
        res.append(v)
    return res
