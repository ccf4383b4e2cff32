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
before u), :class:`PlantSampler` the plant's part (delay line included): the gripper's
two-mode loop and the sample-by-sample runner (:class:`LinearRunner`, the MPC) use them,
and the numba kernel computes the same arithmetic in the same order, so they give the same
trajectory (tests/sim/test_sample.py pins it, with and without dead time).
"""
from __future__ import annotations

import numpy as np

from .closedloop import DiscreteSS, delay_line_form, two_input

__all__ = ["controller_step", "LinearRunner", "PlantSampler"]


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
    the applied voltage u_k. The delay line is a ring buffer of N slots; the slot read this
    sample holds u_{k-N} and takes u_k.
    """

    def __init__(self, plant: DiscreteSS):
        G, self.N = delay_line_form(plant)
        self.A = np.asarray(G.A, float).reshape(G.n, G.n)
        self.B = np.asarray(G.B, float).reshape(G.n)
        self.C = np.asarray(G.C, float).reshape(G.n)
        self.D = float(G.D)
        self.reset()

    def reset(self) -> None:
        """At rest: every state zero, the delay line holding the rest input (0 V)."""
        self.x = np.zeros(self.A.shape[0])
        self.line = np.zeros(self.N)
        self.j = 0

    def output(self, load: float = 0.0) -> float:
        """y0 = C x (+ D u_{k-N} with dead time) + D l: the output before this sample's input, output unit.

        ``load`` is this sample's load at the plant's input, V.
        """
        y = float(self.C @ self.x) if self.x.size else 0.0
        if self.N and self.D != 0.0:
            y += self.D * float(self.line[self.j])
        if load != 0.0 and self.D != 0.0:
            y += self.D * load
        return y

    def advance(self, u: float, load: float = 0.0) -> None:
        """Apply u_k (V): x' = A x + B (u_{k-N} + l) (N = 0: B (u_k + l)); u_k enters the delay line, l does not."""
        if self.N:
            v = float(self.line[self.j])
            self.line[self.j] = u
            self.j = (self.j + 1) % self.N
        else:
            v = u
        v = v + load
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


class LinearRunner:
    """A linear controller with back-calculation run sample by sample (the runner protocol of :mod:`synth.sim.runner`)."""

    def __init__(self, ctrl: DiscreteSS, anti_windup, u_limits):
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
