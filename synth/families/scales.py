"""The scales of a plant that a family's default search box is drawn in: its gain and its time scale.

Every family's default box is written in these units (a gain times the plant's gain scale, a
time in the plant's time scale), so that one box fits a position loop in mm and a force loop in
N, a plant sampled at 250 Hz and one at 1 kHz.
"""
from __future__ import annotations

import math

import numpy as np
import scipy.linalg as sla

__all__ = ["plant_scales", "stabilising_p_gains", "dominant_time_constant", "balanced_realisation"]


def balanced_realisation(A, B, C):
    """The balanced realisation of a stable single-input single-output plant: the same transfer function,
    states in which the controllability and observability gramians are equal and diagonal.

    Square-root balancing: Wc = Lc Lc', Wo = Lo Lo', Lo' Lc = U S V', T = Lc V S^-1/2, and the new
    plant is (T^-1 A T, T^-1 B, C T), T^-1 applied by a linear solve so that the map is a similarity
    to rounding (the transfer function moves by no more than the evaluation's own rounding).

    Parameters
    ----------
    A : ndarray
        (n, n), Schur (every eigenvalue inside the unit circle).
    B : ndarray
        (n, 1) or (n,), state per V.
    C : ndarray
        (1, n) or (n,), output unit per state.

    Returns
    -------
    A, B, C : ndarray
        (n, n), (n, 1), (1, n): the balanced plant; each state's gramian entry is a Hankel singular value
        (output unit times V).

    Raises
    ------
    ValueError
        When the plant is not stable or a gramian is not positive definite (an uncontrollable or
        unobservable mode: no balanced realisation of that order).
    """
    A = np.asarray(A, float)
    n = A.shape[0]
    b = np.asarray(B, float).reshape(n)
    c = np.asarray(C, float).reshape(n)
    if n == 0 or not np.max(np.abs(np.linalg.eigvals(A))) < 1.0 - 1e-9:
        raise ValueError("a balanced realisation needs a stable plant (every pole inside the unit circle)")
    Wc = sla.solve_discrete_lyapunov(A, np.outer(b, b))
    Wo = sla.solve_discrete_lyapunov(A.T, np.outer(c, c))
    try:
        Lc = np.linalg.cholesky(0.5 * (Wc + Wc.T))
        Lo = np.linalg.cholesky(0.5 * (Wo + Wo.T))
    except np.linalg.LinAlgError:
        raise ValueError("a gramian is not positive definite (a pole-zero cancellation?)") from None
    U, S, Vt = np.linalg.svd(Lo.T @ Lc)
    if not S[-1] > 0:
        raise ValueError("a Hankel singular value is zero (a pole-zero cancellation?)")
    T = Lc @ Vt.T @ np.diag(S ** -0.5)
    return np.linalg.solve(T, A @ T), np.linalg.solve(T, b).reshape(n, 1), (c @ T).reshape(1, n)


def dominant_time_constant(problem) -> float:
    """The slowest real stable pole's time constant of the nominal plant, s (1 s when it has none)."""
    poles = problem.plant.poles()
    real = [abs(p.real) for p in poles if abs(p.imag) < 1e-9 and 0 < p.real < 1]
    if not real:
        return 1.0
    return -problem.Ts / math.log(max(real))


def plant_scales(problem) -> tuple[float, float]:
    """Gain scale K0 (sign included) and time scale tau of the nominal plant, for the search box.

    A stable plant: its DC gain and dominant time constant. An integrating or unstable plant
    has no useful DC gain (infinite, or of the sign that destabilises): the scales come from
    its stabilising set of proportional gains instead (:func:`stabilising_p_gains`): K0 = 1/Ku
    with Ku the set's upper end (the ultimate gain of Ziegler and Nichols) and tau = 1/(2 pi f_u)
    with f_u the crossover frequency of Ku G (the ultimate frequency); when no proportional
    gain stabilises it, from the frequency where the plant's phase reaches -180 deg (the sign
    of its high-frequency gain).
    """
    plant = problem.plant
    if plant.open_loop == "stable":
        return plant.dc_gain, max(dominant_time_constant(problem), problem.Ts)
    Ts = problem.Ts
    ks = stabilising_p_gains(plant.num, plant.den)
    f = np.logspace(-5, 0, 2000) * 0.5 / Ts
    Gz = np.abs(np.polyval(plant.num, np.exp(2j * np.pi * f * Ts)) / np.polyval(plant.den, np.exp(2j * np.pi * f * Ts)))
    if ks is not None:
        k = ks[1]
        i = int(np.argmin(np.abs(np.log(np.abs(k) * Gz))))  # crossover of the loop Ku G
        return 1.0 / k, max(1.0 / (2 * np.pi * f[i]), Ts)
    ph = np.unwrap(np.angle(np.polyval(plant.num, np.exp(2j * np.pi * f * Ts))
                            / np.polyval(plant.den, np.exp(2j * np.pi * f * Ts))))
    i = int(np.argmax(ph - ph[0] <= -np.pi)) if np.any(ph - ph[0] <= -np.pi) else f.size // 2
    lead = np.trim_zeros(np.asarray(plant.num, float), "f")[0] / plant.den[0]
    return math.copysign(float(Gz[i]), lead), max(1.0 / (2 * np.pi * f[i]), Ts)


def stabilising_p_gains(num, den, decades: float = 8.0, points: int = 801):
    """The widest interval of proportional gains k for which u = k (r - y) stabilises num/den, or None.

    Scanned on a logarithmic grid of ``points`` values per sign over +/- ``decades`` decades
    around max|den| / max|num|; the characteristic polynomial den + k num must have every
    root strictly inside the unit circle. The ends of the longest stabilising run are then
    refined by bisection (to 1e-6 relative), staying on the stabilising side. Returns
    (k_low, k_high) of one sign.
    """
    num = np.asarray(num, float)
    den = np.asarray(den, float)
    nn = np.concatenate([np.zeros(len(den) - len(num)), num])
    scale = 1.0 / max(np.max(np.abs(num)), 1e-300) * np.max(np.abs(den))

    def stable(kk):
        return np.max(np.abs(np.roots(den + kk * nn))) < 1.0 - 1e-9

    def edge(inside, outside):
        for _ in range(60):  # geometric bisection between a stabilising and a destabilising gain
            mid = math.copysign(math.sqrt(inside * outside), inside)
            if stable(mid):
                inside = mid
            else:
                outside = mid
            if abs(outside / inside - 1.0) < 1e-6:
                break
        return inside

    best = None
    for sign in (1.0, -1.0):
        k = sign * scale * np.logspace(-decades, decades, points)
        ok = np.array([stable(kk) for kk in k])
        if not ok.any():
            continue
        # the longest run of stabilising grid points
        idx = np.flatnonzero(ok)
        runs = np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1)
        run = max(runs, key=len)
        cand = (float(k[run[0]]), float(k[run[-1]]), len(run))
        if best is None or cand[2] > best[2]:
            best = cand + (run[0], run[-1], k)
    if best is None:
        return None
    lo, hi, _, i0, i1, k = best
    if i0 > 0:
        lo = edge(lo, float(k[i0 - 1]))
    if i1 < k.size - 1:
        hi = edge(hi, float(k[i1 + 1]))
    return lo, hi
