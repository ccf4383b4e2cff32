"""Discrete closed-loop simulation with true saturation, back-calculation and feedthrough.

The loop, per sample k (all signals at the plant's sample time):

    y0    = C x                                   plant output before feedthrough
    u_cmd = Cc xc + Dc (r - d - n - y0 - D sat(u_cmd))   solved exactly (algebraic loop)
    u     = sat(u_cmd)                             voltage actually applied
    y     = y0 + D u + d                           noise-free output (with output disturbance d)
    xc'   = Ac xc + Bc (r - y - n) + Baw (u - u_cmd)   back-calculation enters through Baw
    x'    = A x + B u

The algebraic loop of a plant with direct feedthrough (eap-position) is solved in
closed form: f(u) = u + Dc D sat(u) is monotone when 1 + Dc D > 0, so the
unsaturated solution is tried first and the saturated branch otherwise.

The kernel is compiled with numba and runs a batch of loops at once; plants of
different order are zero-padded, which leaves their responses unchanged.
"""
from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

__all__ = ["StateSpace", "Trajectory", "simulate", "simulate_batch", "tf_to_ss", "pad_ss"]


@dataclass(frozen=True)
class StateSpace:
    """Discrete SISO state-space model (A, B, C, D) as float arrays."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: float

    @property
    def n(self) -> int:
        return self.A.shape[0]


def tf_to_ss(num, den) -> StateSpace:
    """Controllable canonical realisation of num(z)/den(z) (descending powers), exact for proper models."""
    num = np.trim_zeros(np.atleast_1d(np.asarray(num, float)), "f")
    den = np.trim_zeros(np.atleast_1d(np.asarray(den, float)), "f")
    if num.size == 0:
        num = np.zeros(1)
    if num.size > den.size:
        raise ValueError("improper transfer function: numerator degree exceeds denominator degree")
    a0 = den[0]
    den = den / a0
    num = num / a0
    n = den.size - 1
    b = np.zeros(n + 1)
    b[n + 1 - num.size:] = num
    D = b[0]
    if n == 0:
        return StateSpace(np.zeros((0, 0)), np.zeros(0), np.zeros(0), float(D))
    A = np.zeros((n, n))
    A[0, :] = -den[1:]
    if n > 1:
        A[1:, :-1] = np.eye(n - 1)
    B = np.zeros(n)
    B[0] = 1.0
    C = b[1:] - D * den[1:]
    return StateSpace(A, B, C, float(D))


def pad_ss(ss: StateSpace, n: int) -> StateSpace:
    """Zero-pad a model to ``n`` states (extra states are unreachable and unobserved)."""
    if ss.n == n:
        return ss
    A = np.zeros((n, n))
    A[: ss.n, : ss.n] = ss.A
    B = np.zeros(n)
    B[: ss.n] = ss.B
    C = np.zeros(n)
    C[: ss.n] = ss.C
    return StateSpace(A, B, C, ss.D)


@dataclass(frozen=True)
class Trajectory:
    """One closed-loop run. Times in s; r, y in the plant's output unit; u in V."""

    t: np.ndarray
    r: np.ndarray
    y: np.ndarray
    u: np.ndarray
    u_cmd: np.ndarray


@numba.njit(cache=True, fastmath=False)
def _kernel(A, B, C, D, Ac, Bc, Cc, Dc, Baw, r, d, noise, umin, umax, y_out, u_out, uc_out):
    nb = A.shape[0]
    n = A.shape[1]
    m = Ac.shape[1]
    N = r.shape[1]
    x = np.zeros(n)
    xn = np.zeros(n)
    xc = np.zeros(m)
    xcn = np.zeros(m)
    for b in range(nb):
        for i in range(n):
            x[i] = 0.0
        for i in range(m):
            xc[i] = 0.0
        g = Dc[b] * D[b]
        for k in range(N):
            y0 = 0.0
            for i in range(n):
                y0 += C[b, i] * x[i]
            v = 0.0
            for i in range(m):
                v += Cc[b, i] * xc[i]
            v += Dc[b] * (r[b, k] - d[b, k] - noise[b, k] - y0)
            uc = v / (1.0 + g)
            if uc > umax[b]:
                u = umax[b]
                uc = v - g * u
            elif uc < umin[b]:
                u = umin[b]
                uc = v - g * u
            else:
                u = uc
            y = y0 + D[b] * u + d[b, k]
            e = r[b, k] - y - noise[b, k]
            for i in range(m):
                s = Bc[b, i] * e + Baw[b, i] * (u - uc)
                for j in range(m):
                    s += Ac[b, i, j] * xc[j]
                xcn[i] = s
            for i in range(n):
                s = B[b, i] * u
                for j in range(n):
                    s += A[b, i, j] * x[j]
                xn[i] = s
            for i in range(m):
                xc[i] = xcn[i]
            for i in range(n):
                x[i] = xn[i]
            y_out[b, k] = y
            u_out[b, k] = u
            uc_out[b, k] = uc


def simulate_batch(plants, controllers, r, *, u_limits=(-np.inf, np.inf), disturbance=None, noise=None,
                   anti_windup=None):
    """Simulate a batch of closed loops sample by sample.

    Parameters
    ----------
    plants : list of StateSpace
        Discrete plant models (V in, output unit out), all at the same sample time.
    controllers : list of StateSpace or StateSpace
        Error-to-voltage controllers, one per plant or one for all.
    r : ndarray, shape (N,) or (batch, N)
        Reference, output unit.
    u_limits : tuple of float or ndarray
        Actuator saturation (u_min, u_max), V; per loop if arrays.
    disturbance, noise : ndarray, optional
        Output disturbance and measurement noise, shape (N,) or (batch, N).
    anti_windup : ndarray, optional
        Back-calculation injection vectors Baw, shape (m,) or (batch, m).

    Returns
    -------
    y, u, u_cmd : ndarray, shape (batch, N)
        Noise-free output, applied voltage and commanded (pre-saturation) voltage.
    """
    if isinstance(controllers, StateSpace):
        controllers = [controllers] * len(plants)
    nb = len(plants)
    if len(controllers) != nb:
        raise ValueError("one controller per plant (or a single controller) is expected")
    n = max(1, max(p.n for p in plants))
    m = max(1, max(c.n for c in controllers))
    P = [pad_ss(p, n) if p.n else pad_ss(StateSpace(np.zeros((1, 1)), np.zeros(1), np.zeros(1), p.D), n) for p in plants]
    K = [pad_ss(c, m) if c.n else pad_ss(StateSpace(np.zeros((1, 1)), np.zeros(1), np.zeros(1), c.D), m) for c in controllers]
    A = np.ascontiguousarray(np.stack([p.A for p in P]))
    B = np.ascontiguousarray(np.stack([p.B for p in P]))
    C = np.ascontiguousarray(np.stack([p.C for p in P]))
    D = np.array([p.D for p in P], float)
    Ac = np.ascontiguousarray(np.stack([c.A for c in K]))
    Bc = np.ascontiguousarray(np.stack([c.B for c in K]))
    Cc = np.ascontiguousarray(np.stack([c.C for c in K]))
    Dc = np.array([c.D for c in K], float)
    if np.any(1.0 + Dc * D <= 0):
        raise ValueError("the loop is ill-posed: 1 + Dc*D <= 0 for the controller and plant feedthroughs")
    r = np.atleast_2d(np.asarray(r, float))
    N = r.shape[1]
    r = np.ascontiguousarray(np.broadcast_to(r, (nb, N)))
    d = np.zeros((nb, N)) if disturbance is None else np.ascontiguousarray(np.broadcast_to(np.atleast_2d(disturbance), (nb, N)), float)
    w = np.zeros((nb, N)) if noise is None else np.ascontiguousarray(np.broadcast_to(np.atleast_2d(noise), (nb, N)), float)
    aw = np.zeros((nb, m))
    if anti_windup is not None:
        a = np.atleast_2d(np.asarray(anti_windup, float))
        aw[:, : a.shape[1]] = a
    umin = np.broadcast_to(np.asarray(u_limits[0], float), (nb,)).copy()
    umax = np.broadcast_to(np.asarray(u_limits[1], float), (nb,)).copy()
    if np.any(umin >= umax):
        raise ValueError("actuator limits must satisfy u_min < u_max")
    y = np.empty((nb, N))
    u = np.empty((nb, N))
    uc = np.empty((nb, N))
    _kernel(A, B, C, D, Ac, Bc, Cc, Dc, aw, r, d, w, umin, umax, y, u, uc)
    return y, u, uc


def simulate(plant: StateSpace, controller: StateSpace, t: np.ndarray, r: np.ndarray, *,
             u_limits=(-np.inf, np.inf), disturbance=None, noise=None, anti_windup=None) -> Trajectory:
    """Simulate one closed loop; see :func:`simulate_batch` for the arguments."""
    y, u, uc = simulate_batch([plant], [controller], r, u_limits=u_limits, disturbance=disturbance,
                              noise=noise, anti_windup=None if anti_windup is None else [anti_windup])
    return Trajectory(np.asarray(t, float), np.asarray(r, float), y[0], u[0], uc[0])
