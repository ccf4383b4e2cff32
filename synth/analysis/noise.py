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

    Parameters
    ----------
    A : ndarray (K, n, n)
    B : ndarray (K, n, 1) or (K, n)
    C : ndarray (K, 1, n) or (K, n)
    D : ndarray (K,)

    Returns
    -------
    ndarray (K,)
        The norms (input unit to output unit per sqrt(sample)); inf where A is not Schur or not finite.
    """
    A = np.asarray(A, float)
    K, n = A.shape[0], A.shape[1]
    B = np.asarray(B, float).reshape(K, n)
    C = np.asarray(C, float).reshape(K, n)
    D = np.asarray(D, float).reshape(K)
    out = np.full(K, math.inf)
    for i in range(K):
        if not (np.all(np.isfinite(A[i])) and np.all(np.isfinite(B[i])) and np.all(np.isfinite(C[i]))
                and math.isfinite(D[i])):
            continue
        if n == 0:
            out[i] = abs(D[i])
            continue
        if np.max(np.abs(np.linalg.eigvals(A[i]))) >= 1.0:
            continue
        # bilinear: Bartels-Stewart on the Cayley transform; the default "direct" (Kronecker) method loses digits
        # and warns on loops with poles near z = 1 (integrator, slow strip modes)
        P = sla.solve_discrete_lyapunov(A[i], np.outer(B[i], B[i]), method="bilinear")
        v = D[i] * D[i] + float(C[i] @ P @ C[i])
        out[i] = math.sqrt(v) if v >= 0 else math.inf
    return out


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
