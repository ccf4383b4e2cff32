"""The physical limit on settling: no voltage sequence within the actuator limits settles faster.

For a step from level a to level b of a stable discrete plant at rest at a, settling by
sample K requires |y_k - b| <= band |b - a| for every k >= K. Keeping that only over a
finite window k = K .. N-1 is a *necessary* condition, so if no input u_k in
[u_min, u_max] satisfies it (a linear program) the response cannot settle by K, whatever
the controller. Bisection on K gives a lower bound on the settling time that any design,
PID, LQR or MPC, is measured against (the certificate's "settling multiple").

The LP (states as variables, dynamics as sparse equalities) goes to HiGHS through
scipy.optimize.linprog: the same LP through cvxpy took 1.1 s per solve against 0.4 s
here (N = 1500 samples, ipmc1-position), and the bisection solves it about ten times.
HiGHS's dual simplex occasionally stalls on these LPs, so each solve has a time limit; a
solve that hits it is counted feasible, which can only lower the bound (it stays a valid
lower bound, just weaker), and the count is returned as ``lp_timeouts``.
"""
from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp
from scipy.optimize import linprog

from ..sim.closedloop import StateSpace

__all__ = ["settling_time_lower_bound", "LP_TIME_LIMIT_S"]

LP_TIME_LIMIT_S = 5.0


def settling_time_lower_bound(plant: StateSpace, Ts: float, start: float, target: float, u_min: float, u_max: float,
                              band_pct: float = 5.0, t_upper: float = 10.0, hold_s: float = 2.0) -> dict:
    """Shortest settling time any admissible input could achieve, by LP feasibility and bisection.

    Parameters
    ----------
    plant : StateSpace
        Discrete plant (V in), at rest at the steady state of ``start``.
    Ts : float
        Sample time, s.
    start, target : float
        Output levels before and after the step (plant unit).
    u_min, u_max : float
        Actuator limits, V.
    band_pct : float
        Settling band, % of the step size.
    t_upper : float
        Search up to this time, s (e.g. the design's settling time).
    hold_s : float
        Length of the window after ``t_upper`` over which the band must still hold, s.

    Returns
    -------
    dict
        ``lower_bound_s``: the bound, s (None when even ``t_upper`` is infeasible, i.e. the
        target cannot be held within the band by then); ``samples``; ``lp_solves``.
    """
    A, B, C, D = plant.A, plant.B.reshape(-1), plant.C.reshape(-1), float(plant.D)
    n = A.shape[0]
    dc = float(C @ np.linalg.solve(np.eye(n) - A, B) + D)
    u_a = start / dc
    x_a = np.linalg.solve(np.eye(n) - A, B * u_a)
    K_hi = max(1, int(math.ceil(t_upper / Ts)))
    N = K_hi + int(math.ceil(hold_s / Ts))
    nx = (N + 1) * n
    I = sp.identity(n, format="csr")
    Ax = sp.kron(sp.eye(N, N + 1, 1), I) - sp.kron(sp.eye(N, N + 1), sp.csr_matrix(A))
    Au = -sp.kron(sp.identity(N), sp.csr_matrix(B.reshape(n, 1)))
    A_eq = sp.vstack([sp.hstack([Ax, Au]), sp.hstack([sp.eye(n, nx), sp.csr_matrix((n, N))])]).tocsr()
    b_eq = np.concatenate([np.zeros(N * n), x_a])
    Y = sp.hstack([sp.kron(sp.eye(N, N + 1), sp.csr_matrix(C.reshape(1, n))), D * sp.identity(N)]).tocsr()
    A_ub = sp.vstack([Y, -Y]).tocsr()
    bounds = [(None, None)] * nx + [(u_min, u_max)] * N
    w = abs(target - start) * band_pct / 100
    solves = 0
    timeouts: list = []

    def feasible(K: int) -> bool:
        nonlocal solves
        rows = np.arange(K, N)
        A_k = A_ub[np.concatenate([rows, rows + N])]
        b_k = np.concatenate([np.full(N - K, target + w), np.full(N - K, -(target - w))])
        solves += 1
        res = linprog(np.zeros(nx + N), A_ub=A_k, b_ub=b_k, A_eq=A_eq, b_eq=b_eq, bounds=bounds, method="highs-ds",
                      options={"time_limit": LP_TIME_LIMIT_S})
        if res.status == 1:
            # time limit: feasibility unknown. Counting it feasible can only lower the bound, so the
            # result stays a valid lower bound.
            timeouts.append(K)
            return True
        return res.status == 0

    if not feasible(K_hi):
        return {"lower_bound_s": None, "samples": None, "lp_solves": solves, "searched_to_s": t_upper,
                "lp_timeouts": len(timeouts)}
    if feasible(1):
        return {"lower_bound_s": 0.0, "samples": 1, "lp_solves": solves, "searched_to_s": t_upper,
                "lp_timeouts": len(timeouts)}
    a, b = 1, K_hi
    while b - a > 1:
        mid = (a + b) // 2
        if feasible(mid):
            b = mid
        else:
            a = mid
    # settled at sample b, outside at b - 1: STEPSPECS interpolates in between, so t_s >= (b - 1) Ts
    return {"lower_bound_s": (b - 1) * Ts, "samples": b, "lp_solves": solves, "searched_to_s": t_upper,
            "lp_timeouts": len(timeouts)}
