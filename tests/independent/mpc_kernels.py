"""The checker's MPC loops sample by sample, compiled: its observer on recorded signals, and its closed loop between
the samples where a bound is active.

Part of the independent checker (``checker.py``): numba only, nothing of ``synth``. Each kernel does the arithmetic
of the checker's :class:`checker.MPCLaw` pieces (``filter``, ``unconstrained``, ``violation``, ``advance``) and of
its observable-form plant, in loops instead of numpy calls on vectors of a few entries, which cost more in
dispatch than in arithmetic at every one of a scenario's thousands of samples. A sample whose unconstrained plan
meets a bound (its QP, or a clip) is handed back to the checker's Python, which solves it as before.
"""
from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["observer_run", "free_run"]


@njit(cache=True)
def _filter(xa, M, Ca, ym, xf):
    e = ym
    for i in range(xa.size):
        e -= Ca[i] * xa[i]
    for i in range(xa.size):
        xf[i] = xa[i] + M[i] * e


@njit(cache=True)
def _advance(xf, Aa, Ba, u, xa):
    m = xf.size
    for i in range(m):
        v = Ba[i] * u
        for j in range(m):
            v += Aa[i, j] * xf[j]
        xa[i] = v


@njit(cache=True)
def observer_run(Aa, Ba, Ca, M, ym, ua):
    """Current-form estimates ``xf_k = xa_k + M (ym_k - Ca xa_k)``, ``xa_{k+1} = Aa xf_k + Ba ua_k`` from rest.

    Parameters
    ----------
    Aa, Ba, Ca, M : ndarray
        The law's augmented observer ([x; d]: (n+1, n+1), (n+1,), (n+1,), (n+1,)).
    ym, ua : ndarray
        Measured outputs (output unit) and applied voltages (V), one per sample.

    Returns
    -------
    ndarray
        (samples, n+1): xf of every sample.
    """
    m = Ca.size
    out = np.empty((ym.size, m))
    xa = np.zeros(m)
    xf = np.zeros(m)
    for k in range(ym.size):
        _filter(xa, M, Ca, ym[k], xf)
        out[k] = xf
        _advance(xf, Aa, Ba, ua[k], xa)
    return out


@njit(cache=True)
def free_run(k0, r, d, noise, a, beta, x, Aa, Ba, Ca, M, Kx, Ks, Kp, umin, umax, slew_ts, state, plan, Y, Uo):
    """The closed loop from sample ``k0`` while the unconstrained plan meets no bound; returns the first sample
    where it does (or the number of samples).

    At a free sample the applied voltage is the plan's first move (inside the bounds, so the clip is the
    identity); the plant (observable form: ``x_i' = -a_i x_0 + x_{i+1} + beta_i u``, ``y = x_0 + d``), the observer,
    the plan and ``u_prev`` advance, and ``Y``, ``Uo`` get the sample's output and voltage. The sample returned
    is untouched: the caller solves it. ``slew_ts`` < 0: no slew limit.

    ``state`` holds ``[xa (n+1 entries), u_prev, ambiguous]``: the observer's predicted state, the previous
    voltage, and the count of samples whose bound violation lies within 1e-9 of the QP threshold 1e-12.
    """
    n_p = x.size
    m = Ca.size
    n = m - 1
    N = Kx.shape[0]
    xa = state[:m]
    xf = np.zeros(m)
    U = np.zeros(N)
    for k in range(k0, r.size):
        y = (x[0] if n_p else 0.0) + d[k]
        _filter(xa, M, Ca, y + noise[k], xf)
        s = r[k] - xf[n]
        u_prev = state[m]
        hi = -np.inf
        lo = np.inf
        for i in range(N):
            v = Ks[i] * s + Kp[i] * u_prev
            for j in range(n):
                v += Kx[i, j] * xf[j]
            U[i] = v
            hi = max(hi, v)
            lo = min(lo, v)
        viol = max(hi - umax, umin - lo)
        if slew_ts >= 0.0:
            prev = u_prev
            for i in range(N):
                viol = max(viol, abs(U[i] - prev) - slew_ts)
                prev = U[i]
        if viol > 0.0:
            return k
        if abs(viol - 1e-12) < 1e-9:
            state[m + 1] += 1.0
        u = min(max(U[0], umin), umax)
        plan[:] = U
        if n_p:
            xo = x[0]
            for i in range(n_p):
                x[i] = -a[i] * xo + (x[i + 1] if i + 1 < n_p else 0.0) + beta[i] * u
        _advance(xf, Aa, Ba, u, xa)
        state[m] = u
        Y[k] = y
        Uo[k] = u
    return r.size
