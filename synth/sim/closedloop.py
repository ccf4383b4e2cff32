"""Discrete closed-loop simulation with true saturation, back-calculation, feedthrough and input dead time.

The loop, per sample k (all signals at the plant's sample time; README "One sample of the
closed loop"):

    l     = load_k                                 load at the plant's input, V (0 without load events)
    v     = u_{k-N} + l                            what reaches the plant: the input N samples ago, plus the load
    y0    = C x + D l (+ D u_{k-N} when N > 0)     plant output before the feedthrough of u_k
    ym    = y0 (+ D sat(u_cmd) when N = 0) + d + n  what the sensor reads
    u_cmd = Cc xc + Dr r + Dy ym                   solved exactly (algebraic loop, N = 0 only)
    u     = sat(u_cmd)                             voltage actually applied
    y     = y0 (+ D u when N = 0) + d              noise-free output (with output disturbance d)
    xc'   = Ac xc + Br r + By ym + Baw (u - u_cmd) back-calculation enters through Baw
    x'    = A x + B v                              (N = 0: v = u + l, the plant's input is this sample's)

**Load.** A load disturbance is a voltage at the plant's input, added to the applied voltage
after the saturation and after any dead time (no controller computes it, so neither a
computation delay nor the model's input delay defers it): the plant receives u_{k-N} + l_k.

**Dead time.** A plant with N samples of input dead time, G(z) = G0(z) z^-N, is simulated
as its undelayed realisation (A, B, C, D) of G0 fed from a delay line: a ring buffer of the
last N applied voltages, initialised with the rest input (0 V: every run starts at rest), so
the plant's input at sample k is u_{k-N} and a sample costs O(n0 + m) work whatever N is.
:func:`tf_to_ss` realises num/den as before (N of the states a shift register: what the
closed-loop matrices, margins, LQR and MPC designs read) and recognises the factor z^-N
(den's trailing exact zeros, which is how a plant file's ``input_delay`` enters the model,
:func:`synth.plant.library.delayed`); it attaches the delay-line form
(:attr:`DiscreteSS.delay_form`), which every simulator uses. Both forms give the same
input-output map; for a strictly proper G0 the same arithmetic to the bit (the shift
register only adds exact zeros to the sums), so a trajectory does not depend on which one
ran.

A controller is either error-driven (``B`` a vector, ``D`` a scalar: input r - ym) or
two-input (``B`` of shape (m, 2), ``D`` of length 2: inputs r and ym), which covers
observer-based designs such as the integrator-augmented LQR.

The algebraic loop of a plant with direct feedthrough (eap-position) is solved in
closed form: u_cmd = v - Dy D sat(u_cmd) with v the rest, and f(u) = u + g sat(u),
g = -Dy D, is monotone when 1 + g > 0, so u = sat(v / (1 + g)) exactly. With dead time
there is no algebraic loop: the feedthrough acts on u_{k-N}, known before u_k.

The kernel is compiled with numba and runs a batch of loops at once; plants of
different order are zero-padded, which leaves their responses unchanged, and each loop has
its own N.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numba
import numpy as np

__all__ = ["DiscreteSS", "Trajectory", "simulate", "simulate_batch", "run_loops", "tf_to_ss", "pad_ss", "two_input",
           "closed_loop_matrices", "at_limit", "AT_LIMIT_TOL_V", "delay_line_form", "delay_factor"]


@dataclass(frozen=True)
class DiscreteSS:
    """Discrete SISO state-space model (A, B, C, D) as float arrays.

    Attributes
    ----------
    A, B, C, D : ndarray, float
        The whole model: x' = A x + B u, y = C x + D u (input V, output in the model's unit).
    delay_form : tuple of (DiscreteSS, int) or None
        The same model as N samples of input dead time ahead of an undelayed realisation
        ``(G0, N)``: x0' = A0 x0 + B0 u_{k-N}, y = C0 x0 + D0 u_{k-N}. Set by :func:`tf_to_ss`
        for a transfer function with a factor z^-N; the simulators run this form (a delay
        line instead of N shift-register states). Not part of equality.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: float
    delay_form: tuple | None = field(default=None, compare=False, repr=False)

    @property
    def n(self) -> int:
        return self.A.shape[0]


def delay_line_form(ss: DiscreteSS) -> tuple[DiscreteSS, int]:
    """``(G0, N)``: the undelayed realisation a simulator runs and the samples of input dead time ahead of it.

    ``(ss, 0)`` for a model without a recognised delay (then ``ss`` itself is simulated, its
    states including any shift register).
    """
    return ss.delay_form if ss.delay_form is not None else (ss, 0)


def delay_factor(num, den) -> int:
    """Samples N of the factor z^-N of num(z)/den(z): den's trailing exact zeros, at most the relative degree.

    A plant file's ``input_delay`` appends exactly N zeros to den
    (:func:`synth.plant.library.delayed`), so den[:-N] is the published denominator. The cap
    keeps num/den[:-N] proper; a published pole at z = 0 is a sample of dead time as well
    (the same transfer function): splitting it off changes no number when what remains is
    strictly proper, and none beyond rounding when it has feedthrough.
    """
    num = np.trim_zeros(np.atleast_1d(np.asarray(num, float)), "f")
    den = np.trim_zeros(np.atleast_1d(np.asarray(den, float)), "f")
    if den.size < 2 or num.size == 0 or not np.any(num != 0):
        return 0
    trailing = den.size - np.trim_zeros(den, "b").size
    return int(max(0, min(trailing, (den.size - 1) - (num.size - 1))))


AT_LIMIT_TOL_V = 1e-9  # a voltage this close to a limit counts as at it (a QP's solution lands within its tolerance)


def at_limit(u, u_min: float, u_max: float):
    """Samples at which the applied voltage ``u`` (V) sits at a limit (within AT_LIMIT_TOL_V)."""
    u = np.asarray(u, float)
    return (u <= u_min + AT_LIMIT_TOL_V) | (u >= u_max - AT_LIMIT_TOL_V)


def tf_to_ss(num, den, input_delay: int | None = None) -> DiscreteSS:
    """Controllable canonical realisation of num(z)/den(z) (descending powers), exact for proper models.

    Parameters
    ----------
    num, den : array_like
        Transfer function, descending powers of z (V in, output unit out for a plant).
    input_delay : int, optional
        Samples N of a factor z^-N to carry as a delay line (:attr:`DiscreteSS.delay_form`):
        den must end in N zeros. Default: recognised (:func:`delay_factor`); 0: none, every
        state in the realisation.

    Returns
    -------
    DiscreteSS
        The realisation of num/den (with N > 0, N of its states a shift register) and, with
        N > 0, its delay-line form: the realisation of num/den[:-N] and N.
    """
    N = delay_factor(num, den) if input_delay is None else int(input_delay)
    full = _canonical(num, den)
    if N <= 0:
        return full
    d = np.trim_zeros(np.atleast_1d(np.asarray(den, float)), "f")
    if N > delay_factor(num, den):
        raise ValueError(f"num/den has no factor z^-{N} that leaves a proper transfer function")
    return DiscreteSS(full.A, full.B, full.C, full.D, (_canonical(num, d[:-N]), N))


def _canonical(num, den) -> DiscreteSS:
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
        return DiscreteSS(np.zeros((0, 0)), np.zeros(0), np.zeros(0), float(D))
    A = np.zeros((n, n))
    A[0, :] = -den[1:]
    if n > 1:
        A[1:, :-1] = np.eye(n - 1)
    B = np.zeros(n)
    B[0] = 1.0
    C = b[1:] - D * den[1:]
    return DiscreteSS(A, B, C, float(D))


def pad_ss(ss: DiscreteSS, n: int) -> DiscreteSS:
    """Zero-pad a model to ``n`` states (extra states are unreachable and unobserved)."""
    if ss.n == n:
        return ss
    A = np.zeros((n, n))
    A[: ss.n, : ss.n] = ss.A
    B = np.zeros(n)
    B[: ss.n] = ss.B
    C = np.zeros(n)
    C[: ss.n] = ss.C
    return DiscreteSS(A, B, C, ss.D)


@dataclass(frozen=True)
class Trajectory:
    """One closed-loop run. Times in s; r, y in the plant's output unit; u in V."""

    t: np.ndarray
    r: np.ndarray
    y: np.ndarray
    u: np.ndarray
    u_cmd: np.ndarray


def two_input(ss: DiscreteSS) -> tuple[np.ndarray, np.ndarray]:
    """(B2, D2) of a controller with inputs (r, ym); an error-driven controller gets B2 = [B, -B]."""
    B = np.asarray(ss.B, float)
    D = np.atleast_1d(np.asarray(ss.D, float))
    if B.ndim == 1 or (B.ndim == 2 and B.shape[1] == 1 and D.size == 1):
        b = B.reshape(-1)
        return np.column_stack([b, -b]), np.array([D[0], -D[0]])
    return B.reshape(B.shape[0], 2), D.reshape(2)


@numba.njit(cache=True, fastmath=False)
def _one_loop(A, B, C, D, nd, Ac, Br, By, Cc, Dr, Dy, Baw, r, d, noise, ld, umin, umax, y_out, u_out, uc_out):
    """One closed loop of the module docstring (1-D signals; every state starts at zero, the delay line at 0 V).

    ``nd`` samples of input dead time: ``line`` holds u_{k-nd} .. u_{k-1}, its slot ``j``
    the oldest, u_{k-nd}, which this sample feeds the plant and then overwrites with u_k.
    """
    n = A.shape[0]
    m = Ac.shape[0]
    N = r.shape[0]
    x = np.zeros(n)
    xn = np.zeros(n)
    xc = np.zeros(m)
    xcn = np.zeros(m)
    line = np.zeros(max(nd, 1))
    j = 0
    # with dead time the feedthrough acts on u_{k-nd}, known before u_k: no algebraic loop
    g = -Dy * D if nd == 0 else 0.0
    for k in range(N):
        y0 = 0.0
        for i in range(n):
            y0 += C[i] * x[i]
        ud = 0.0
        if nd > 0:
            ud = line[j]
            if D != 0.0:
                y0 += D * ud
        lk = ld[k]
        if lk != 0.0 and D != 0.0:
            y0 += D * lk
        v = 0.0
        for i in range(m):
            v += Cc[i] * xc[i]
        v += Dr * r[k] + Dy * (y0 + d[k] + noise[k])
        if nd == 0:
            u = v / (1.0 + g)
        else:
            u = v
        if u > umax:
            u = umax
        elif u < umin:
            u = umin
        if nd == 0:
            uc = v - g * u
            y = y0 + D * u + d[k]
        else:
            uc = v
            y = y0 + d[k]
            line[j] = u
            j += 1
            if j == nd:
                j = 0
        ym = y + noise[k]
        for i in range(m):
            s = Br[i] * r[k] + By[i] * ym + Baw[i] * (u - uc)
            for jj in range(m):
                s += Ac[i, jj] * xc[jj]
            xcn[i] = s
        up = (u if nd == 0 else ud) + lk  # what the plant receives this sample: the load after the saturation
        for i in range(n):
            s = B[i] * up
            for jj in range(n):
                s += A[i, jj] * x[jj]
            xn[i] = s
        for i in range(m):
            xc[i] = xcn[i]
        for i in range(n):
            x[i] = xn[i]
        y_out[k] = y
        u_out[k] = u
        uc_out[k] = uc


@numba.njit(cache=True, parallel=True)
def _kernel(A, B, C, D, ND, Ac, Br, By, Cc, Dr, Dy, Baw, r, d, noise, ld, umin, umax, y_out, u_out, uc_out):
    """Every loop of a batch (loop index first), in parallel; ``r``, ``d``, ``noise``, ``ld`` have one row per loop
    or one."""
    nb = A.shape[0]
    rs = 1 if r.shape[0] > 1 else 0
    ds = 1 if d.shape[0] > 1 else 0
    ws = 1 if noise.shape[0] > 1 else 0
    ls = 1 if ld.shape[0] > 1 else 0
    for bi in numba.prange(nb):
        b = np.int64(bi)
        _one_loop(A[b], B[b], C[b], D[b], ND[b], Ac[b], Br[b], By[b], Cc[b], Dr[b], Dy[b], Baw[b], r[b * rs], d[b * ds],
                  noise[b * ws], ld[b * ls], umin[b], umax[b], y_out[b], u_out[b], uc_out[b])


def run_loops(A, B, C, D, Ac, Br, By, Cc, Dr, Dy, Baw, r, d, noise, umin, umax, delay=None, load=None):
    """Run the kernel on stacked arrays (loop index first); returns y, u, u_cmd of shape (loops, N).

    The low-level entry of :func:`simulate_batch` for callers that already hold stacked
    matrices (the batch evaluator): plants (A, B, C, D) in their undelayed realisation,
    controllers (Ac, Br, By, Cc, Dr, Dy, Baw), signals r, d, noise of shape (1, N) or
    (loops, N), limits umin, umax per loop (V), and ``delay``: samples of input dead time
    per loop (the delay line of the module docstring; default none), ``load``: the voltage at the plant's
    input, shape (1, N) or (loops, N) (default none).
    """
    nb = A.shape[0]
    N = r.shape[1]
    y = np.empty((nb, N))
    u = np.empty((nb, N))
    uc = np.empty((nb, N))
    nd = np.zeros(nb, np.int64) if delay is None else np.ascontiguousarray(np.broadcast_to(
        np.asarray(delay, np.int64), (nb,)))
    if np.any(nd < 0):
        raise ValueError("input delays are whole samples >= 0")
    ld = np.zeros((1, N)) if load is None else np.ascontiguousarray(np.atleast_2d(np.asarray(load, float)))
    _kernel(A, B, C, D, nd, Ac, Br, By, Cc, Dr, Dy, Baw, r, d, noise, ld, umin, umax, y, u, uc)
    return y, u, uc


def simulate_batch(plants, controllers, r, *, u_limits=(-np.inf, np.inf), disturbance=None, noise=None,
                   anti_windup=None, load=None):
    """Simulate a batch of closed loops sample by sample.

    Parameters
    ----------
    plants : list of DiscreteSS
        Discrete plant models (V in, output unit out), all at the same sample time; a model
        with a delay-line form (:attr:`DiscreteSS.delay_form`) runs as that form.
    controllers : list of DiscreteSS or DiscreteSS
        Controllers, one per plant or one for all: error-driven (input r - ym) or
        two-input (inputs r, ym; ``B`` of shape (m, 2), ``D`` of length 2).
    r : ndarray, shape (N,) or (batch, N)
        Reference, output unit.
    u_limits : tuple of float or ndarray
        Actuator saturation (u_min, u_max), V; per loop if arrays.
    disturbance, noise : ndarray, optional
        Output disturbance and measurement noise, shape (N,) or (batch, N).
    anti_windup : ndarray, optional
        Back-calculation injection vectors Baw, shape (m,) or (batch, m).
    load : ndarray, optional
        Load at the plant's input, V, shape (N,) or (batch, N): added to the applied voltage.

    Returns
    -------
    y, u, u_cmd : ndarray, shape (batch, N)
        Noise-free output, applied voltage and commanded (pre-saturation) voltage.
    """
    if isinstance(controllers, DiscreteSS):
        controllers = [controllers] * len(plants)
    nb = len(plants)
    if len(controllers) != nb:
        raise ValueError("one controller per plant (or a single controller) is expected")
    forms = [delay_line_form(p) for p in plants]
    delays = np.array([nd for _, nd in forms], np.int64)
    plants = [p for p, _ in forms]
    n = max(1, max(p.n for p in plants))
    m = max(1, max(c.n for c in controllers))
    P = [pad_ss(p, n) if p.n else pad_ss(DiscreteSS(np.zeros((1, 1)), np.zeros(1), np.zeros(1), p.D), n) for p in plants]
    K = []
    for c in controllers:
        B2, D2 = two_input(c)
        if c.n == 0:
            c2 = DiscreteSS(np.zeros((1, 1)), np.zeros((1, 2)), np.zeros(1), D2)
        else:
            c2 = DiscreteSS(np.asarray(c.A, float), B2, np.asarray(c.C, float), D2)
        if c2.n < m:
            A_ = np.zeros((m, m)); A_[: c2.n, : c2.n] = c2.A
            B_ = np.zeros((m, 2)); B_[: c2.n] = c2.B
            C_ = np.zeros(m); C_[: c2.n] = c2.C
            c2 = DiscreteSS(A_, B_, C_, D2)
        K.append(c2)
    A = np.ascontiguousarray(np.stack([p.A for p in P]))
    B = np.ascontiguousarray(np.stack([p.B for p in P]))
    C = np.ascontiguousarray(np.stack([p.C for p in P]))
    D = np.array([p.D for p in P], float)
    Ac = np.ascontiguousarray(np.stack([c.A for c in K]))
    Br = np.ascontiguousarray(np.stack([c.B[:, 0] for c in K]))
    By = np.ascontiguousarray(np.stack([c.B[:, 1] for c in K]))
    Cc = np.ascontiguousarray(np.stack([c.C for c in K]))
    Dr = np.array([c.D[0] for c in K], float)
    Dy = np.array([c.D[1] for c in K], float)
    if np.any((1.0 - Dy * D <= 0) & (delays == 0)):
        raise ValueError("the loop is ill-posed: 1 - Dy*D <= 0 for the controller and plant feedthroughs")
    r = np.ascontiguousarray(np.atleast_2d(np.asarray(r, float)))
    N = r.shape[1]
    if r.shape[0] not in (1, nb):
        raise ValueError("one reference per loop, or one for all")

    def rows(v):
        if v is None:
            return np.zeros((1, N))
        v = np.ascontiguousarray(np.atleast_2d(np.asarray(v, float)))
        if v.shape[1] != N or v.shape[0] not in (1, nb):
            raise ValueError("disturbance and noise need the reference's length, one row per loop or one for all")
        return v
    d = rows(disturbance)
    w = rows(noise)
    aw = np.zeros((nb, m))
    if anti_windup is not None:
        a = np.atleast_2d(np.asarray(anti_windup, float))
        aw[:, : a.shape[1]] = a
    umin = np.broadcast_to(np.asarray(u_limits[0], float), (nb,)).copy()
    umax = np.broadcast_to(np.asarray(u_limits[1], float), (nb,)).copy()
    if np.any(umin >= umax):
        raise ValueError("actuator limits must satisfy u_min < u_max")
    return run_loops(A, B, C, D, Ac, Br, By, Cc, Dr, Dy, aw, r, d, w, umin, umax, delays,
                     None if load is None else rows(load))


def simulate(plant: DiscreteSS, controller: DiscreteSS, t: np.ndarray, r: np.ndarray, *,
             u_limits=(-np.inf, np.inf), disturbance=None, noise=None, anti_windup=None, load=None) -> Trajectory:
    """Simulate one closed loop; see :func:`simulate_batch` for the arguments."""
    y, u, uc = simulate_batch([plant], [controller], r, u_limits=u_limits, disturbance=disturbance,
                              noise=noise, anti_windup=None if anti_windup is None else [anti_windup], load=load)
    return Trajectory(np.asarray(t, float), np.asarray(r, float), y[0], u[0], uc[0])


def closed_loop_matrices(plant: DiscreteSS, controller: DiscreteSS):
    """Linear closed loop (no saturation) from r to (y, u): matrices (A, B, Cy, Dy, Cu, Du).

    States are [plant x; controller xc], the plant's whole realisation (a delay's shift
    register included: its N states are closed-loop states like any other). Used for
    internal stability (all modes, observer included) and the exact DC gain from r to y.
    """
    B2, D2 = two_input(controller)
    Dr, Dyc = D2
    n, m = plant.n, controller.n
    Cp = np.asarray(plant.C, float).reshape(1, n)
    Bp = np.asarray(plant.B, float).reshape(n, 1)
    Ac = np.asarray(controller.A, float).reshape(m, m)
    Cc = np.asarray(controller.C, float).reshape(1, m)
    g = 1.0 - Dyc * plant.D
    # u = (Cc xc + Dr r + Dyc Cp x) / g ; y = Cp x + D u
    Ku_x = Dyc * Cp / g
    Ku_c = Cc / g
    Ku_r = Dr / g
    A = np.block([[np.asarray(plant.A, float).reshape(n, n) + Bp @ Ku_x, Bp @ Ku_c],
                  [B2[:, 1:2] @ (Cp + plant.D * Ku_x), Ac + B2[:, 1:2] @ (plant.D * Ku_c)]])
    B = np.vstack([Bp * Ku_r, B2[:, 0:1] + B2[:, 1:2] * plant.D * Ku_r])
    Cy = np.hstack([Cp + plant.D * Ku_x, plant.D * Ku_c])
    Dyr = plant.D * Ku_r
    Cu = np.hstack([Ku_x, Ku_c])
    return A, B, Cy, float(Dyr), Cu, float(Ku_r)
