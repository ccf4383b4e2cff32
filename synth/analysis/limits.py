"""The physical limit on settling: no voltage sequence within the actuator limits settles faster.

For a step from level a to level b of a discrete plant at rest at a (stable, integrating or
unstable: at rest means at the equilibrium whose output is a), settling by
sample K requires |y_k - b| <= w (w = band |b - a|) for every k >= K. Asking it only over
a finite window k = K .. N-1 is a *necessary* condition. For each K the linear program

    minimise t  subject to  |y_k - b| <= w (1 + t),  k = K .. N-1,  u_k in [u_min, u_max],  t >= 0

(plant dynamics as sparse equalities, HiGHS through scipy) is always feasible, so its
solver status never claims infeasibility by itself. Each K is then decided by evidence:

* **impossible** (settling by K cannot happen) only when a dual bound proves t > 0: the
  multipliers p, q >= 0 of the band rows give, for *any* value, the lower bound
  g = sum_k (p_k - q_k)(y_a - b) - w sum_k (p_k + q_k) + sum_j min(c_j (u_min - u_a), c_j (u_max - u_a)),
  c = T' (p - q) with T the plant's impulse-response (Toeplitz) map, after scaling so that
  w sum (p + q) <= 1 (weak duality; c is computed by filtering, independent of the LP);
* **possible** when the LP's input, clipped to the limits and simulated on the plant, keeps
  the band (a witness);
* otherwise (iteration limit, numerical trouble, no witness) **unknown**, counted as
  possible: the result can then only be a weaker, still valid, lower bound, and the count
  is reported.

Bisection over K in [1, K_max], K_max the settling-time requirement (or the window),
gives the largest K proven impossible, so no input settles before K Ts: the lower bound
every design (PID, LQR or MPC) is measured against. When even K_max is proven
impossible, the settling requirement itself cannot be met by any controller: a proof the
spec may declare with ``expect_infeasible: [settling_time_physical_limit]``.

**Dead time.** For a plant with N samples of input dead time, G(z) = G0(z) z^-N, the LP runs
on the undelayed G0 and its bound is shifted by N samples: the shortest settling is N Ts
plus G0's. The argument, for a step at sample 0 from rest at level a and a band w < |b - a|
(strictly proper G0; with feedthrough the same holds with N - 1, one sample of the dead time
kept in the LP's realisation):

* at rest the undelayed plant sits at its equilibrium (x_a, u_a) and the delay line holds
  the rest input u_a (the plant has been fed u_a for ever). An input sequence u_0, u_1, ...
  applied from the step on reaches G0 as v_k = u_a for k < N and v_k = u_{k-N} for k >= N;
* so G0's state stays x_a up to sample N, and y_k = C x_a + D u_a = a for k <= N: the
  first N outputs after the step (and y_N) cannot depend on any input applied at or after the
  step, and y_N is outside the band. No input settles by any K <= N;
* for k >= N, G0's state and output are those of G0 driven by u_0, u_1, ... from rest,
  shifted by N: y_k = y0_{k-N}. Keeping the band over [K, K + H) on G is keeping it over
  [K - N, K - N + H) on G0 with the same inputs, so the LP of K on G is the LP of K - N on G0
  (G's last N inputs reach no constrained output) and each K > N is decided by G0's LP at
  K - N, its witness and its dual bound included.

Hence the largest K proven impossible on G is N plus the largest proven on G0 (0 when G0
proves none: K = N is impossible by the second point). The LP then has n0 states instead
of n0 + N and K - N instead of K samples: its cost no longer grows with the dead time. The
cache key names the realisation the LP solved and N (:func:`limit_key`).

Nothing here depends on wall-clock time (the LP has an iteration limit, recorded), and the
result depends only on (plant, step, band, limits, window), so it is cached by the hash of
those (:func:`limit_key`) and computed once.
"""
from __future__ import annotations

import hashlib
import math

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
from scipy.optimize import linprog

from ..sim.closedloop import DiscreteSS, delay_line_form

__all__ = ["settling_time_lower_bound", "limit_key", "LP_SETTINGS", "LIMIT_VERSION"]

LIMIT_VERSION = 2  # bump when the method changes: cached bounds of another version are recomputed
LP_SETTINGS = {"method": "highs-ds", "maxiter": 200_000, "hold_s": 1.0, "formulation":
               "min t s.t. |y_k - b| <= w (1 + t), k >= K; dual-bound proof of t > 0; simulated witness"}


def _lp_form(plant: DiscreteSS) -> tuple[DiscreteSS, int]:
    """The realisation the LP solves and the samples its bound is shifted by (see "Dead time" above).

    The undelayed realisation of the plant's delay-line form when it is strictly proper;
    with feedthrough one sample of the dead time stays in it (as a state holding u_{k-1}),
    so that the LP's plant is strictly proper and the shift is N - 1. Without dead time: the
    plant itself, shift 0.
    """
    G0, N = delay_line_form(plant)
    if N == 0 or float(G0.D) == 0.0:
        return G0, N
    n = G0.n
    A = np.zeros((n + 1, n + 1))
    A[:n, :n] = np.asarray(G0.A, float).reshape(n, n)
    A[:n, n] = np.asarray(G0.B, float).reshape(n)
    B = np.zeros(n + 1)
    B[n] = 1.0
    C = np.concatenate([np.asarray(G0.C, float).reshape(n), [float(G0.D)]])
    return DiscreteSS(A, B, C, 0.0), N - 1


def limit_key(plant: DiscreteSS, Ts: float, start: float, target: float, u_min: float, u_max: float,
              band_pct: float, t_upper: float) -> str:
    """Content hash of everything a bound depends on (the plant by its realisation, to full precision).

    Parameters
    ----------
    plant : DiscreteSS
        The plant as :func:`settling_time_lower_bound` gets it.
    Ts, t_upper : float
        Sample time and search limit, s.
    start, target : float
        Step levels (output unit).
    u_min, u_max : float
        Actuator limits, V.
    band_pct : float
        Settling band, %.

    Returns
    -------
    str
        SHA-256 hex digest. The plant enters as the realisation the LP solves (for dead time:
        the undelayed one) and, for dead time, the shift N; without dead time the key is the
        one of every earlier version of this function (the committed locks' cached bounds).
    """
    G, N = _lp_form(plant)
    h = hashlib.sha256()
    for arr in (G.A, G.B, G.C, np.atleast_1d(G.D)):
        h.update(np.ascontiguousarray(np.asarray(arr, float)).tobytes())
    if N:
        h.update(repr(("input_delay_samples", int(N))).encode())
    h.update(repr((float(Ts), float(start), float(target), float(u_min), float(u_max), float(band_pct),
                   float(t_upper), LIMIT_VERSION, sorted(LP_SETTINGS.items()))).encode())
    return h.hexdigest()


def _balanced(A, B, C):
    """Balanced realisation (better-scaled states for the LP); the input-output map is unchanged."""
    Wc = sla.solve_discrete_lyapunov(A, np.outer(B, B))
    Wo = sla.solve_discrete_lyapunov(A.T, np.outer(C, C))
    Lc = np.linalg.cholesky(0.5 * (Wc + Wc.T))
    Lo = np.linalg.cholesky(0.5 * (Wo + Wo.T))
    U, S, Vt = np.linalg.svd(Lo.T @ Lc)
    T = Lc @ Vt.T @ np.diag(S ** -0.5)
    Ti = np.diag(S ** -0.5) @ U.T @ Lo.T
    return Ti @ A @ T, Ti @ B, C @ T


def settling_time_lower_bound(plant: DiscreteSS, Ts: float, start: float, target: float, u_min: float, u_max: float,
                              band_pct: float = 5.0, t_upper: float = 7.5) -> dict:
    """Shortest settling time any admissible input could achieve (see the module docstring).

    Parameters
    ----------
    plant : DiscreteSS
        Discrete plant (V in), at rest at the equilibrium whose output is ``start``; with a
        delay-line form (dead time) the delay line holds the rest input.
    Ts : float
        Sample time, s.
    start, target : float
        Output levels before and after the step (plant unit).
    u_min, u_max : float
        Actuator limits, V.
    band_pct : float
        Settling band, % of the step size.
    t_upper : float
        Search up to this time, s (the settling-time requirement, or the step's window).

    Returns
    -------
    dict
        ``lower_bound_s`` (s; None when not computed), ``settling_impossible`` (True when
        settling by ``t_upper`` is proven impossible), ``proven_impossible_samples`` (the
        largest K proven impossible, 0 if none), ``lp_solves``, ``lp_unknown`` (K values
        decided neither way, counted possible), ``searched_to_s`` and ``settings``; with dead
        time also ``input_delay_samples`` (the shift N of the bound: the LP ran on the
        undelayed plant).
    """
    out = {"searched_to_s": float(t_upper), "settings": dict(LP_SETTINGS), "version": LIMIT_VERSION}
    K_hi = max(1, int(math.ceil(t_upper / Ts - 1e-9)))
    G, N = _lp_form(plant)
    w = abs(target - start) * band_pct / 100
    if N and not abs(target - start) > w:  # a band as wide as the step: y = start is in it, no shift holds
        G, N = plant, 0
    if N:
        out["input_delay_samples"] = int(N)
    if N >= K_hi:  # every K <= N is impossible (module docstring): no LP needed
        out.update(lower_bound_s=K_hi * Ts, settling_impossible=True, proven_impossible_samples=K_hi, lp_solves=0,
                   lp_unknown=0)
        return out
    res = _bound_samples(G, Ts, start, target, u_min, u_max, band_pct, K_hi - N)
    if res["proven"] is None:
        out.update(lower_bound_s=None, settling_impossible=False, proven_impossible_samples=0, lp_solves=0,
                   lp_unknown=0, note=res["note"])
        return out
    proven = N + res["proven"]  # whole samples: the bound is proven * Ts, as without the shift
    out.update(lower_bound_s=proven * Ts, settling_impossible=bool(res["impossible"]),
               proven_impossible_samples=proven, lp_solves=res["solves"], lp_unknown=res["unknown"])
    return out


def _bound_samples(plant: DiscreteSS, Ts: float, start: float, target: float, u_min: float, u_max: float,
                   band_pct: float, K_hi: int) -> dict:
    """The LP bisection of the module docstring on ``plant`` (no dead time), in samples up to ``K_hi``.

    Returns
    -------
    dict
        ``proven`` (largest K proven impossible, 0 if none; None when not computed, with
        ``note``), ``impossible`` (``proven >= K_hi``), ``solves``, ``unknown``.
    """
    A = np.asarray(plant.A, float)
    B = np.asarray(plant.B, float).reshape(-1)
    C = np.asarray(plant.C, float).reshape(-1)
    D = float(plant.D)
    n = A.shape[0]
    if n == 0:
        return {"proven": None, "note": "static plant: settling is immediate"}
    stable = np.max(np.abs(np.linalg.eigvals(A))) < 1 - 1e-9  # an integrator discretised to 1 - 1e-13 is not
    Ab, Bb, Cb = A, B, C
    if stable:  # balanced coordinates keep the LP's rows well scaled; an integrating or unstable plant has no gramians
        try:
            Ab, Bb, Cb = _balanced(A, B, C)
        except np.linalg.LinAlgError:
            pass
    # the rest state at output `start`: x = A x + B u, y = C x + D u (for an integrating plant u = 0, for an
    # unstable one the equilibrium the loop holds); none when the plant has a zero at z = 1
    M = np.block([[np.eye(n) - Ab, -Bb.reshape(n, 1)], [Cb.reshape(1, n), np.array([[D]])]])
    try:
        sol = np.linalg.solve(M, np.concatenate([np.zeros(n), [start]]))
    except np.linalg.LinAlgError:
        return {"proven": None, "note": "no unique rest state at the step's start level (a zero at z = 1?)"}
    x_a, u_a = sol[:n], float(sol[n])
    H = int(math.ceil(LP_SETTINGS["hold_s"] / Ts))
    w = abs(target - start) * band_pct / 100
    # everything in band units (y / w): the LP's rows are then O(1) for a force loop in N as for mm
    Cw, Dw, yb, ya = Cb / w, D / w, target / w, start / w
    N_max = K_hi + H
    imp = np.empty(N_max)  # impulse response, for the witness and the dual bound (not the LP's realisation)
    imp[0] = D
    x = B.copy()
    for k in range(1, N_max):
        imp[k] = C @ x
        x = A @ x
    solves = 0
    unknown = []

    def decide(K: int) -> bool:
        """True when settling by sample K (held over [K, K + H)) is possible or undecided; False when proven impossible."""
        nonlocal solves
        N = K + H
        nx = (N + 1) * n
        I = sp.identity(n, format="csr")
        Ax = sp.kron(sp.eye(N, N + 1, 1), I) - sp.kron(sp.eye(N, N + 1), sp.csr_matrix(Ab))
        Au = -sp.kron(sp.identity(N), sp.csr_matrix(Bb.reshape(n, 1)))
        A_eq = sp.vstack([sp.hstack([Ax, Au, sp.csr_matrix((N * n, 1))]),
                          sp.hstack([sp.eye(n, nx), sp.csr_matrix((n, N + 1))])]).tocsr()
        b_eq = np.concatenate([np.zeros(N * n), x_a])
        Yk = sp.hstack([sp.kron(sp.eye(N, N + 1), sp.csr_matrix(Cw.reshape(1, n))), Dw * sp.identity(N)]).tocsr()[K:]
        m = N - K
        tcol = sp.csr_matrix(-np.ones((m, 1)))
        A_ub = sp.vstack([sp.hstack([Yk, tcol]), sp.hstack([-Yk, tcol])]).tocsr()
        b_ub = np.concatenate([np.full(m, yb + 1.0), np.full(m, 1.0 - yb)])
        cost = np.zeros(nx + N + 1)
        cost[-1] = 1.0
        bounds = [(None, None)] * nx + [(u_min, u_max)] * N + [(0, None)]
        solves += 1
        res = linprog(cost, A_ub=A_ub, b_ub=b_ub, A_eq=A_eq, b_eq=b_eq, bounds=bounds, method=LP_SETTINGS["method"],
                      options={"maxiter": LP_SETTINGS["maxiter"]})
        h = imp[:N]
        if res.x is not None:
            u = np.clip(res.x[nx:nx + N], u_min, u_max)
            y = start + np.convolve(h, u - u_a)[:N]
            # witness: this input keeps the band (to rounding: 1e-9 of the band) from K on
            if np.max(np.abs(y[K:] - target)) <= w * (1 + 1e-9):
                return True
        marg = getattr(getattr(res, "ineqlin", None), "marginals", None)
        if res.status == 0 and marg is not None:
            lam = np.maximum(-np.asarray(marg, float), 0.0)
            p, q = lam[:m], lam[m:]
            s = p.sum() + q.sum()
            if s > 1:
                p, q = p / s, q / s
            wv = np.zeros(N)
            wv[K:] = p - q
            c = np.convolve(wv[::-1], h)[:N][::-1] / w  # c_j = sum_k h[k - j] wv_k, in band units per V
            g = float(np.sum((p - q) * (ya - yb)) - (p.sum() + q.sum())
                      + np.sum(np.minimum(c * (u_min - u_a), c * (u_max - u_a))))
            # g bounds t from below (band units); the margin covers the rounding of the sums above
            if g > 1e-9 * (1.0 + np.sum(np.abs(c)) * (u_max - u_min)):
                return False
        unknown.append(K)
        return True

    # grow K from 1 (cheap, short LPs) until settling is possible, then bisect; K_hi caps the search
    proven = 0
    K = 1
    while True:
        if decide(K):
            break
        proven = K
        if K >= K_hi:
            break
        K = min(2 * K, K_hi)
    if proven >= K_hi:
        proven = K_hi
    else:
        a, b = proven, K
        while b - a > 1:
            mid = (a + b) // 2
            if decide(mid):
                b = mid
            else:
                a = mid
        proven = a
        # proven impossible at sample `proven` (0: nothing proven): the last out-of-band sample is at or after it
    return {"proven": proven, "impossible": proven >= K_hi, "solves": solves, "unknown": len(unknown)}
