"""MPC family: linear MPC with hard voltage limits, solved by OSQP every sample.

Model: the plant's discrete state space (controllable canonical form of its transfer
function; ``basis: balanced``, its balanced realisation, for a plant whose canonical states are
badly scaled: see :mod:`synth.families.lqr`) with an output-disturbance state for offset-free tracking,
[x; d](k+1) = [A 0; 0 1][x; d] + [B; 0] u, y = C x + d, estimated by a steady-state
Kalman filter in current form (the estimate at k uses y(k)).

At each sample the steady-state target (x_s, u_s) solves (I - A) x_s = B u_s,
C x_s = r - d_hat, and the condensed QP over U = (u_0 .. u_{N-1}) is

    minimise  sum_{k=1}^{N-1} (x_k - x_s)' Q (x_k - x_s) + (x_N - x_s)' P (x_N - x_s)
              + rho sum_k (u_k - u_s)^2 + sigma sum_k (u_k - u_{k-1})^2
    s.t.      u_min <= u_k <= u_max   (and |u_k - u_{k-1}| <= slew Ts, if given)

with Q = q C'C and P from the DARE (the unconstrained infinite-horizon tail). The QP
matrices are built once (OSQP ``setup``); between samples only the linear term and, with
a slew limit, the bounds are updated, and OSQP is warm-started from the shifted plan.
The unconstrained minimiser is computed first: when it satisfies every bound it *is* the
QP's solution (the QP is convex), and OSQP is called only otherwise. A failed solve
(iteration limit, infeasible) falls back to the shifted previous plan and is counted.

The verified law is the one OSQP's generated C code runs (``osqp.OSQP.codegen``, embedded mode 1,
"vectors": P and A fixed, q, l, u updated), so that what is verified is what ``synth export --lang c``
puts on the rig (:data:`EMBEDDED_SETTINGS`, :data:`EMBEDDED_FORM`): a fixed ADMM step rho (no adaptive
rho: embedded mode 1 has none) chosen per design (below), no solution polishing (embedded code has none), a
fixed iteration limit and fixed tolerances, termination checked every ``check_termination`` iterations on the unscaled
residuals; q is updated at every QP sample, l and u only with a slew limit (where they move with the
previous voltage); warm start sets x to the shifted previous plan (``osqp_warm_start(x, NULL)``: z = A x,
the duals y as the last solve left them); :meth:`MPCController.reset` sets x = z = y = 0 (a run starts
from the same solver state whatever ran before). Iteration counts are deterministic (they are in the
lock); times are not (build-only ``timing``).

**The ADMM step rho is part of the law, chosen at design time** (:func:`choose_osqp_rho`): a fixed rho that
suits one plant's QPs can take a hundred times the iterations on another's (an integrating motor's QPs
needed up to 30 000 iterations at 0.1), so for each finalist (horizon, weights, observer) the design's
scenarios run with the QP in the loop at every rho of :data:`OSQP_RHO_GRID`, and the rho whose worst QP
took the fewest iterations is the law's (ties: fewer iterations in all, then the grid's order). The runs
are made with an iteration limit (100, then 4 times more until some rho's run completes, and never above
the best worst case so far) and stop at the first QP that reaches it unsolved: a bad rho costs a few QPs,
not a scenario of QPs at the law's limit, and it cannot win. Iterations only, never times: the choice is
deterministic. With no QP sample at all (closed form
everywhere) rho stays :data:`OSQP_RHO_DEFAULT`. The choice, the grid and every rho's figures are in the
certificate's ``law.embedded.rho``; :func:`rebuild` and the C export use the certified rho.

Horizon and weights are chosen by a search whose every candidate is verified exactly.
Frequency-domain margins are those of the MPC's unconstrained law (a linear controller,
exact whenever the limits are inactive); the time-domain checks run the QP in the loop.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np
import osqp
import scipy.linalg as sla
import scipy.sparse as sp
from pydantic import Field, model_validator

from ..errors import SpecError
from ..problem import DesignProblem
from ..sim.closedloop import DiscreteSS
from ..sim.sample import bumpless_state
from ..search.evaluate import ControllerBatch
from ..strict import StrictModel
from .base import (INVARIANT, Design, EngineOptions, Tightening, default_bound, engine_report, noise_figures,
                   run_engine, user_bound, warm_points)
from .mpc_loop import run_loop
from .scales import balanced_realisation, plant_scales

__all__ = ["MPCConfig", "MPCController", "mpc_design", "synthesize", "EMBEDDED_FORM", "EMBEDDED_SETTINGS",
           "OSQP_RHO_DEFAULT", "OSQP_RHO_GRID", "choose_osqp_rho", "embedded_law_problems", "qp_error_bound"]

# The QP law that is verified is the one OSQP's embedded C code (codegen, embedded mode 1) runs.
EMBEDDED_FORM = "osqp-embedded-1"
# every OSQP setting that shapes the iterates, as the generated code runs them (max_iter: the spec's osqp_max_iter;
# rho: the design's, chosen from OSQP_RHO_GRID by choose_osqp_rho)
EMBEDDED_SETTINGS = {
    "adaptive_rho": False,       # the ADMM step rho is fixed, as embedded mode 1 has it (no adaptive rho)
    "polishing": False,          # embedded code has no polishing
    "sigma": 1e-6, "alpha": 1.6, "scaling": 10, "rho_is_vec": True,
    "eps_abs": 1e-6, "eps_rel": 1e-6, "eps_prim_inf": 1e-4, "eps_dual_inf": 1e-4,
    "check_termination": 25,     # termination checked every 25 iterations, on the unscaled residuals
    "scaled_termination": False, "check_dualgap": True,
    "warm_starting": True,
}
OSQP_RHO_DEFAULT = 0.1           # OSQP's default rho: the law's where no QP is ever solved (closed form everywhere)
# the rhos a design's law is chosen from: 1e-4 .. 10, log spaced (1-3 per decade), in this order for the ties
OSQP_RHO_GRID = (1e-4, 3e-4, 1e-3, 3e-3, 1e-2, 3e-2, 0.1, 0.3, 1.0, 3.0, 10.0)


class MPCWeights(StrictModel):
    """Weights: output error q, input deviation rho, input move sigma; numbers are fixed, [low, high] searched."""

    q: float | tuple[float, float] = 1.0
    rho: float | tuple[float, float] = (1e-6, 1e-1)
    sigma: float | tuple[float, float] = 0.0


class MPCConfig(StrictModel):
    """The ``controller:`` block of an MPC spec."""

    family: Literal["mpc"]
    horizon: int | list[int] = [25, 50]
    weights: MPCWeights = MPCWeights()
    slew_max: float | None = Field(default=None, gt=0, description="V/s")
    disturbance_noise: float | tuple[float, float] = Field(
        default=1e-6, description="variance of the disturbance random walk (relative to measurement_noise); "
                                  "[low, high] searches it on a log scale with the weights")
    measurement_noise: float = Field(default=1e-6, gt=0, description="variance of the measurement noise")
    disturbance_model: Literal["auto", "output", "input"] = Field(
        default="auto", description="offset-free disturbance the observer estimates: output (a step added to y) or "
                                    "input (a step added to u); auto: input for a plant with a pole at z = 1 (where "
                                    "an output disturbance is not observable), else output")
    basis: Literal["canonical", "balanced"] = Field(
        default="canonical", description="the law's plant realisation: the controllable canonical form of the "
                                         "transfer function, or (a stable plant) its balanced realisation, whose "
                                         "states are scaled alike (the regularisers 1e-12 I of Q and 1e-10 I of the "
                                         "observer's process noise are then negligible, as intended)")
    solve_time_budget_ms: float = Field(default=1.0, gt=0)
    osqp_max_iter: int = Field(default=4000, ge=10, le=100000)
    engine: EngineOptions = EngineOptions(population=20, generations=20, local_evaluations=120, local_starts=2)
    finalists: int = Field(default=2, ge=1, le=20, description="screened candidates verified with the QP in the loop")

    @model_validator(mode="after")
    def _noise(self):
        v = self.disturbance_noise
        lo, hi = v if isinstance(v, tuple) else (v, v)
        if not (0 < lo <= hi and math.isfinite(hi)):
            raise ValueError("disturbance_noise must be a positive number or a range [low, high] with 0 < low <= high")
        return self

    @model_validator(mode="after")
    def _h(self):
        hs = self.horizon if isinstance(self.horizon, list) else [self.horizon]
        if not hs or any(h < 1 or h > 400 for h in hs):
            raise ValueError("horizon must be between 1 and 400 samples")
        return self


@dataclass
class StepStats:
    times_s: list = field(default_factory=list)
    osqp_calls: int = 0
    osqp_iters_max: int = 0
    failures: int = 0
    fallback_samples: list = field(default_factory=list)
    qp_log: list = field(default_factory=list)  # (sample, iterations, OSQP status) of every QP solve of the run


class MPCController:
    """The MPC law at one set of weights, with its own state (observer, previous plan)."""

    def __init__(self, A, B, C, Ts, umin, umax, N, q, rho, sigma, slew, wd, v, max_iter, disturbance="output",
                 osqp_rho: float = OSQP_RHO_DEFAULT):
        n = A.shape[0]
        self.disturbance = disturbance
        self.n, self.N, self.Ts = n, N, Ts
        self.A, self.B, self.C = A, B.reshape(n, 1), C.reshape(1, n)
        self.umin, self.umax = umin, umax
        self.slew = slew
        Q = q * self.C.T @ self.C + 1e-12 * np.eye(n)
        P = sla.solve_discrete_are(A, self.B, Q, np.array([[max(rho, 1e-12)]]))
        # condensed prediction X = Phi x0 + Gamma U, rows k = 1..N
        Phi = np.zeros((N * n, n))
        Gam = np.zeros((N * n, N))
        Ak = np.eye(n)
        for k in range(N):
            Ak = A @ Ak if k else A.copy()
            Phi[k * n:(k + 1) * n] = Ak
        for k in range(N):
            for j in range(k + 1):
                Gam[k * n:(k + 1) * n, j] = (np.linalg.matrix_power(A, k - j) @ self.B)[:, 0]
        self.Q, self.P = Q, P
        Qb = sla.block_diag(*([Q] * (N - 1) + [P]))
        Dm = np.eye(N) - np.eye(N, k=-1)
        H = 2 * (Gam.T @ Qb @ Gam + rho * np.eye(N) + sigma * Dm.T @ Dm)
        H = 0.5 * (H + H.T)
        self.Phi, self.Gam, self.Qb, self.Dm, self.rho, self.sigma = Phi, Gam, Qb, Dm, rho, sigma
        self.GtQ = Gam.T @ Qb
        self.Hchol = sla.cho_factor(H)
        rows = [sp.identity(N, format="csc")]
        if slew is not None:
            rows.append(sp.csc_matrix(Dm))
        self.Acon = sp.vstack(rows, format="csc")
        self.solver = osqp.OSQP()
        # the embedded law (module docstring): nothing depends on the machine's speed (no adaptive rho, whose
        # default interval times the setup; the time limit is OSQP's 1e10 s, and embedded code has no timer)
        osqp_rho = float(osqp_rho)
        if not (math.isfinite(osqp_rho) and osqp_rho > 0):
            raise ValueError(f"OSQP's rho must be a positive number, not {osqp_rho!r}")
        self.settings = {**EMBEDDED_SETTINGS, "rho": osqp_rho, "max_iter": int(max_iter), "verbose": False}
        self.max_iter = int(max_iter)  # the law's iteration limit (a probe of choose_osqp_rho may run below it)
        self.rho_choice = None  # how the law's rho was chosen (choose_osqp_rho's record; law.embedded.rho)
        self._setup_args = (sp.triu(sp.csc_matrix(H), format="csc"), np.zeros(N), self.Acon, self._lower(0.0),
                            self._upper(0.0))
        self.solver.setup(*self._setup_args, **self.settings)
        self.m = self.Acon.shape[0]
        # OSQP's primal tolerance at |x| = the larger limit: a QP plan entry this close to a limit is put on it
        self.snap = float(self.settings["eps_abs"] + self.settings["eps_rel"] * max(abs(umin), abs(umax)))
        # steady-state target map: [I-A, -B; C, 0] [xs; us] = [0; r - d]
        M = np.block([[np.eye(n) - A, -self.B], [self.C, np.zeros((1, 1))]])
        self.target = np.linalg.solve(M, np.concatenate([np.zeros(n), [1.0]]))
        # Kalman filter on [x; d] (current form)
        Aa, Ba, Ca, M = _observer(A, B, C, wd, v, disturbance)
        self.Mk = M.reshape(-1, 1)
        self.Aa, self.Ba, self.Ca = Aa, Ba.reshape(-1, 1), Ca.reshape(1, -1)
        self.Mk0, self.Ca0, self.Ba0 = self.Mk[:, 0].copy(), self.Ca[0].copy(), self.Ba[:, 0].copy()
        self.KU, self.Hfull = self._unconstrained_map()
        self._z = np.zeros(n + 2)
        self._lin = None  # the linear equivalent, built by the first start_at
        self.reset()

    def _lower(self, u_prev):
        lo = np.full(self.N, self.umin)
        if self.slew is None:
            return lo
        ds = np.full(self.N, -self.slew * self.Ts)
        ds[0] += u_prev
        return np.concatenate([lo, ds])

    def _upper(self, u_prev):
        hi = np.full(self.N, self.umax)
        if self.slew is None:
            return hi
        ds = np.full(self.N, self.slew * self.Ts)
        ds[0] += u_prev
        return np.concatenate([hi, ds])

    def reset(self):
        """At rest, as verified: observer and plan zero, and OSQP's iterates x = z = y = 0 (duals included)."""
        self.xa = np.zeros(self.n + 1)
        self.u_prev = 0.0
        self.plan = np.zeros(self.N)
        self.k = 0
        self.stats = StepStats()
        self.solver.warm_start(x=np.zeros(self.N), y=np.zeros(self.m))

    def start_at(self, r: float, y: float, u: float) -> None:
        """Take over a running loop at the applied voltage ``u`` (V), measuring y with reference r (output unit).

        The state of the unconstrained law's linear equivalent (:meth:`linear_equivalent`, states
        [x_hat(k|k-1); d_hat; u_prev]) is :func:`synth.sim.sample.bumpless_state`: the plant-state
        estimate at its steady value for the current input, the disturbance estimate (the law's
        integrating mode) taking up the difference, so that the closed form's first move is u; the
        plan is u at every step (the warm start of the next QP and its fallback) and OSQP's iterates
        are reset (x = z = y = 0), as the exported C code's ``init_bumpless`` does. When the closed form
        meets no bound the next :meth:`step` with (r, y) returns u (to rounding); otherwise the QP's
        first move, whose distance from u the caller measures.
        """
        if self._lin is None:  # the linear equivalent, once (a closed form of the weights)
            self._lin = self.linear_equivalent()
        x = bumpless_state(self._lin, np.array([r, y], float), float(u))
        self.xa = np.asarray(x[:self.n + 1], float).copy()
        self.u_prev = float(x[self.n + 1])
        self.plan = np.full(self.N, min(max(float(u), self.umin), self.umax))
        self.solver.warm_start(x=np.zeros(self.N), y=np.zeros(self.m))

    def _unconstrained_map(self):
        """U_unc = KU [xf[:n]; r - xf[n]; u_prev]: the unconstrained plan as one matrix (built once)."""
        n, N = self.n, self.N
        GtQPhi = self.GtQ @ self.Phi
        tx, tu = self.target[:n], self.target[n]
        Fx = -2 * sla.cho_solve(self.Hchol, GtQPhi)
        Fr = 2 * sla.cho_solve(self.Hchol, self.GtQ @ np.tile(tx, N) + self.rho * tu * np.ones(N))
        e0 = np.zeros(N)
        e0[0] = 1.0
        Fu = 2 * self.sigma * sla.cho_solve(self.Hchol, e0)
        H = 2 * (self.Gam.T @ self.Qb @ self.Gam + self.rho * np.eye(N) + self.sigma * self.Dm.T @ self.Dm)
        return np.column_stack([Fx, Fr, Fu]), 0.5 * (H + H.T)

    def step(self, r: float, y: float) -> float:
        """Measure y(k), return u(k) (V); keeps the observer and plan."""
        t0 = time.perf_counter()
        xa = self.xa
        xf = xa + self.Mk0 * (y - self.Ca0 @ xa)
        z = self._z
        z[:self.n] = xf[:self.n]
        if self.disturbance == "output":
            z[self.n] = r - xf[self.n]
            z[self.n + 1] = self.u_prev
            U = self.KU @ z
        else:  # input disturbance d: the same QP in V = U + d (target r, previous V = u_prev + d), U = V - d
            z[self.n] = r
            z[self.n + 1] = self.u_prev + xf[self.n]
            U = self.KU @ z - xf[self.n]
        ok = U.min() >= self.umin - 1e-12 and U.max() <= self.umax + 1e-12
        if ok and self.slew is not None:
            dU = self.Dm @ U
            dU[0] -= self.u_prev
            ok = np.all(np.abs(dU) <= self.slew * self.Ts + 1e-12)
        if not ok:
            U = self._qp_plan(U, self.u_prev, self.plan)
        u = min(max(float(U[0]), self.umin), self.umax)
        self.plan = U
        self.xa = self.Aa @ xf + self.Ba0 * u
        self.u_prev = u
        self.k += 1
        self.stats.times_s.append(time.perf_counter() - t0)
        return u

    def raw_solver(self):
        """OSQP's compiled solver inside ``self.solver``, or None (a wrapped solver: choose_osqp_rho's probe).

        Called directly it makes the calls OSQP's Python interface makes (update_data_vec, warm_start,
        solve; the bounds are finite, so the interface's clamp to OSQP's infinity is a no-op), without the
        interface's own cost, which is more than a warm-started solve of a short horizon takes (it copies
        every info field into a new namespace at each solve).
        """
        return getattr(self.solver, "_solver", None) if type(self.solver) is osqp.OSQP else None

    def run(self, plant: DiscreteSS, t, r, **signals):
        """The closed loop with ``plant`` from rest, the closed-form samples compiled (:func:`.mpc_loop.run_loop`):
        the run :func:`synth.sim.runner.simulate_runner` makes with :meth:`step`, without per-sample times."""
        return run_loop(self, plant, t, r, **signals)

    def _qp_plan(self, U, u_prev: float, plan, raw=None):
        """The plan of a sample whose closed form ``U`` misses a bound: OSQP's (snapped), or the fallback.

        ``u_prev`` is the previous applied voltage (V), ``plan`` the previous plan (the warm start and the
        fallback, shifted). Counts the solve in ``stats`` at sample ``self.k``. ``raw``: the compiled solver
        inside ``self.solver`` (:meth:`raw_solver`), called directly (the compiled loop); None: OSQP's
        Python interface (:meth:`step`).
        """
        f = -(self.Hfull @ U)  # the QP's linear term: U_unc = -H^-1 f
        warm = np.concatenate([plan[1:], plan[-1:]])
        if raw is not None:
            if self.slew is None:
                raw.update_data_vec(q=f, l=None, u=None)
            else:
                raw.update_data_vec(q=f, l=self._lower(u_prev), u=self._upper(u_prev))
            raw.warm_start(warm, None)
            raw.solve()
            status, iters, x = int(raw.info.status_val), int(raw.info.iter), raw.solution.x
        else:  # OSQP's Python interface: step's (and a wrapped solver's, choose_osqp_rho's probe)
            if self.slew is None:  # the box is constant: only q changes (as the exported C law does)
                self.solver.update(q=f)
            else:
                self.solver.update(q=f, l=self._lower(u_prev), u=self._upper(u_prev))
            self.solver.warm_start(x=warm)
            res = self.solver.solve(raise_error=False)
            status, iters, x = int(res.info.status_val), int(res.info.iter), res.x
        st = self.stats
        st.osqp_calls += 1
        st.osqp_iters_max = max(st.osqp_iters_max, iters)
        st.qp_log.append((self.k, iters, status))
        if status == 1 and x is not None and np.all(np.isfinite(x)):
            # on the limit: x is ADMM's iterate, within the primal tolerance of the box point z (which is on
            # the limit wherever that bound is active); an entry that close to a limit is put on it
            U = np.asarray(x, float)
            return np.where(U >= self.umax - self.snap, self.umax, np.where(U <= self.umin + self.snap, self.umin, U))
        st.failures += 1
        st.fallback_samples.append(self.k)
        return warm

    def law(self) -> dict:
        """Everything the QP law needs, as plain data (the certificate's ``controller.law``)."""
        settings = {k: v for k, v in self.settings.items() if k != "verbose"}
        try:  # every setting OSQP ran with, defaults included
            full = self.solver.settings
            flags = {"warm_starting", "polishing", "verbose", "scaled_termination", "adaptive_rho", "rho_is_vec",
                     "check_dualgap"}
            settings = {k: (bool(v) if k in flags else (v.item() if hasattr(v, "item") else v)) for k, v in
                        ((k, getattr(full, k)) for k in dir(full) if not k.startswith("_"))
                        if isinstance(v, (int, float, bool, np.integer, np.floating))
                        and not hasattr(v, "name")}  # enums (the linear-system solver type): not numbers
        except AttributeError:
            pass
        return {"A": self.A.tolist(), "B": self.B[:, 0].tolist(), "C": self.C[0].tolist(), "Q": self.Q.tolist(),
                "P": self.P.tolist(), "rho": float(self.rho), "sigma": float(self.sigma), "horizon": int(self.N),
                "u_min": float(self.umin), "u_max": float(self.umax),
                "slew_max_V_per_s": None if self.slew is None else float(self.slew),
                "observer": {"A": self.Aa.tolist(), "B": self.Ba[:, 0].tolist(), "C": self.Ca[0].tolist(),
                             "M": self.Mk[:, 0].tolist(),
                             "form": "current: xf = xa + M (y_m - C xa); u chosen; xa' = A xf + B u; xa(0) = 0"},
                "disturbance_model": self.disturbance,
                "cost": ("sum_{k=1}^{N-1} (x_k - x_s)' Q (x_k - x_s) + (x_N - x_s)' P (x_N - x_s) + rho sum_{k=0}^{N-1} "
                         "(u_k - u_s)^2 + sigma sum_{k=0}^{N-1} (u_k - u_{k-1})^2, u_{-1} the previous applied voltage; "
                         "x_0 = xf[:n]; " + (
                             "x_{k+1} = A x_k + B u_k; [I - A, -B; C, 0] [x_s; u_s] = [0; r - xf[n]]"
                             if self.disturbance == "output" else
                             "x_{k+1} = A x_k + B (u_k + d), d = xf[n]; [I - A, -B; C, 0] [x_s; u_s + d] = [0; r]")),
                "constraints": "u_min <= u_k <= u_max (and |u_k - u_{k-1}| <= slew_max Ts when given); u = clip(u_0)",
                "shortcut": "the unconstrained minimiser is applied when it meets every bound (it is then the QP's solution)",
                "fallback": "when OSQP's status is not 'solved' the shifted previous plan is applied (metrics: "
                            "qp_fallback_samples)",
                "embedded": {
                    "form": EMBEDDED_FORM,
                    "code": "OSQP's generated C code, embedded mode 1 (vectors): P and A fixed at setup (scaled, "
                            "factored), q, l, u updated; no adaptive rho, no polishing",
                    "sample": "closed form U = KU z first (1e-12 V slack on every bound); only when it violates "
                              "a bound: q = -H U, l and u only with a slew limit, warm start x = (U_prev[1:], "
                              "U_prev[N-1]) with z = A x and y as the last solve left them, solve; status "
                              "'solved' (1): U = x with every entry within snap_V of a limit (or beyond it) on "
                              "that limit, else the fallback; u = clip(U[0])",
                    "snap_V": self.snap,
                    "reset": "x = z = y = 0 (osqp_warm_start with zeros), observer and plan zero",
                    "iteration_limit": int(self.settings["max_iter"]),
                    "rho": self.rho_record(),
                    "worst_case": "the most ADMM iterations a QP took in verification is each scenario's "
                                  "metrics.qp_iterations_max (deterministic); the step times measured are the "
                                  "build certificate's timing (machine dependent, never in the lock)"},
                "solver": {"name": "osqp", **settings}}

    def rho_record(self) -> dict:
        """``law.embedded.rho``: the law's ADMM step and how it was chosen (:func:`choose_osqp_rho`)."""
        rho = float(self.settings["rho"])
        if self.rho_choice is not None:
            return {"value": rho, **{k: v for k, v in self.rho_choice.items() if k != "value"}}
        return {"value": rho, "chosen": "given: not chosen from the grid (a law built directly, not by the engine)"}

    def use_osqp_rho(self, rho: float, max_iter: int | None = None):
        """Set OSQP up afresh with ADMM step ``rho`` (and iteration limit ``max_iter``, default the law's): the
        probe of :func:`choose_osqp_rho`. The iterates depend on nothing else, so a run is the run of the law
        built with that rho (up to the iteration limit)."""
        self.settings = {**self.settings, "rho": float(rho),
                         "max_iter": int(self.max_iter if max_iter is None else max_iter)}
        self.solver = osqp.OSQP()
        self.solver.setup(*self._setup_args, **self.settings)
        self.reset()

    def fresh_solver(self) -> "osqp.OSQP":
        """A new OSQP set up exactly as this law's (same P, q = 0, A, l, u, settings), before any solve: the
        state OSQP's code generator writes as the embedded workspace (:mod:`synth.export.mpc_c`)."""
        s = osqp.OSQP()
        s.setup(*self._setup_args, **self.settings)
        return s

    def qp_error_constants(self) -> dict:
        """Constants of the bound on |u - u*| of one OSQP solve that returned 'solved' (see
        :func:`qp_error_bound`); ``derived`` False with a slew limit (general constraints: no bound)."""
        P = self.Hfull
        ev = np.linalg.eigvalsh(P)
        Pinv_diag = np.diag(np.linalg.inv(P))
        umax = max(abs(self.umin), abs(self.umax))
        eps_abs, eps_rel = float(self.settings["eps_abs"]), float(self.settings["eps_rel"])
        eps_p = (eps_abs + eps_rel * umax) / (1.0 - eps_rel)
        return {"eps_abs": eps_abs, "eps_rel": eps_rel, "rho": float(self.settings["rho"]), "u_abs_max": umax,
                "eps_p": eps_p, "snap": self.snap,
                "P_norm_inf": float(np.max(np.sum(np.abs(P), axis=1))), "lambda_min": float(ev[0]),
                "lambda_max": float(ev[-1]), "c0": float(math.sqrt(Pinv_diag[0])),
                "c_max": float(math.sqrt(np.max(Pinv_diag))), "N": int(self.N), "derived": self.slew is None}

    def linear_equivalent(self) -> DiscreteSS:
        """The unconstrained law as a two-input (r, y) -> u LTI controller; states [x_hat(k|k-1); d_hat; u_prev].

        Computed in closed form (:func:`law_state_space`), not by probing the law.
        """
        H = 2 * (self.Gam.T @ self.Qb @ self.Gam + self.rho * np.eye(self.N) + self.sigma * self.Dm.T @ self.Dm)
        h = np.linalg.solve(0.5 * (H + H.T), np.eye(self.N)[:, 0])
        QG = (self.Qb @ self.Gam @ h).reshape(self.N, self.n)  # Q_k Gamma_k h for k = 1..N
        kx = -2 * sum(np.linalg.matrix_power(self.A, k + 1).T @ QG[k] for k in range(self.N))
        tx, tu = self.target[:self.n], self.target[self.n]
        kd = 2 * float(np.sum(QG @ tx)) + 2 * self.rho * tu * float(np.sum(h))
        ku = 2 * self.sigma * float(h[0])
        A, B2, C, D, _ = law_state_space(self.Aa, self.Ba[:, 0], self.Ca[0], self.Mk[:, 0], kx, kd, ku,
                                         _kdd(self.disturbance, kd, ku))
        return DiscreteSS(A, B2, C, D)


def qp_error_bound(k: dict, q_inf: float, entry: str = "u") -> float:
    """Bound on |U_j - U*_j| (V) of a plan OSQP returned with status 'solved' (box constraints), U*: the QP's exact solution.

    U is OSQP's x with every entry within ``snap`` of a limit (or beyond it) on that limit. OSQP stops when
    ``||x - z||_inf <= eps_p`` and ``||P x + q + y||_inf <= eps_d`` on the unscaled residuals (A = I;
    ``scaled_termination`` off), with z in the box and y in its normal cone at z (ADMM's z and y updates make
    that exact). Then z is the exact solution of the QP with the linear term ``q - r_d - P (z - x)``, and the
    QP's solution moves with its linear term as a projection in the P norm:
    ``||U*(q1) - U*(q2)||_P <= ||q1 - q2||_{P^-1}``, ``|e_j' d| <= sqrt((P^-1)_jj) ||d||_P``. So

        |U_j - U*_j| <= snap + eps_p + sqrt((P^-1)_jj) sqrt(N) (eps_d / sqrt(lambda_min(P)) + sqrt(lambda_max(P)) eps_p)

    with (x within eps_p of the box, |z| <= Umax = max |u limit|, ||y|| <= ||P x|| + ||q|| + eps_d)
    ``eps_p <= (eps_abs + eps_rel Umax) / (1 - eps_rel)`` and
    ``eps_d <= (eps_abs + eps_rel (||P||_inf (Umax + eps_p) + ||q||_inf)) / (1 - eps_rel)``.
    The law's ADMM step ``rho`` (``k["rho"]``, the design's: :func:`choose_osqp_rho`) enters only through
    y in the normal cone at z: ADMM sets y = rho (v - Pi(v)) with z = Pi(v), the projection of v on the box, which
    is in the cone for every rho > 0 -- the bound holds at any positive rho (rho decides how many iterations
    it takes to meet the criteria, not what meeting them proves) and is infinite for any other.
    ``entry`` "u" (j = 0, the applied voltage) or "plan" (the largest over j). Infinite when not derived.
    """
    if not k.get("derived"):
        return math.inf
    rho = k.get("rho")
    if not (isinstance(rho, (int, float)) and math.isfinite(rho) and rho > 0):
        return math.inf
    c = k["c0"] if entry == "u" else k["c_max"]
    eps_p = k["eps_p"]
    eps_d = (k["eps_abs"] + k["eps_rel"] * (k["P_norm_inf"] * (k["u_abs_max"] + eps_p) + q_inf)) / (1.0 - k["eps_rel"])
    return k["snap"] + eps_p + c * math.sqrt(k["N"]) * (eps_d / math.sqrt(k["lambda_min"])
                                                        + math.sqrt(k["lambda_max"]) * eps_p)


def embedded_law_problems(law: dict | None, max_iter: int) -> list[str]:
    """Why a certificate's ``controller.law`` is not the embedded law this synth verifies and exports ([] if it is).

    The law must name :data:`EMBEDDED_FORM` and state every setting of :data:`EMBEDDED_SETTINGS` and the
    iteration limit ``max_iter`` (the spec's ``osqp_max_iter``); numbers are compared to 1e-9 relative (a lock
    moved by a few units in the last place still holds), flags and counts exactly. The ADMM step ``solver.rho``
    is the design's (:func:`choose_osqp_rho`): any positive number, stated again as ``embedded.rho.value`` with
    how it was chosen (a law written before rho was chosen per design has no ``embedded.rho``).
    """
    if not isinstance(law, dict):
        return ["it holds no QP law (controller.law)"]
    out = []
    form = (law.get("embedded") or {}).get("form") if isinstance(law.get("embedded"), dict) else None
    if form != EMBEDDED_FORM:
        out.append(f"law.embedded.form is {'missing' if form is None else repr(form)}, expected {EMBEDDED_FORM!r} "
                   "(OSQP's generated code: fixed rho, no polishing)")
    sol = law.get("solver") if isinstance(law.get("solver"), dict) else {}
    snap = (law.get("embedded") or {}).get("snap_V") if isinstance(law.get("embedded"), dict) else None
    lim = [law.get("u_min"), law.get("u_max")]
    if all(isinstance(v, (int, float)) for v in lim):
        want_snap = EMBEDDED_SETTINGS["eps_abs"] + EMBEDDED_SETTINGS["eps_rel"] * max(abs(v) for v in lim)
        if not (isinstance(snap, (int, float)) and math.isclose(snap, want_snap, rel_tol=1e-9, abs_tol=0.0)):
            out.append(f"law.embedded.snap_V is {snap!r}, the embedded law's is {want_snap!r} (QP plan entries that "
                       "close to a limit are put on it)")
    want = {**EMBEDDED_SETTINGS, "max_iter": int(max_iter)}
    for k, v in want.items():
        have = sol.get(k)
        if isinstance(v, bool) or isinstance(v, int):
            same = type(have) is type(v) and have == v
        else:
            same = isinstance(have, (int, float)) and not isinstance(have, bool) and math.isclose(
                float(have), v, rel_tol=1e-9, abs_tol=0.0)
        if not same:
            out.append(f"solver.{k} is {have!r}, the embedded law's is {v!r}")
    rho = sol.get("rho")
    if not (isinstance(rho, (int, float)) and not isinstance(rho, bool) and math.isfinite(rho) and rho > 0):
        out.append(f"solver.rho is {rho!r}: the embedded law's ADMM step is a positive number")
    rec = (law.get("embedded") or {}).get("rho") if isinstance(law.get("embedded"), dict) else None
    val = rec.get("value") if isinstance(rec, dict) else None
    if not isinstance(rec, dict):
        out.append("law.embedded.rho is missing: the law states its ADMM step rho and how it was chosen (a law "
                   "written when rho was 0.1 for every design)")
    elif not (isinstance(val, (int, float)) and not isinstance(val, bool) and isinstance(rho, (int, float))
              and math.isclose(float(val), float(rho), rel_tol=1e-9, abs_tol=0.0)):
        out.append(f"law.embedded.rho.value is {val!r}, solver.rho {rho!r}: the law's rho is stated twice alike")
    return out


def _kdd(disturbance: str, kd, ku):
    """Weight of the disturbance estimate in u_0: -kd for an output disturbance (u_0 sees r - d); for an input
    disturbance u_0 = V_0 - d with V_0 = kx' x + kd r + ku (u_prev + d), so ku - 1."""
    return -kd if disturbance == "output" else ku - 1.0


def law_state_space(Aa, Ba, Ca, M, kx, kd, ku, kdd=None):
    """The unconstrained MPC law u = kx' xf[:n] + kd r + kdd xf[n] + ku u_prev with its current-form observer.

    ``kdd`` is the weight of the disturbance estimate (default -kd: an output disturbance, u = ... + kd (r - d)).
    xf = xa + M (y - Ca xa); xa' = Aa xf + Ba u; u_prev' = u. Returns (A, B (m, 2), C, D (2,),
    anti-windup vector): states [xa (n+1); u_prev]; with the anti-windup vector [Ba; 1] the
    kernel advances the observer and u_prev with the applied (saturated) voltage, as the QP law does.
    """
    n1 = Aa.shape[0]
    m = n1 + 1
    F = np.eye(n1) - np.outer(M, Ca)
    kf = np.concatenate([np.asarray(kx, float), [-kd if kdd is None else kdd]])
    Cc = np.concatenate([kf @ F, [ku]])
    Dr, Dy = kd, float(kf @ M)
    bu = np.concatenate([Ba, [1.0]])
    A = np.zeros((m, m))
    A[:n1, :n1] = Aa @ F
    A = A + np.outer(bu, Cc)
    By = np.concatenate([Aa @ M, [0.0]]) + bu * Dy
    Br = bu * Dr
    return A, np.column_stack([Br, By]), Cc, np.array([Dr, Dy]), bu


class Prediction:
    """Horizon-N prediction sums of a plant, precomputed once so each weight set costs a DARE and an N x N solve."""

    def __init__(self, A, B, C, N):
        n = A.shape[0]
        self.A, self.B, self.C, self.N, self.n = A, B.reshape(n, 1), C.reshape(1, n), N, n
        Ap = [np.linalg.matrix_power(A, k) for k in range(N + 1)]
        G = np.zeros((N, n, N))  # Gamma_k: x_{k+1} = A^{k+1} x0 + Gamma_k U
        for k in range(N):
            for j in range(k + 1):
                G[k, :, j] = (Ap[k - j] @ self.B)[:, 0]
        CC = self.C.T @ self.C
        self.Gcc = sum(G[k].T @ CC @ G[k] for k in range(N - 1)) if N > 1 else np.zeros((N, N))
        self.Gii = sum(G[k].T @ G[k] for k in range(N - 1)) if N > 1 else np.zeros((N, N))
        self.GN = G[N - 1]
        self.Scc = sum(Ap[k + 1].T @ CC @ G[k] for k in range(N - 1)) if N > 1 else np.zeros((n, N))
        self.Sii = sum(Ap[k + 1].T @ G[k] for k in range(N - 1)) if N > 1 else np.zeros((n, N))
        self.PhiN = Ap[N]
        Mt = np.block([[np.eye(n) - A, -self.B], [self.C, np.zeros((1, 1))]])
        self.target = np.linalg.solve(Mt, np.concatenate([np.zeros(n), [1.0]]))
        tx = self.target[:n]
        self.Ucc = sum(G[k].T @ CC @ tx for k in range(N - 1)) if N > 1 else np.zeros(N)
        self.Uii = sum(G[k].T @ tx for k in range(N - 1)) if N > 1 else np.zeros(N)
        self.Dm = np.eye(N) - np.eye(N, k=-1)


def mpc_linear_batch(problem: DesignProblem, cfg: "MPCConfig", pred: Prediction, q, rho, sigma, wd=None):
    """The unconstrained laws of a batch of weight sets (one horizon) as a ControllerBatch, for screening.

    ``wd``: the disturbance noise of each candidate's observer (default: the spec's fixed value).
    """
    from .lqr import _dare_batch
    A, B, C, N, n = pred.A, pred.B, pred.C, pred.N, pred.n
    q, rho, sigma = (np.atleast_1d(np.asarray(v, float)) for v in (q, rho, sigma))
    Bn = q.size
    CC = C.T @ C
    Q = q[:, None, None] * CC[None] + 1e-12 * np.eye(n)[None]
    P = np.stack([_dare_batch(A, B, Q[i:i + 1], np.array([[max(rho[i], 1e-12)]]))[0] for i in range(Bn)])
    H = 2 * (q[:, None, None] * pred.Gcc[None] + 1e-12 * pred.Gii[None]
             + np.swapaxes(pred.GN, 0, 1)[None] @ P @ pred.GN[None]
             + rho[:, None, None] * np.eye(N)[None] + sigma[:, None, None] * (pred.Dm.T @ pred.Dm)[None])
    h = np.linalg.solve(H, np.broadcast_to(np.eye(N)[:, :1], (Bn, N, 1)))[:, :, 0]     # H^-1 e_0
    PG = P @ pred.GN[None]                                                            # (Bn, n, N)
    kx = -2 * (q[:, None] * (pred.Scc @ h.T).T + 1e-12 * (pred.Sii @ h.T).T
               + np.einsum("ij,bjk,bk->bi", pred.PhiN.T, PG, h))
    tx, tu = pred.target[:n], pred.target[n]
    kd = 2 * (q * (h @ pred.Ucc) + 1e-12 * (h @ pred.Uii) + np.einsum("bk,bjk,j->b", h, PG, tx)) \
        + 2 * rho * tu * h.sum(axis=1)
    ku = 2 * sigma * h[:, 0]
    dist = disturbance_model(cfg, A)
    wd = np.full(Bn, fixed_disturbance_noise(cfg)) if wd is None else np.atleast_1d(np.asarray(wd, float))
    observers = {w: _observer(A, B, C, w, cfg.measurement_noise, dist) for w in np.unique(wd)}
    m = n + 2
    out = [np.zeros((Bn, m, m)), np.zeros((Bn, m)), np.zeros((Bn, m)), np.zeros((Bn, m)), np.zeros(Bn), np.zeros(Bn),
           np.zeros((Bn, m))]
    for i in range(Bn):
        Ac, B2, Cc, D2, bu = law_state_space(*observers[wd[i]], kx[i], kd[i], ku[i], _kdd(dist, kd[i], ku[i]))
        out[0][i], out[1][i], out[2][i], out[3][i], out[4][i], out[5][i], out[6][i] = \
            Ac, B2[:, 0], B2[:, 1], Cc, D2[0], D2[1], bu
    return ControllerBatch(*out)


def fixed_disturbance_noise(cfg: "MPCConfig") -> float:
    """The spec's disturbance noise when it is a number (a searched range has no fixed value: a ValueError)."""
    if isinstance(cfg.disturbance_noise, tuple):
        raise ValueError("disturbance_noise is searched: pass the candidate's value")
    return float(cfg.disturbance_noise)


def disturbance_model(cfg: "MPCConfig", A) -> str:
    """The disturbance the observer estimates: the spec's choice, or (auto) input when A has a pole at z = 1."""
    if cfg.disturbance_model != "auto":
        return cfg.disturbance_model
    return "input" if np.any(np.abs(np.linalg.eigvals(A) - 1.0) <= 1e-6) else "output"


def _observer(A, B, C, wd: float, v: float, disturbance: str = "output"):
    """(Aa, Ba, Ca, M) of the steady-state Kalman filter on [x; d], current form (as MPCController).

    Output disturbance: y = C x + d; input disturbance: x' = A x + B (u + d); d a random walk of
    variance ``wd``, measurement noise of variance ``v``.
    """
    n = A.shape[0]
    B = np.asarray(B, float).reshape(n)
    C = np.asarray(C, float).reshape(n)
    if disturbance == "output":
        Aa = sla.block_diag(A, np.eye(1))
        Ca = np.concatenate([C, [1.0]])
    else:
        Aa = np.block([[A, B.reshape(n, 1)], [np.zeros((1, n)), np.eye(1)]])
        Ca = np.concatenate([C, [0.0]])
    W = sla.block_diag(1e-10 * np.eye(n), np.array([[wd]]))
    try:
        Pf = sla.solve_discrete_are(Aa.T, Ca.reshape(-1, 1), W, np.array([[v]]))
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise SpecError(f"the mpc observer with an {disturbance} disturbance has no stabilising Kalman gain on this "
                        f"plant ({exc}); try disturbance_model: {'input' if disturbance == 'output' else 'output'}") \
            from None
    M = (Pf @ Ca) / float(Ca @ Pf @ Ca + v)
    return Aa, np.concatenate([B, [0.0]]), Ca, M


def _plant(problem: DesignProblem):
    """The plant the law predicts with, in the spec's ``basis`` (the law's A, B, C are in it)."""
    G = problem.plant_ss()
    if G.D != 0:
        raise SpecError(f"the mpc family needs a strictly proper plant; {problem.plant.name} has direct feedthrough")
    if problem.controller.disturbance_model == "output" and np.any(np.abs(np.linalg.eigvals(G.A) - 1.0) <= 1e-6):
        # an output disturbance and a plant integrator are indistinguishable from y: the filter's
        # disturbance estimate would not converge
        raise SpecError(f"an output disturbance is not observable on {problem.plant.name!r}, which has a pole at "
                        "z = 1: use disturbance_model: input (or auto)")
    if problem.controller.basis == "balanced":
        try:
            A, B, C = balanced_realisation(G.A, G.B, G.C)
        except ValueError as exc:
            raise SpecError(f"basis: balanced on {problem.plant.name}: {exc}; use basis: canonical") from None
        return DiscreteSS(A, B[:, 0], C[0], 0.0)
    return G


def mpc_design(problem: DesignProblem, cfg: MPCConfig, N: int, q: float, rho: float, sigma: float,
               wd: float | None = None, osqp_rho: float = OSQP_RHO_DEFAULT, rho_choice: dict | None = None) -> Design:
    """The MPC at horizon N, weights (q, rho, sigma) and disturbance noise ``wd`` (default: the spec's) as a Design
    whose ``runner`` is the QP law, OSQP at ADMM step ``osqp_rho`` (``rho_choice``: how it was chosen, the record
    of :func:`choose_osqp_rho`, in ``law.embedded.rho``)."""
    G = _plant(problem)
    wd = fixed_disturbance_noise(cfg) if wd is None else float(wd)
    dist = disturbance_model(cfg, G.A)
    ctrl = MPCController(G.A, G.B, G.C, problem.Ts, problem.u_min, problem.u_max, N, q, rho, sigma, cfg.slew_max,
                         wd, cfg.measurement_noise, cfg.osqp_max_iter, dist, osqp_rho=osqp_rho)
    ctrl.rho_choice = None if rho_choice is None else dict(rho_choice)
    lin = ctrl.linear_equivalent()
    ctrl._lin = lin  # what start_at takes over with (the bumpless switch)
    import control as ct  # minreal of the feedback path for the certificate's num/den
    sys_y = ct.ss(lin.A, lin.B[:, 1:2], lin.C.reshape(1, -1), lin.D[1], problem.Ts)
    tf_y = ct.minreal(ct.ss2tf(sys_y), tol=1e-9, verbose=False)
    params = {"horizon": N, "horizon_s": N * problem.Ts, "q": q, "rho": rho, "sigma": sigma,
              "slew_max_V_per_s": cfg.slew_max, "solver": "osqp", "osqp_settings": ctrl.law()["solver"],
              "observer": f"steady-state Kalman filter on [x; d], current form, {dist} disturbance",
              "disturbance_noise": wd, "measurement_noise": cfg.measurement_noise,
              "terminal_cost": "DARE", "solve_time_budget_ms": cfg.solve_time_budget_ms, "law": ctrl.law()}
    num, den = -np.asarray(tf_y.num[0][0], float), np.asarray(tf_y.den[0][0], float)
    params["observer_noise"] = observer_noise(ctrl.Aa, ctrl.Ca0, ctrl.Mk0, problem.Ts, num, den)
    return Design("mpc", params, lin, np.zeros(lin.n), num, den, {}, "search", runner=ctrl)


def observer_noise(Aa, Ca, M, Ts: float, num, den) -> dict:
    """How the MPC's offset-free observer filters measurement noise: its bandwidth and the noise gains it implies.

    The current-form Kalman filter on [x; d] corrects xf = xa + M (y_m - Ca xa) and predicts
    xa' = Aa xf + Ba u; with u held, y_m -> y_hat = Ca xf is Ca F (zI - Aa F)^-1 Aa M + Ca M with
    F = I - M Ca, whose poles (those of Aa F) are the observer's. Its disturbance estimate makes the
    DC gain 1 (a constant offset is taken up as d); ``disturbance_noise`` sets how fast.

    Parameters
    ----------
    Aa, Ca : ndarray
        The augmented model [x; d] (n+1 x n+1, n+1; output unit per state).
    M : ndarray
        Current-form Kalman gain (n+1), state per output unit.
    Ts : float
        Sample time, s.
    num, den : array_like
        The unconstrained law's feedback path C_fb(z), u = -C_fb(z) y_m, V per output unit.

    Returns
    -------
    dict
        :func:`synth.families.base.noise_figures`: ``observer_poles_hz`` (Hz), ``bandwidth_hz`` (the
        fastest pole, Hz), ``fastest_time_constant_s`` (s), ``estimate_gain_dc``, ``estimate_gain_nyquist``
        (|y_hat / y_m|, dimensionless), ``feedback_gain_nyquist_V_per_unit`` (|C_fb(-1)|, V per output unit).
    """
    Aa, Ca, M = np.asarray(Aa, float), np.asarray(Ca, float).reshape(-1), np.asarray(M, float).reshape(-1)
    F = np.eye(Aa.shape[0]) - np.outer(M, Ca)
    return noise_figures(Aa @ F, Aa @ M, Ca @ F, float(Ca @ M), Ts, num, den)


def certified_osqp_rho(entry: dict) -> tuple[float, dict | None]:
    """The ADMM step rho of a certificate's controller entry (``law.solver.rho``) and the record of its choice
    (``law.embedded.rho``); OSQP's default where the entry holds no law."""
    law = entry.get("law") if isinstance(entry.get("law"), dict) else {}
    sol = law.get("solver") if isinstance(law.get("solver"), dict) else {}
    emb = law.get("embedded") if isinstance(law.get("embedded"), dict) else {}
    rec = emb.get("rho") if isinstance(emb.get("rho"), dict) else None
    rho = sol.get("rho", (rec or {}).get("value", OSQP_RHO_DEFAULT))
    return float(rho), rec


def rebuild(problem: DesignProblem, entry: dict) -> Design:
    """The MPC a certificate's controller entry describes (horizon, weights, the certified OSQP rho; the other
    settings of the spec)."""
    orho, rec = certified_osqp_rho(entry)
    return mpc_design(problem, problem.controller, int(entry["horizon"]), float(entry["q"]), float(entry["rho"]),
                      float(entry["sigma"]), float(entry["disturbance_noise"]), osqp_rho=orho, rho_choice=rec)


class _ProbeStop(Exception):
    """A probe run of :func:`choose_osqp_rho` stopped: one of its QPs needed more iterations than the limit."""


class _StopAbove:
    """OSQP under a probe with an iteration limit below the law's: a QP that reaches it unsolved needs more
    iterations than the limit (the iterates do not depend on the limit), so the run stops (:class:`_ProbeStop`)."""

    def __init__(self, solver, limit: int):
        self._s, self.limit = solver, int(limit)

    def update(self, **kw):
        return self._s.update(**kw)

    def warm_start(self, **kw):
        return self._s.warm_start(**kw)

    def solve(self, **kw):
        res = self._s.solve(**kw)
        if res.info.status_val != 1 and int(res.info.iter) >= self.limit:
            raise _ProbeStop
        return res


RHO_CHOICE_RULE = ("at design time, for this horizon, these weights and this observer: the design's scenarios (on "
                   "every plant of the problem) run with the QP in the loop at each rho of the grid; the law's rho is "
                   "the one whose worst QP took the fewest ADMM iterations (ties: the fewest iterations in all, then "
                   "the grid's order). Runs are made in passes with an iteration limit (probe_limits: 100, then 4 "
                   "times more, up to the law's iteration limit; and never above the best worst case so far): a run "
                   "stops as soon as one of its QPs needs more iterations than the limit, so that rho's worst case "
                   "is only known to exceed it (qp_iterations_max_above) and, above the chosen rho's, it cannot win. "
                   "A scenario that solves no QP in its first run solves none at any rho (the run is the closed form "
                   "throughout, which OSQP never touches) and is not run again. With no QP sample at all the law "
                   "keeps OSQP's default. Iterations only, never times: deterministic")
RHO_PROBE_FIRST_LIMIT = 100   # iterations: the first pass's limit (then 4 times more per pass)


def choose_osqp_rho(problem: DesignProblem, design: Design, grid=OSQP_RHO_GRID,
                    default: float = OSQP_RHO_DEFAULT) -> tuple[float, dict]:
    """The ADMM step rho of ``design``'s law: the rho of ``grid`` whose worst QP over the design's scenarios takes
    the fewest iterations (ties: fewer in all, then the grid's order); ``default`` when no QP is ever solved.

    Every figure comes from a closed-loop run of the scenarios as the verifier runs them
    (as :func:`synth.verify.verifier.simulate_scenario` runs them; every plant of a multi-plant problem) with OSQP set up at
    that rho. The runs are made in passes over the grid with an iteration limit: :data:`RHO_PROBE_FIRST_LIMIT`,
    then 4 times more per pass until some rho's run completes (or the limit is the law's), and within a pass
    never above the best worst case found so far. A run stops as soon as one of its QPs reaches the limit
    unsolved: OSQP's iterates do not depend on the limit (a multiple of the termination check's interval, or
    the law's own), so that QP needs more iterations than the limit, and that rho's worst case exceeds it.
    A rho that stopped above the chosen rho's worst case cannot win; a complete run's figures are the
    law's at that rho, exactly. In the first run a scenario that solves no QP is the closed form throughout
    at every rho (OSQP is never touched) and is not run again. ``design``'s runner is left set up at the last
    rho tried: build the law afresh with the chosen rho.

    Returns
    -------
    (rho, record)
        ``record`` is ``law.embedded.rho`` without its value: the rule, the grid, the pass limits and per rho
        (in the grid's order) ``qp_iterations_max``, ``qp_iterations_total``, ``qp_solves``, ``qp_failures``
        of its complete run, or ``qp_iterations_max_above`` (the largest limit it was stopped at).
    """
    from ..sim.runner import simulate_runner  # the run the verifier makes (verify.simulate_scenario), from below it
    ctrl: MPCController = design.runner

    def simulate_scenario(pp, _design, sc):
        return simulate_runner(pp.plant_ss(), ctrl, sc.t, sc.r, u_limits=(pp.u_min, pp.u_max),
                               disturbance=sc.disturbance, noise=sc.noise, load=sc.load)
    law_limit = int(ctrl.max_iter)
    every = int(ctrl.settings["check_termination"])
    parts = [problem.with_plant(p) for p in problem.members] if problem.multi_plant else [problem]
    runs = [(pp, sc, f"{sc.name}@{pp.plant.name}" if problem.multi_plant else sc.name)
            for pp in parts for sc in pp.scenarios]
    grid = tuple(float(r) for r in grid)
    default = float(default)
    order = list(grid) if default in grid else [default, *grid]
    pos = {r: (grid.index(r) if r in grid else -1) for r in order}
    complete: dict = {}   # rho -> figures of its complete run
    above: dict = {}      # rho -> the largest limit a run at that rho was stopped at
    best = None           # (worst, total, grid position) of the best complete run so far
    qp_runs = None        # the runs that solve a QP (known after the first run)
    limits = []
    limit = min(RHO_PROBE_FIRST_LIMIT, law_limit)
    while True:
        limits.append(int(limit))
        for rho in order:
            if rho in complete:
                continue
            lim = limit if best is None else min(limit, best[0])
            if lim < law_limit:
                lim = max(every, lim - lim % every) if every > 0 else lim
            if above.get(rho, -1) >= lim:
                continue
            ctrl.use_osqp_rho(rho, lim)
            if lim < law_limit:
                ctrl.solver = _StopAbove(ctrl.solver, lim)
            worst = total = solves = fails = 0
            stopped = False
            first = qp_runs is None
            found = []
            for run in (runs if first else qp_runs):
                try:
                    simulate_scenario(run[0], design, run[1])
                except _ProbeStop:
                    stopped = True
                    found.append(run)
                    if first:
                        continue  # the first run classifies every scenario (QP or closed form throughout)
                    break
                st = ctrl.stats
                if st.osqp_calls:
                    found.append(run)
                worst = max(worst, st.osqp_iters_max)
                total += sum(it for _, it, _ in st.qp_log)
                solves += st.osqp_calls
                fails += st.failures
            if first:
                qp_runs = found
                if not qp_runs:
                    rec = {"chosen": f"no QP sample in the design's scenarios (the closed form everywhere): OSQP's "
                                     f"default {default:g}", "rule": RHO_CHOICE_RULE, "grid": list(grid),
                           "candidates": [{"rho": default, "qp_iterations_max": 0, "qp_iterations_total": 0,
                                           "qp_solves": 0, "qp_failures": 0}]}
                    return default, rec
            if stopped:
                above[rho] = int(lim)
                continue
            complete[rho] = {"rho": rho, "qp_iterations_max": int(worst), "qp_iterations_total": int(total),
                             "qp_solves": int(solves), "qp_failures": int(fails)}
            if best is None or (worst, total, pos[rho]) < best:
                best = (worst, total, pos[rho])
        if best is not None or limit >= law_limit:
            break
        limit = min(law_limit, 4 * limit)
    chosen = next(r for r in order if r in complete and (complete[r]["qp_iterations_max"],
                                                         complete[r]["qp_iterations_total"], pos[r]) == best)
    f = complete[chosen]
    cands = [complete[r] if r in complete else {"rho": r, "qp_iterations_max_above": above[r]}
             for r in sorted(set(complete) | set(above), key=lambda r: pos[r])]
    rec = {"chosen": f"the fewest worst-case iterations on the grid: {f['qp_iterations_max']} "
                     f"({f['qp_iterations_total']} in all over {f['qp_solves']} QP solves) at rho {chosen:g}",
           "rule": RHO_CHOICE_RULE, "grid": list(grid), "probe_limits": limits,
           "scenarios_with_qp": [name for _, _, name in qp_runs], "candidates": cands}
    return chosen, rec


def observer_saturated_mode(cfg: "MPCConfig", G, wd: float | None = None) -> dict:
    """The observer while the voltage is clamped: it is driven by the applied voltage, so its error evolves by
    Aa (I - M Ca) whatever the limits do; sound when that matrix is Schur with no negative real eigenvalue."""
    wd = fixed_disturbance_noise(cfg) if wd is None else wd
    Aa, _, Ca, M = _observer(G.A, G.B, G.C, wd, cfg.measurement_noise, disturbance_model(cfg, G.A))
    ev = np.linalg.eigvals(Aa @ (np.eye(Aa.shape[0]) - np.outer(M, Ca)))
    neg = [float(e.real) for e in ev if abs(e.imag) < 1e-12 and e.real < -1e-12]
    rho = float(np.max(np.abs(ev)))
    return {"saturated_mode_eigenvalues": [[float(e.real), float(e.imag)] for e in ev],
            "saturated_mode_spectral_radius": rho, "saturated_mode_negative_real": neg,
            "saturated_mode_sound": bool(rho < 1.0 and not neg)}


def _mpc_space(cfg: "MPCConfig", problem: DesignProblem):
    """The box: horizons, names, lower, upper, the coordinates fixed at a zero weight, and each bound's kind.

    rho weighs the input deviation (V^2) against q on the output error (unit^2): left out of the
    spec, its default (1e-6, 1e-1) is multiplied by K0^2 (K0 the plant's gain scale, unit per V,
    :func:`synth.families.scales.plant_scales`) and moved out two decades at a time when a design
    lands on it. Ranges the spec sets are its own; the horizon list is an invariant.
    """
    hs = cfg.horizon if isinstance(cfg.horizon, list) else [cfg.horizon]
    w = cfg.weights
    rho = w.rho
    if "rho" not in w.model_fields_set:
        K, _ = plant_scales(problem)
        rho = tuple(v * K * K for v in rho)

    def rng(v, name):
        if isinstance(v, tuple):
            if v[0] <= 0:
                raise SpecError(f"the mpc engine searches {name} on a log scale: give a range with a positive "
                                "lower end, or a number")
            return math.log10(v[0]), math.log10(v[1])
        return (math.log10(v), math.log10(v)) if v > 0 else (-math.inf, -math.inf)
    qs, rs, ss = rng(w.q, "q"), rng(rho, "rho"), rng(w.sigma, "sigma")
    lo = np.array([-0.5, qs[0], rs[0], ss[0]])
    hi = np.array([len(hs) - 0.5, qs[1], rs[1], ss[1]])
    if len(hs) == 1:
        lo[0] = hi[0] = 0.0
    names = ["horizon index", "log10 q", "log10 rho", "log10 sigma"]
    user = (user_bound(), user_bound())
    kinds = [(INVARIANT, INVARIANT), user, user if "rho" in w.model_fields_set else (default_bound(2.0),) * 2, user]
    if isinstance(cfg.disturbance_noise, tuple):  # a fifth coordinate only when searched (fixed boxes stay as they were)
        lo = np.append(lo, math.log10(cfg.disturbance_noise[0]))
        hi = np.append(hi, math.log10(cfg.disturbance_noise[1]))
        names.append("log10 disturbance_noise")
        kinds.append(user)
    fixed_zero = ~np.isfinite(lo)
    lo[fixed_zero] = hi[fixed_zero] = 0.0  # a weight fixed at 0 (sigma: 0): coordinate unused
    return hs, names, lo, hi, fixed_zero, kinds


def mpc_space(problem: DesignProblem, cfg: "MPCConfig"):
    """The engine's box for an MPC: (names, lower, upper, kinds)."""
    _, names, lo, hi, _, kinds = _mpc_space(cfg, problem)
    return names, lo, hi, kinds


def synthesize_engine(problem: DesignProblem, cfg: "MPCConfig", warm: Design | None = None) -> Design:
    """Weights and horizon screened by their unconstrained law, finalists with the QP in the loop.

    The engine searches the box with the batch evaluator scoring each candidate's unconstrained
    linear law with the voltage clipped in the kernel (exact whenever no bound is active,
    an approximation of the QP when one is); the best ``finalists`` distinct candidates each get
    their OSQP rho (:func:`choose_osqp_rho`) and are then verified exactly with OSQP in the loop,
    and the best verified one is the design.
    """
    G = _plant(problem)
    hs, names, lo, hi, zero, kinds = _mpc_space(cfg, problem)
    preds = {N: Prediction(G.A, G.B, G.C, N) for N in hs}

    searched_wd = len(names) > 4

    def weights(X):
        k = np.clip(np.rint(X[:, 0]).astype(int), 0, len(hs) - 1)
        q, rho, sg = (np.where(zero[j], 0.0, 10.0 ** X[:, j]) for j in (1, 2, 3))
        wd = 10.0 ** X[:, 4] if searched_wd else np.full(len(X), fixed_disturbance_noise(cfg))
        return k, q, rho, sg, wd

    def batch_of(X):
        k, q, rho, sg, wd = weights(X)
        parts = [None] * len(X)
        for j in np.unique(k):
            idx = np.flatnonzero(k == j)
            b = mpc_linear_batch(problem, cfg, preds[hs[j]], q[idx], rho[idx], sg[idx], wd[idx])
            for t, i in enumerate(idx):
                parts[i] = tuple(a[t] for a in (b.A, b.Br, b.By, b.C, b.Dr, b.Dy, b.Baw))
        arrays = [np.stack([p[c] for p in parts]) for c in range(7)]
        return ControllerBatch(*arrays), np.zeros(len(X))

    res, settings, box = run_engine(problem, names, lo, hi, batch_of, cfg.engine, kinds=kinds,
                                    warm=warm_points(warm, len(names)))
    designs, seen = [], []
    for m_, x_ in [(res.merit, res.x)] + list(res.archive_best[1:]):
        if len(designs) >= cfg.finalists:
            break
        eff = (int(weights(x_[None, :])[0][0]), *np.round(x_[1:] / 0.05))  # same horizon, weights within 12 %
        if eff in seen:
            continue
        seen.append(eff)
        k, q, rho, sg, wd = (v[0] for v in weights(x_[None, :]))
        d = mpc_design(problem, cfg, hs[int(k)], float(q), float(rho), float(sg), float(wd))
        # OSQP's rho for this finalist's QPs: chosen by their iterations in the scenarios (choose_osqp_rho)
        orho, rec = choose_osqp_rho(problem, d)
        d = mpc_design(problem, cfg, hs[int(k)], float(q), float(rho), float(sg), float(wd), osqp_rho=orho,
                       rho_choice=rec)
        sat = observer_saturated_mode(cfg, G, float(wd))
        solver = engine_report(res, settings, box, x_, m_, problem,
                               screening="unconstrained law with the voltage clipped, in the kernel")
        designs.append(Design(d.family, dict(d.parameters, **sat), d.controller, d.anti_windup, d.num, d.den, solver,
                              "engine", runner=d.runner))
    # the synthesis stage runs every finalist with the QP in the loop and keeps the best verified one
    return replace(designs[0], alternatives=tuple(designs[1:]), choose="best")


def synthesize(problem: DesignProblem, tightening: Tightening = Tightening(), *, warm: Design | None = None,
               cache: dict | None = None) -> Design:
    """Search horizon and weights with the synthesis engine (finalists run with the QP in the loop; ``warm``: a
    design pool's last design, whose point and runners-up the local phase starts from)."""
    cfg: MPCConfig = problem.controller
    _plant(problem)
    cache = {} if cache is None else cache
    if "mpc-engine" not in cache:
        cache["mpc-engine"] = synthesize_engine(problem, cfg, warm)
    return cache["mpc-engine"]

