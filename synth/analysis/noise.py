"""The voltage the sensor noise causes: the discrete H2 norm from the measurement noise to the controller's output.

White measurement noise n of standard deviation sigma (the scenario's ``noise_std``) enters the
loop where the sensor reads, y_m = y + n. In the linear loop (no saturation) the controller's
output is u = C S n, with C the feedback path and S = 1 / (1 + C G) the sensitivity, so its rms
value is sigma * ||C S||_2, the H2 norm of the closed loop from n to u:

    ||C S||_2^2 = Du^2 + Cu P Cu^T,   P = A P A^T + B B^T (discrete Lyapunov equation)

with (A, B, Cu, Du) the closed-loop realisation from n to u (plant and controller states, a
delay's shift register included; the matrices of :func:`synth.sim.closedloop.closed_loop_matrices`
with the noise entering where the sensor reads). The verifier and the batch evaluator both call
:func:`loop_noise_h2`, so the engine scores the value verification checks.

How it is solved. The engine asks for the norms of 10-50 candidate loops of 5-16 states at a time, thousands of
times per design, so :func:`h2_norms` works on the whole stack in numpy, not with one Lyapunov solve per loop
(scipy's ``solve_discrete_lyapunov`` took ~0.2 ms a loop, a fifth of a design's time). Smith's doubling,
P_{j+1} = P_j + A_j P_j A_j^T with A_{j+1} = A_j^2, sums the series P = sum_k A^k B B^T (A^T)^k in 2^j
terms after j steps (~13 steps for the engine's loops, ~21 for a pole at radius 0.99999), and the same powers
give the observability Gramian Q. A row whose power contracts is Schur; the others (unstable loops) are judged
by their eigenvalues, as before, and a Schur row too close to |z| = 1 for doubling falls back to scipy's
bilinear solve.

The closed loops are realised in companion form with poles near z = 1: their powers grow by up to ~1e9 before
they decay, and float64 rounding then leaves Cu P Cu^T off by up to ~1e-5 relative, both by doubling and by
scipy's bilinear solve (which on some candidate loops is wrong entirely, even negative). The returned value
is therefore corrected by the residual of the Lyapunov equation, formed in twice float64's precision:
Cu P Cu^T + <Q, A P A^T + B B^T - P> is exact up to the product of the errors of P and Q. Against an exact
(rational-arithmetic) solution the norms are within ~1e-13 relative typically and 2.4e-8 at worst on the
engine's loops, below what one rounding of A's entries changes the exact value by (up to ~1e-6 on those).
"""
from __future__ import annotations

import math

import numpy as np
import scipy.linalg as sla

from ..sim.closedloop import DiscreteSS, two_input

__all__ = ["h2_norms", "noise_to_input_h2", "loop_noise_h2"]


def loop_noise_h2(plant: DiscreteSS, Ac: np.ndarray, By: np.ndarray, Cc: np.ndarray, Dy: np.ndarray) -> np.ndarray:
    """||C S||_2 of a batch of controllers on one plant (see the module docstring).

    Parameters
    ----------
    plant : DiscreteSS
        The plant's whole realisation (dead time as shift-register states).
    Ac : ndarray (K, m, m)
    By, Cc : ndarray (K, m)
        The controllers' measurement input and output vectors (u_cmd = Cc xc + Dr r + Dy y_m).
    Dy : ndarray (K,)

    Returns
    -------
    ndarray (K,)
        V of controller output per output unit of white measurement noise (per sample); inf for an
        unstable or ill-posed loop.
    """
    Ac = np.asarray(Ac, float)
    K, m = Ac.shape[0], Ac.shape[1]
    By = np.asarray(By, float).reshape(K, m)
    Cc = np.asarray(Cc, float).reshape(K, m)
    Dy = np.asarray(Dy, float).reshape(K)
    n = plant.n
    Ap = np.asarray(plant.A, float).reshape(n, n)
    Bp = np.asarray(plant.B, float).reshape(n, 1)
    Cp = np.asarray(plant.C, float).reshape(1, n)
    Dp = float(plant.D)
    with np.errstate(all="ignore"):
        g = 1.0 - Dy * Dp                                   # the algebraic loop's factor
        Ku_x = (Dy / g)[:, None, None] * Cp[None]           # u = Ku_x x + Ku_c xc + Ku_n n
        Ku_c = Cc[:, None, :] / g[:, None, None]
        Ku_n = Dy / g
        A = np.empty((K, n + m, n + m))
        A[:, :n, :n] = Ap[None] + Bp[None] @ Ku_x
        A[:, :n, n:] = Bp[None] @ Ku_c
        A[:, n:, :n] = By[:, :, None] @ (Cp[None] + Dp * Ku_x)
        A[:, n:, n:] = Ac + By[:, :, None] @ (Dp * Ku_c)
        # n enters the plant through u, the controller through y_m = y + n
        Bn = np.concatenate([Bp[None] * Ku_n[:, None, None], By[:, :, None] * (1.0 + Dp * Ku_n)[:, None, None]],
                            axis=1)
        Cu = np.concatenate([Ku_x, Ku_c], axis=2)
    h = h2_norms(A, Bn, Cu, Ku_n)
    return np.where(g > 0, h, np.inf)


def h2_norms(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray) -> np.ndarray:
    """H2 norms of a stack of discrete SISO systems (A, B, C, D): sqrt(D^2 + C P C^T), P the Lyapunov solution.

    The whole stack at once (:func:`_gramian_quadratic`, see the module docstring): Smith's doubling for the
    controllability and observability Gramians, the Schur test from the same iteration (the eigenvalues only
    where it is not conclusive), one correction of C P C^T by the Lyapunov residual, and scipy's bilinear
    solve for a row whose pole is too close to |z| = 1 for doubling. A row's value depends on that row
    alone, not on the rest of the stack: a loop scores the same alone and in a batch.

    Parameters
    ----------
    A : ndarray (K, n, n)
    B : ndarray (K, n, 1) or (K, n)
    C : ndarray (K, 1, n) or (K, n)
    D : ndarray (K,)

    Returns
    -------
    ndarray (K,)
        The norms (input unit to output unit per sqrt(sample)); inf where A is not Schur (an eigenvalue of
        modulus >= 1) or a matrix is not finite; |D| where n == 0.
    """
    A = np.asarray(A, float)
    K, n = A.shape[0], A.shape[1]
    B = np.asarray(B, float).reshape(K, n)
    C = np.asarray(C, float).reshape(K, n)
    D = np.asarray(D, float).reshape(K)
    out = np.full(K, math.inf)
    finite = (np.isfinite(D) & np.all(np.isfinite(A.reshape(K, n * n)), axis=1) & np.all(np.isfinite(B), axis=1)
              & np.all(np.isfinite(C), axis=1))
    if n == 0:
        out[finite] = np.abs(D[finite])
        return out
    rows = np.flatnonzero(finite)
    if rows.size == 0:
        return out
    v = _gramian_quadratic(A[rows], B[rows], C[rows])
    v = D[rows] * D[rows] + v                   # inf stays inf (not Schur)
    out[rows] = np.where(v >= 0, np.sqrt(np.abs(v)), math.inf)
    return out


# Smith's doubling leaves a row once its power has contracted, ||A^(2^j)||_F <= _CONTRACTED (then rho(A) < 1: Schur
# without its eigenvalues), and the last increments of both Gramians are below _DOUBLING_TOL of them (Frobenius
# norms). The residual correction then adds the series' next block exactly; what is left out after it is
# A_{j+2} P A_{j+2}^T with ||A_{j+2}||_F <= _CONTRACTED^4, below 1e-16 of P
_CONTRACTED = 1e-2
_DOUBLING_TOL = 1e-8
# a row whose power grows past this norm is not expected to be Schur (the engine's stable loops peak at ~1e10):
# its eigenvalues decide
_DIVERGED = 1e30
# 2^40 samples: a Schur row not converged by then has a pole within ~1e-10 of the unit circle (bilinear solve)
_MAX_DOUBLINGS = 40


def _sq_norms(X: np.ndarray) -> np.ndarray:
    """Squared Frobenius norm of each matrix of a stack (K, n, n)."""
    v = X.reshape(X.shape[0], 1, -1)
    return (v @ v.transpose(0, 2, 1)).reshape(-1)


def _gramian_quadratic(A: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """c P c^T per row of a stack, P = A P A^T + b b^T; inf where A is not Schur.

    Smith's doubling on the stack: P_0 = b b^T, Q_0 = c^T c, A_0 = A;
    P_{j+1} = P_j + A_j P_j A_j^T, Q_{j+1} = Q_j + A_j^T Q_j A_j, A_{j+1} = A_j A_j, so that after j steps
    P_j and Q_j are the first 2^j terms of the controllability and observability Gramians' series
    (c P_j c^T = b^T Q_j b = sum over k < 2^j of (c A^k b)^2). A row leaves the iteration (the stack is
    compacted) once its power has contracted (``_CONTRACTED``: then it is Schur) and both increments are small
    (``_DOUBLING_TOL``). A row whose power diverges (``_DIVERGED``) or goes non-finite, or that has not left
    after ``_MAX_DOUBLINGS`` steps, is judged by its eigenvalues (modulus >= 1: inf); a Schur one among them
    gets scipy's bilinear solve.

    The value returned is c P c^T + <Q, R>, R = A P A^T + b b^T - P the residual of the computed P. In exact
    arithmetic P - P_exact = -L^-1(R) (L(X) = X - A X A^T), so c (P - P_exact) c^T = -<Q_exact, R>: the sum
    is off by the product of the errors of P and Q, and it adds the series' next 2^j terms the doubling did
    not. That matters on the engine's closed loops: companion-form plant and controller realisations with
    poles near z = 1 have powers that grow by up to ~1e9 before they decay, and their rounding leaves c P c^T
    off by up to ~1e-5 relative (scipy's bilinear solve is off by as much, and on some loops entirely).
    R cancels to a tiny fraction of A P A^T, so it is formed in twice float64's precision
    (:func:`_lyapunov_residual`); then c P c^T is within ~1e-13 of the exact value typically, and at worst
    (5e-8 on the engine's loops) within what one rounding of A's entries moves the exact value by.

    Parameters
    ----------
    A : ndarray (K, n, n)
    b, c : ndarray (K, n)

    Returns
    -------
    ndarray (K,)
        c P c^T (output unit squared per input unit squared per sample); inf where A is not Schur.
    """
    K, n = b.shape
    P = b[:, :, None] * b[:, None, :]
    Q = c[:, :, None] * c[:, None, :]
    Aj = A.copy()
    live = np.arange(K)
    P_out, Q_out = np.empty_like(P), np.empty_like(Q)
    converged = np.zeros(K, bool)
    tol2, small2, big2 = _DOUBLING_TOL ** 2, _CONTRACTED ** 2, _DIVERGED ** 2
    with np.errstate(all="ignore"):                 # an unstable row may overflow before it leaves
        for _ in range(_MAX_DOUBLINGS):
            AjT = np.ascontiguousarray(Aj.transpose(0, 2, 1))
            dP = (Aj @ P) @ AjT
            dQ = (AjT @ Q) @ Aj
            P += dP
            Q += dQ
            nA = _sq_norms(Aj)
            if nA.min() > small2 and nA.max() <= big2:  # no row contracted, none diverged (nan fails <=)
                Aj = Aj @ Aj
                continue
            lost = ~(nA <= big2)
            done = nA <= small2
            if done.any():                          # the increments' test, on the rows that have contracted
                d = np.flatnonzero(done)
                nP, nQ = _sq_norms(P[d]), _sq_norms(Q[d])
                fin = np.isfinite(nP + nQ)
                done[d] = fin & (_sq_norms(dP[d]) <= tol2 * nP) & (_sq_norms(dQ[d]) <= tol2 * nQ)
                lost[d[~fin]] = True
            leave = done | lost
            if leave.any():
                idx = live[done]
                P_out[idx], Q_out[idx] = P[done], Q[done]
                converged[idx] = True
                keep = ~leave
                live, P, Q, Aj = live[keep], P[keep], Q[keep], Aj[keep]
                if live.size == 0:
                    break
            Aj = Aj @ Aj
    out = np.full(K, np.nan)
    doubt = np.flatnonzero(~converged)
    if doubt.size:
        schur = np.max(np.abs(np.linalg.eigvals(A[doubt])), axis=1) < 1.0
        out[doubt[~schur]] = math.inf
        for i in doubt[schur]:                      # diverged or not converged, yet Schur
            out[i] = _bilinear_quadratic(A[i], b[i], c[i])
    r = np.flatnonzero(converged)
    if r.size:
        P, Q, cr = P_out[r], Q_out[r], c[r]
        v = (cr[:, None, :] @ P @ cr[:, :, None]).reshape(-1)
        R = _lyapunov_residual(A[r], P, b[r])
        out[r] = v + (Q.reshape(r.size, 1, n * n) @ R.reshape(r.size, n * n, 1)).reshape(-1)
    return out


def _split(X: np.ndarray, axis: int) -> tuple:
    """X = H + L exactly, H on a grid 2^(e - 26) common along ``axis``, 2^e > the 1-norm of X along it.

    A product of two such H, the left one split along its rows (``axis=-1``) and the right one along its
    columns (``axis=-2``), has every partial sum below 2^53 grid steps: float64 forms it exactly, in any order.
    |L| <= 2^(e - 27).
    """
    ones = np.ones(X.shape[axis])
    norm1 = np.abs(X) @ ones if axis == -1 else ones @ np.abs(X)
    _, e = np.frexp(np.expand_dims(norm1, axis))
    sigma = np.ldexp(1.5, e + 26)                   # X + sigma stays in sigma's binade, whose ulp is 2^(e - 26)
    H = (X + sigma) - sigma
    return H, X - H


def _lyapunov_residual(A: np.ndarray, P: np.ndarray, b: np.ndarray) -> np.ndarray:
    """R = A P A^T + b b^T - P of a stack, to ~1e-21 of |A| |P| |A|^T (float64 alone leaves ~1e-16 of it).

    The products as hi + lo with hi exact (:func:`_split`): X Y = Xh Yh + (Xh Yl + Xl Y), the second term
    2^-26 of the first and rounded only to float64; u_hi - P by TwoSum and b b^T by Veltkamp's split exactly,
    so that the cancellation between A P A^T and P loses nothing.
    """
    Ah, Al = _split(A, -1)                          # rows of A: also the columns of A^T
    AhT = np.ascontiguousarray(Ah.transpose(0, 2, 1))
    AlT = np.ascontiguousarray(Al.transpose(0, 2, 1))
    Ph, Pl = _split(P, -2)
    m_hi = Ah @ Ph                                  # A P = m_hi + m_lo
    m_lo = Ah @ Pl + Al @ P
    Mh, Ml = _split(m_hi, -1)
    u_hi = Mh @ AhT                                 # A P A^T = u_hi + u_lo
    u_lo = Mh @ AlT + (Ml + m_lo) @ (AhT + AlT)
    d = u_hi - P                                    # TwoSum: d + e = u_hi - P exactly
    z = d - u_hi
    e = (u_hi - (d - z)) - (P + z)
    t = b * 134217729.0                             # Veltkamp: b = bh + bl, 26 bits each: bh bh^T, bh bl^T exact
    bh = t - (t - b)
    bl = b - bh
    p = bh[:, :, None] * bh[:, None, :]
    q = bh[:, :, None] * bl[:, None, :] + bl[:, :, None] * bh[:, None, :] + bl[:, :, None] * bl[:, None, :]
    return (d + p) + (e + q + u_lo)


def _bilinear_quadratic(A: np.ndarray, b: np.ndarray, c: np.ndarray) -> float:
    """c P c^T of one Schur system by scipy's Bartels-Stewart solve on the Cayley transform (``method="bilinear"``;
    the default "direct" Kronecker method loses digits and warns on loops with poles near z = 1)."""
    P = sla.solve_discrete_lyapunov(A, np.outer(b, b), method="bilinear")
    return float(c @ P @ c)


def noise_to_input_h2(plant: DiscreteSS, controller: DiscreteSS) -> float:
    """||C S||_2 of one loop: V of controller output per output unit of white measurement noise (per sample).

    Parameters
    ----------
    plant : DiscreteSS
        The plant's whole realisation (dead time as shift-register states).
    controller : DiscreteSS
        The linear controller (error-driven or two-input; for an MPC its unconstrained law).

    Returns
    -------
    float
        The norm; times the noise's standard deviation (output unit) it is the rms voltage, V. inf for an
        unstable loop.
    """
    B2, D2 = two_input(controller)
    m = controller.n
    return float(loop_noise_h2(plant, np.asarray(controller.A, float).reshape(1, m, m), B2[:, 1].reshape(1, m),
                               np.asarray(controller.C, float).reshape(1, m), np.array([D2[1]]))[0])
