"""Closed loop with a controller that is not linear (e.g. an MPC solving a QP every sample).

Same signal conventions and the same sample as :mod:`synth.sim.closedloop` (README "One
sample of the closed loop", :mod:`synth.sim.sample`): the controller sees r(k) and the
measurement y(k) + n(k) and returns u(k); the voltage applied is saturated; the plant must be
strictly proper (no algebraic loop through the controller's optimisation). A plant with N
samples of input dead time runs as its undelayed realisation fed from a delay line,
x' = A x + B u_{k-N} (:class:`synth.sim.sample.PlantSampler`).
"""
from __future__ import annotations

import numpy as np

from .closedloop import DiscreteSS, Trajectory
from .sample import PlantSampler

__all__ = ["simulate_runner"]


def simulate_runner(plant: DiscreteSS, runner, t, r, *, u_limits, disturbance=None, noise=None,
                    load=None, timed: bool = True) -> Trajectory:
    """Run ``runner.step(r, y_meas) -> u_cmd`` in the loop with ``plant`` (the runner is reset first).

    Parameters
    ----------
    plant : DiscreteSS
        Strictly proper plant (V in; dead time as its delay-line form, :attr:`DiscreteSS.delay_form`).
    runner : object
        ``reset()`` and ``step(r, y_meas) -> u_cmd`` (V).
    t, r : ndarray
        Sample times (s) and reference (output unit).
    u_limits : (float, float)
        Actuator limits, V.
    disturbance, noise : ndarray, optional
        Output disturbance and measurement noise (output unit).
    load : ndarray, optional
        Load at the plant's input, V: added to the applied voltage (after the saturation and the delay line).
    timed : bool
        Every sample through ``runner.step``, which times itself (the build certificate's step times). False:
        a runner with a compiled loop of its own, ``run(plant, t, r, u_limits=, disturbance=, noise=, load=)``
        (the MPC's, :meth:`synth.families.mpc.MPCController.run`), runs that instead: the same law to rounding,
        many times faster, no per-sample times.

    Returns
    -------
    Trajectory
    """
    if plant.D != 0:
        raise ValueError("a sample-by-sample controller needs a strictly proper plant")
    if not timed and hasattr(runner, "run"):
        return runner.run(plant, t, r, u_limits=u_limits, disturbance=disturbance, noise=noise, load=load)
    N = len(r)
    d = np.zeros(N) if disturbance is None else np.asarray(disturbance, float)
    w = np.zeros(N) if noise is None else np.asarray(noise, float)
    ld = np.zeros(N) if load is None else np.asarray(load, float)
    P = PlantSampler(plant)
    y = np.empty(N)
    u = np.empty(N)
    uc = np.empty(N)
    runner.reset()
    lo, hi = u_limits
    for k in range(N):
        yk = P.output(float(ld[k])) + d[k]
        c = runner.step(float(r[k]), yk + w[k])
        uk = min(max(c, lo), hi)
        P.advance(uk, float(ld[k]))
        y[k], u[k], uc[k] = yk, uk, c
    return Trajectory(np.asarray(t, float), np.asarray(r, float), y, u, uc)
