"""One sample of the closed loop, written once in plain Python (the kernel is its compiled twin).

The definition (every simulator follows it; :mod:`synth.sim.closedloop`'s docstring has it
with the algebraic loop of plant feedthrough):

    l     = load_k                                load at the plant's input, V (0 without load events)
    y0    = C x + D l                             plant output before feedthrough
    y_m   = y0 + D u + d + n                      what the sensor reads
    u_cmd = Cc xc + Dr r + Dy y_m                 the controller's (pre-saturation) output
    u     = sat(u_cmd)                            the applied voltage
    xc'   = Ac xc + Br r + By y_m + Baw (u - u_cmd)   back-calculation through Baw
    x'    = A x + B (u + l)

A plant with N samples of input dead time is its undelayed realisation (A, B, C, D) fed
from a delay line of the last N applied voltages (at rest: the rest input, 0 V): its input
is u_{k-N}, so ``x' = A x + B (u_{k-N} + l)`` and y0 = C x + D u_{k-N} + D l (no algebraic loop then):
the load acts after the delay line (no controller computes it).

:func:`controller_step` is the controller's part for a strictly proper plant (y_m known
before u), :class:`PlantSampler` the plant's part (its delay line a :class:`DelayLine`): the
gripper's two-mode loop and the sample-by-sample runner (:class:`LinearRunner`, the MPC) use
them, and the numba kernel computes the same arithmetic in the same order, so they give the
same trajectory (tests/sim/test_sample.py pins it, with and without dead time).

**Loop controllers.** A controller run sample by sample is an object with ``reset()`` (at
rest, as verified), ``step(r, y_m) -> u_cmd`` (V; the loop applies sat(u_cmd) with the
limits the controller was built for) and ``start_at(r, y_m, u)``: take over a running loop
at the applied voltage u (V), the state of :func:`bumpless_state` (a switch between two
controllers, the gripper sequence's). :class:`LinearRunner` is the linear one (PID, LQR);
:class:`synth.families.mpc.MPCController` the MPC's QP law.
"""
from __future__ import annotations

import numpy as np

from .closedloop import DiscreteSS, delay_line_form, two_input

__all__ = ["controller_step", "LinearRunner", "PlantSampler", "DelayLine", "bumpless_state"]


class DelayLine:
    """N samples of dead time at a plant's input: a ring buffer of the last N voltages (V).

    Parameters
    ----------
    N : int
        Samples of dead time (0: none, the input passes through).

    Notes
    -----
    Per sample: :meth:`peek` is u_{k-N} (what reaches the plant this sample), :meth:`push`
    stores u_k and returns u_{k-N}. At rest every slot holds the rest input, 0 V.
    """

    def __init__(self, N: int):
        self.N = int(N)
        self.reset()

    def reset(self) -> None:
        """At rest: every slot holding the rest input (0 V)."""
        self.line = np.zeros(self.N)
        self.j = 0

    def peek(self) -> float:
        """u_{k-N} (V): the voltage that reaches the plant at this sample (N = 0: not defined, 0)."""
        return float(self.line[self.j]) if self.N else 0.0

    def push(self, u: float) -> float:
        """Store u_k (V) and return u_{k-N}, what reaches the plant (N = 0: u_k itself)."""
        if not self.N:
            return u
        v = float(self.line[self.j])
        self.line[self.j] = u
        self.j = (self.j + 1) % self.N
        return v


class PlantSampler:
    """The plant's part of one sample, its delay line included (the module docstring's definition).

    Parameters
    ----------
    plant : DiscreteSS
        The plant (V in); a model with a delay-line form (:attr:`DiscreteSS.delay_form`) runs
        as that form, x' = A x + B u_{k-N}.

    Notes
    -----
    Per sample: :meth:`output` (y0, before this sample's input), then :meth:`advance` with
    the applied voltage u_k. The delay line (:class:`DelayLine`) holds the last N applied
    voltages; the slot read this sample holds u_{k-N} and takes u_k.
    """

    def __init__(self, plant: DiscreteSS):
        G, N = delay_line_form(plant)
        self.A = np.asarray(G.A, float).reshape(G.n, G.n)
        self.B = np.asarray(G.B, float).reshape(G.n)
        self.C = np.asarray(G.C, float).reshape(G.n)
        self.D = float(G.D)
        self.delay = DelayLine(N)
        self.N = self.delay.N
        self.reset()

    def reset(self) -> None:
        """At rest: every state zero, the delay line holding the rest input (0 V)."""
        self.x = np.zeros(self.A.shape[0])
        self.delay.reset()

    def output(self, load: float = 0.0) -> float:
        """y0 = C x (+ D u_{k-N} with dead time) + D l: the output before this sample's input, output unit.

        ``load`` is this sample's load at the plant's input, V.
        """
        y = float(self.C @ self.x) if self.x.size else 0.0
        if self.N and self.D != 0.0:
            y += self.D * self.delay.peek()
        if load != 0.0 and self.D != 0.0:
            y += self.D * load
        return y

    def advance(self, u: float, load: float = 0.0) -> None:
        """Apply u_k (V): x' = A x + B (u_{k-N} + l) (N = 0: B (u_k + l)); u_k enters the delay line, l does not."""
        v = self.delay.push(u) + load
        if self.x.size:
            self.x = self.A @ self.x + self.B * v


def controller_step(A, B2, C, D2, aw, x, r: float, ym: float, u_min: float, u_max: float):
    """u_cmd, the applied u and the next controller state for inputs (r, y_m); see the module docstring.

    Parameters
    ----------
    A, B2, C, D2, aw : ndarray
        Two-input controller (B2 of shape (m, 2), D2 = [Dr, Dy]) and its back-calculation vector.
    x : ndarray
        Controller state.
    r, ym : float
        Reference and measurement (output unit).
    u_min, u_max : float
        Actuator limits, V.

    Returns
    -------
    u, u_cmd : float
        Applied and commanded voltage, V.
    x_next : ndarray
    """
    w = np.array([r, ym])
    u_cmd = (float(C @ x) if x.size else 0.0) + float(D2 @ w)
    u = min(max(u_cmd, u_min), u_max)
    x_next = A @ x + B2 @ w + aw * (u - u_cmd) if x.size else x
    return u, u_cmd, x_next


def bumpless_state(ctrl: DiscreteSS, w: np.ndarray, u_target: float) -> np.ndarray:
    """State of ``ctrl`` at rest for the constant input ``w`` = (r, ym) whose output is ``u_target``.

    In modal coordinates every mode with eigenvalue lambda != 1 takes its steady value for
    the current input, (V^-1 B w)_i / (1 - lambda_i) (so a derivative filter starts with
    no kick); the integrator mode (lambda = 1) takes whatever makes the output equal
    ``u_target``. Without an integrator the least-norm correction of the steady state is used.
    """
    B2, D2 = two_input(ctrl)
    C = np.asarray(ctrl.C, float).reshape(-1)
    if ctrl.n == 0:
        return np.zeros(0)
    ev, V = np.linalg.eig(ctrl.A)
    bw = B2 @ w
    if np.linalg.cond(V) < 1e10:
        z = np.linalg.solve(V, bw.astype(complex))
        integ = np.abs(ev - 1.0) < 1e-9
        x = np.real(V @ np.where(integ, 0.0, z / np.where(integ, 1.0, 1.0 - ev)))
        v = np.real(V[:, int(np.flatnonzero(integ)[0])]) if np.any(integ) else None
    else:  # defective A (repeated modes): least-squares steady state, integrator from the null space of I - A
        M = np.eye(ctrl.n) - ctrl.A
        x = np.linalg.lstsq(M, bw, rcond=None)[0]
        U, sv, Vt = np.linalg.svd(M)
        v = Vt[-1] if sv[-1] < 1e-9 else None
        if v is not None and (ctrl.n == 1 or sv[-2] >= 1e-9):
            # one simple integrator beside repeated other modes (a PID's measurement filter is a double pole):
            # every other mode at its steady value, as in the modal branch. P1 = v w'/(w' v) projects on the
            # integrator (w its left null vector); (M + P1) x = (I - P1) B w has the solution with P1 x = 0
            wl = U[:, -1]
            wv = float(wl @ v)
            if abs(wv) > 1e-9:
                P1 = np.outer(v, wl) / wv
                x = np.linalg.solve(M + P1, bw - P1 @ bw)
    miss = u_target - float(C @ x + D2 @ w)
    if v is not None and abs(float(C @ v)) > 1e-12:
        return x + v * miss / float(C @ v)
    cc = float(C @ C)
    return x + C * miss / cc if cc > 0 else x


class LinearRunner:
    """A linear controller with back-calculation run sample by sample (the runner protocol of :mod:`synth.sim.runner`)."""

    def __init__(self, ctrl: DiscreteSS, anti_windup, u_limits):
        self.ss = ctrl
        self.B2, self.D2 = two_input(ctrl)
        self.A = np.asarray(ctrl.A, float).reshape(ctrl.n, ctrl.n)
        self.C = np.asarray(ctrl.C, float).reshape(ctrl.n)
        self.aw = np.asarray(anti_windup, float).reshape(ctrl.n)
        self.lo, self.hi = u_limits
        self.reset()

    def reset(self):
        self.x = np.zeros(self.A.shape[0])

    def step(self, r: float, y: float) -> float:
        """Measure y(k), return u_cmd(k) (V)."""
        u, u_cmd, self.x = controller_step(self.A, self.B2, self.C, self.D2, self.aw, self.x, r, y, self.lo, self.hi)
        return u_cmd

    def start_at(self, r: float, y: float, u: float) -> None:
        """Take over at the applied voltage ``u`` (V) with inputs r, y (output unit): :func:`bumpless_state`.

        Unsaturated, the next :meth:`step` with the same (r, y) returns u (to rounding): a PID's
        integrator, an LQR's integrator (beside its observer and stored reference, each at its
        steady value for the current input) take up the difference.
        """
        self.x = bumpless_state(self.ss, np.array([r, y]), u)
