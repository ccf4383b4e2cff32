"""The MPC's closed loop with its closed-form samples compiled: the same law, fewer Python calls per sample.

:meth:`synth.families.mpc.MPCController.step` is the law sample by sample. Most samples of a run
never reach OSQP: the unconstrained minimiser ``U = KU z`` meets every bound and is the QP's
solution (the module docstring of :mod:`synth.families.mpc`). Those samples are plain linear
algebra, and in Python each costs far more in interpreter overhead than in arithmetic. Here a
numba kernel runs the plant (:class:`synth.sim.sample.PlantSampler`'s definition, its delay line
included), the observer and the closed form sample by sample, and returns to Python only at a
sample whose closed form violates a bound; Python then makes that sample's OSQP solve with
``step``'s own code (same linear term, bounds, warm start, snap and fallback; the same solver
object, called through OSQP's compiled solver rather than its Python interface:
:meth:`~synth.families.mpc.MPCController.raw_solver`), and the kernel finishes the sample and carries on. So every QP that ``step`` would solve is solved,
in the same order, from the same solver state: the law, its iteration counts and its fallbacks are
the same. The arithmetic of the closed form is written out in loops instead of numpy's BLAS calls,
so a trajectory agrees with the sample-by-sample run to rounding (tests/families/test_mpc_loop.py
holds the two to :data:`RUN_AGREEMENT`), not bit for bit; per-sample times are not measured.
"""
from __future__ import annotations

import numba
import numpy as np

from ..sim.closedloop import Trajectory, delay_line_form

__all__ = ["run_loop", "RUN_AGREEMENT"]

# how closely run_loop's trajectory (output unit, V) matches the sample-by-sample run's: rounding of a
# reordered sum, grown by the loop over a run; far below OSQP's tolerances (1e-6) and the verify tolerance
RUN_AGREEMENT = 1e-9
BOUND_SLACK = 1e-12  # V: the closed form's slack on every bound, as MPCController.step has it


@numba.njit(cache=True, fastmath=False)
def _lo(a, b):
    """min(a, b) as Python's builtin takes it (a unless b < a: a NaN a stays)."""
    return b if b < a else a


@numba.njit(cache=True, fastmath=False)
def _hi(a, b):
    """max(a, b) as Python's builtin takes it (a unless b > a)."""
    return b if b > a else a


@numba.njit(cache=True, fastmath=False)
def _advance(k0, pending, plan_in, A, B, C, D, nd, line, ints, x, xn, xa, xan, xf, Mk0, Ca0, KU, z, U, Aa, Ba0, plan,
             fl, output_dist, umin, umax, slew_dt, lo, hi, r, d, w, ld, y_out, u_out, uc_out):
    """Run the loop from sample ``k0`` until a sample needs OSQP (its index is returned) or the run ends (len(r)).

    ``pending``: sample ``k0`` was stopped for a QP and ``plan_in`` is the plan Python chose for it
    (OSQP's, snapped, or the fallback): the kernel applies it and goes on from ``k0 + 1``. On a return
    ``k < len(r)``, ``xf`` holds that sample's filtered state, ``U`` its closed-form plan (which misses a
    bound), ``fl[1]`` its output y(k) before the noise. ``ints[0]`` is the delay line's slot, ``fl[0]``
    u_prev (V); ``slew_dt`` the largest move per sample (V), negative without a slew limit.
    """
    n = A.shape[0]      # the plant's states (its delay-line form)
    na = xa.shape[0]    # the observer's: the law's model (every state of the plant, a delay's too) and d
    nc = na - 1
    nh = plan.shape[0]
    nz = z.shape[0]
    ns = r.shape[0]
    k = k0
    while k < ns:
        if pending:
            pending = False
            for i in range(nh):
                plan[i] = plan_in[i]
            yk = fl[1]
        else:
            # the plant's output before this sample's input (PlantSampler.output), then what the sensor reads
            y0 = 0.0
            for i in range(n):
                y0 += C[i] * x[i]
            if nd > 0 and D != 0.0:
                y0 += D * line[ints[0]]
            lk = ld[k]
            if lk != 0.0 and D != 0.0:
                y0 += D * lk
            yk = y0 + d[k]
            ym = yk + w[k]
            # the current-form observer: xf = xa + M (y_m - C xa)
            s = 0.0
            for i in range(na):
                s += Ca0[i] * xa[i]
            e = ym - s
            for i in range(na):
                xf[i] = xa[i] + Mk0[i] * e
            for i in range(nc):
                z[i] = xf[i]
            if output_dist:
                z[nc] = r[k] - xf[nc]
                z[nc + 1] = fl[0]
            else:  # input disturbance: the plan in V = U + d, U = V - d
                z[nc] = r[k]
                z[nc + 1] = fl[0] + xf[nc]
            ok = True
            for i in range(nh):
                s = 0.0
                for j in range(nz):
                    s += KU[i, j] * z[j]
                U[i] = s if output_dist else s - xf[nc]
                # written as "inside", so that a NaN fails as it fails step's U.min() >= ... test
                if not (U[i] >= umin - BOUND_SLACK and U[i] <= umax + BOUND_SLACK):
                    ok = False
            if ok and slew_dt >= 0.0:
                prev = fl[0]
                for i in range(nh):
                    if not (abs(U[i] - prev) <= slew_dt + BOUND_SLACK):
                        ok = False
                    prev = U[i]
            if not ok:
                fl[1] = yk
                return k
            for i in range(nh):
                plan[i] = U[i]
        # the sample's voltage, the observer's prediction with it, the plant's step (PlantSampler.advance)
        u = _lo(_hi(plan[0], umin), umax)
        for i in range(na):
            s = 0.0
            for j in range(na):
                s += Aa[i, j] * xf[j]
            xan[i] = s + Ba0[i] * u
        for i in range(na):
            xa[i] = xan[i]
        fl[0] = u
        ua = _lo(_hi(u, lo), hi)
        if nd > 0:
            v = line[ints[0]]
            line[ints[0]] = ua
            ints[0] = ints[0] + 1
            if ints[0] == nd:
                ints[0] = 0
        else:
            v = ua
        v += ld[k]
        for i in range(n):
            s = 0.0
            for j in range(n):
                s += A[i, j] * x[j]
            xn[i] = s + B[i] * v
        for i in range(n):
            x[i] = xn[i]
        y_out[k] = yk
        u_out[k] = ua
        uc_out[k] = u
        k += 1
    return ns


def run_loop(ctrl, plant, t, r, *, u_limits, disturbance=None, noise=None, load=None) -> Trajectory:
    """:func:`synth.sim.runner.simulate_runner` of the MPC law ``ctrl`` (reset first), its closed form compiled.

    Parameters
    ----------
    ctrl : MPCController
        The law; its OSQP solver, settings and statistics are those :meth:`MPCController.step` uses, and
        after the run its state (observer, plan, u_prev, sample count, ``stats``) is where ``step`` leaves it,
        except ``stats.times_s``, which stays empty (no per-sample times).
    plant : DiscreteSS
        Strictly proper plant (V in); dead time as its delay-line form.
    t, r : ndarray
        Sample times (s) and reference (output unit).
    u_limits : (float, float)
        Actuator limits, V.
    disturbance, noise : ndarray, optional
        Output disturbance and measurement noise (output unit).
    load : ndarray, optional
        Load at the plant's input, V.

    Returns
    -------
    Trajectory
        As :func:`synth.sim.runner.simulate_runner` returns it, to :data:`RUN_AGREEMENT`.
    """
    if plant.D != 0:
        raise ValueError("a sample-by-sample controller needs a strictly proper plant")
    r = np.ascontiguousarray(r, float)
    ns = r.size
    d = np.zeros(ns) if disturbance is None else np.ascontiguousarray(disturbance, float)
    w = np.zeros(ns) if noise is None else np.ascontiguousarray(noise, float)
    ld = np.zeros(ns) if load is None else np.ascontiguousarray(load, float)
    G, nd = delay_line_form(plant)
    n = G.n
    A = np.ascontiguousarray(np.asarray(G.A, float).reshape(n, n))
    B = np.ascontiguousarray(np.asarray(G.B, float).reshape(n))
    C = np.ascontiguousarray(np.asarray(G.C, float).reshape(n))
    ctrl.reset()
    c = ctrl
    nc = c.n
    line, ints = np.zeros(max(int(nd), 1)), np.zeros(1, np.int64)
    x, xn = np.zeros(n), np.zeros(max(n, 1))
    xa, xan, xf = np.array(c.xa, float), np.zeros(nc + 1), np.zeros(nc + 1)
    z, U = np.zeros(nc + 2), np.zeros(c.N)
    plan = np.array(c.plan, float)
    fl = np.array([float(c.u_prev), 0.0])
    y, u, uc = np.empty(ns), np.empty(ns), np.empty(ns)
    KU, Aa = np.ascontiguousarray(c.KU), np.ascontiguousarray(c.Aa)
    Mk0, Ca0, Ba0 = (np.ascontiguousarray(v, float) for v in (c.Mk0, c.Ca0, c.Ba0))
    slew_dt = -1.0 if c.slew is None else float(c.slew * c.Ts)
    lo, hi = (float(v) for v in u_limits)
    args = (A, B, C, float(G.D), int(nd), line, ints, x, xn, xa, xan, xf, Mk0, Ca0, KU, z, U, Aa, Ba0, plan, fl,
            c.disturbance == "output", float(c.umin), float(c.umax), slew_dt, lo, hi, r, d, w, ld, y, u, uc)
    qp, raw = c._qp_plan, c.raw_solver()  # the QP branch of step, the same code, on OSQP's compiled solver
    k = _advance(0, False, plan, *args)
    while k < ns:
        c.k = k
        U_qp = qp(U, float(fl[0]), plan, raw)
        k = _advance(k, True, U_qp, *args)
    c.xa, c.u_prev, c.plan, c.k = xa.copy(), float(fl[0]), plan.copy(), ns
    return Trajectory(np.asarray(t, float), r, y, u, uc)
