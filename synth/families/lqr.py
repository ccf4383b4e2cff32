"""LQR family: the integrator-augmented discrete LQR with an observer of eq. (5-5).

Plant basis (``basis``): by default the controllable canonical realisation of the plant's discrete
transfer function (:func:`synth.sim.closedloop.tf_to_ss`), x(k+1) = A x + B u, y = C x. With that
basis Q = 0.001 I, R = 1 on ipmc-position-ct reproduces the published Ki = 0.031286 to
0.2 % (Section 5.4); Kx depends on the basis, which the dissertation does not state.
``basis: balanced`` realises a stable plant in its balanced coordinates instead
(:func:`synth.families.scales.balanced_realisation`). The canonical basis of a plant with poles
clustered near z = 1 and a small gain is badly scaled (ipmc1-force: C ~ 1e-5 N per state, a state
~ 3e5 times the input at DC), and Q's definiteness term 1e-9 I is then no longer negligible: it
weighs the states about 12 times more than q C'C weighs the output (at DC, q = 1.9e7), and the
controller's matrices span 1e-5..1e6. In balanced coordinates every state carries a share of the input-output energy
(each Hankel singular value on both gramians), so 1e-9 I is a regulariser again and the
controller's realisation is well conditioned.

Augmented system (5-5): [x; z](k+1) = [[A, 0], [CA, 1]] [x; z] + [B; CB] u - [0; 1] r,
z(k) = z(k-1) + y(k) - r(k-1). Control law (5-7): u = -Kx x_hat - Ki z.
Observer: prediction form x_hat(k+1) = A x_hat + B u + L (y - C x_hat), with poles at
the n slowest closed-loop poles divided by ``observer_factor`` (the dissertation's
"10 times faster": 0.1 E), or a steady-state Kalman gain from stated noise covariances.
The observer is driven by the *applied* (saturated) voltage through the anti-windup
vector, and the integrator can have back-calculation (gain Ka).

Weight selection (why not an NLP with the Riccati equation inside): the requirements are
checked by their exact definitions, which are piecewise in the weights (STEPSPECS
interpolation indices, the set of crossovers changes); only a few coordinates are free
(log-weights, the observer factor, the integrator's saturated-mode factor), so the
synthesis engine searches them directly, every candidate scored on every requirement.
Candidates are built for a whole batch at once (:func:`lqr_batch`: the DARE by doubling,
the observer gain by Ackermann's formula); the design itself by :func:`lqr_design`
(python-control's dlqr, scipy's place_poles), which agrees with the batch to ~1e-10.
"""
from __future__ import annotations

import math
from dataclasses import replace
from typing import Literal

import numpy as np
import scipy.linalg as sla
from pydantic import Field, model_validator

from ..errors import SpecError
from ..problem import DesignProblem
from ..sim.closedloop import DiscreteSS
from ..search.evaluate import INFEASIBLE_BASE, ControllerBatch
from ..strict import StrictModel
from .base import (INVARIANT, SAT_FACTOR_MAX, Design, EngineOptions, Tightening, default_bound, engine_report,
                   noise_figures, run_engine, user_bound, warm_points)
from .scales import balanced_realisation, plant_scales

__all__ = ["LQRConfig", "LQRWeights", "lqr_design", "lqr_gains", "lqr_controller", "lqr_space", "lqr_batch",
           "saturated_mode", "observer_noise", "synthesize", "synthesize_engine", "reference_design"]


class LQRWeights(StrictModel):
    """Q and R of the augmented LQR.

    ``structure: identity`` is Q = q I on [x; z] (the dissertation's); ``output`` is
    Q = diag(q C^T C, q_i) plus 1e-9 I for definiteness. A weight given as [low, high]
    is searched (log scale); a number is fixed. R is fixed (only ratios matter).
    """

    structure: Literal["identity", "output"] = "output"
    q: float | tuple[float, float] = (1e-4, 1e2)
    q_i: float | tuple[float, float] = (1e-6, 1e1)
    r: float = Field(default=1.0, gt=0)

    @model_validator(mode="after")
    def _ranges(self):
        for k in ("q", "q_i"):
            v = getattr(self, k)
            if isinstance(v, tuple):
                if not (0 < v[0] < v[1] and math.isfinite(v[1])):
                    raise ValueError(f"range of {k} must be [low, high] with 0 < low < high")
            elif not (v > 0 and math.isfinite(v)):
                raise ValueError(f"{k} must be positive")
        return self


class KalmanNoise(StrictModel):
    """Noise covariances for a steady-state Kalman observer: input (V^2) and measurement (unit^2)."""

    process: float = Field(gt=0)
    measurement: float = Field(gt=0)


class LQRConfig(StrictModel):
    """The ``controller:`` block of an LQR spec."""

    family: Literal["lqr"]
    weights: LQRWeights = LQRWeights()
    observer: Literal["poles", "kalman"] = "poles"
    observer_factor: float | tuple[float, float] = 10.0
    kalman: KalmanNoise | None = None
    anti_windup: float | Literal["auto"] = "auto"
    basis: Literal["canonical", "balanced"] = "canonical"
    engine: EngineOptions = EngineOptions(population=40, generations=45, local_evaluations=300, local_starts=2)

    @model_validator(mode="after")
    def _kalman(self):
        if self.observer == "kalman" and self.kalman is None:
            raise ValueError("observer: kalman needs 'kalman: {process: ..., measurement: ...}'")
        f = self.observer_factor
        lo, hi = (f, f) if not isinstance(f, tuple) else f
        if not (1 < lo <= hi <= 1000):
            raise ValueError("observer_factor must be in (1, 1000] (a number, or [low, high] to search)")
        if isinstance(self.anti_windup, float) and self.anti_windup < 0:
            raise ValueError("anti_windup gain Ka must not be negative")
        return self


def _plant_matrices(problem: DesignProblem, cfg: "LQRConfig | None" = None):
    """The plant (A, B, C) in the basis the LQR is designed in: ``cfg.basis`` (canonical when None)."""
    G = problem.plant_ss()
    if G.D != 0:
        raise SpecError(f"the lqr family needs a strictly proper plant; {problem.plant.name} has direct feedthrough "
                        f"D = {G.D:.4g}")
    A, B, C = G.A, G.B.reshape(-1, 1), G.C.reshape(1, -1)
    if cfg is not None and cfg.basis == "balanced":
        try:
            A, B, C = balanced_realisation(A, B, C)
        except ValueError as exc:
            raise SpecError(f"basis: balanced on {problem.plant.name}: {exc}; use basis: canonical") from None
    return A, B, C


def _basis_text(cfg: "LQRConfig") -> str:
    if cfg.basis == "balanced":
        return "balanced realisation of the discrete transfer function (equal diagonal gramians)"
    return "controllable canonical form of the discrete transfer function"


def _Q(weights: LQRWeights, q: float, qi: float, C: np.ndarray) -> np.ndarray:
    n = C.shape[1]
    if weights.structure == "identity":
        return q * np.eye(n + 1)
    Q = np.zeros((n + 1, n + 1))
    Q[:n, :n] = q * (C.T @ C) + 1e-9 * np.eye(n)
    Q[n, n] = qi
    return Q


def _slowest(E: np.ndarray, n: int) -> np.ndarray:
    """The n slowest of the n+1 closed-loop poles, dropping the fastest real one so pairs stay whole."""
    real = [i for i, p in enumerate(E) if abs(p.imag) < 1e-12]
    if real:
        drop = min(real, key=lambda i: abs(E[i]))
        return np.array([p for i, p in enumerate(E) if i != drop])
    # all complex (n + 1 even): replace the fastest pair by two real poles of the same magnitude
    order = np.argsort(np.abs(E))
    keep = [E[i] for i in order[2:]]
    return np.array(keep + [abs(E[order[0]])])[:n]


def lqr_gains(A, B, C, q: float, qi: float, cfg: "LQRConfig", factor: float, fast: bool = False):
    """State-feedback gain of the augmented LQR (5-5) and the observer gain, for weights (q, q_i).

    Returns (K, Kx, Ki, L, E, obs_poles, Q, R, Ai, Bi): K = [Kx, Ki] from the DARE (python-control's
    dlqr, or scipy's DARE directly with ``fast``), E the closed-loop poles, L the prediction-form
    observer gain (poles: the n slowest of E divided by ``factor``; or a steady-state Kalman gain).
    """
    n = A.shape[0]
    Ai = np.block([[A, np.zeros((n, 1))], [C @ A, np.ones((1, 1))]])
    Bi = np.vstack([B, C @ B])
    Q = _Q(cfg.weights, q, qi, C)
    R = np.array([[cfg.weights.r]])
    if not fast:
        import control as ct  # python-control's dlqr/dlqe for the design itself (the engine's batch uses fast)
    if fast:
        P = sla.solve_discrete_are(Ai, Bi, Q, R)
        K = np.linalg.solve(R + Bi.T @ P @ Bi, Bi.T @ P @ Ai)
        E = np.linalg.eigvals(Ai - Bi @ K)
    else:
        K, _, E = ct.dlqr(Ai, Bi, Q, R)
    K = np.asarray(K).reshape(1, n + 1)
    Kx, Ki = K[:, :n], float(K[0, n])
    if cfg.observer == "kalman":
        W = cfg.kalman.process * (B @ B.T) + 1e-12 * np.eye(n)
        V = np.array([[cfg.kalman.measurement]])
        if fast:
            Pk = sla.solve_discrete_are(A.T, C.T, W, V)
            Lt = Pk @ C.T @ np.linalg.inv(C @ Pk @ C.T + V)
        else:
            Lt, _, _ = ct.dlqe(A, np.eye(n), C, W, V)
        L = A @ np.asarray(Lt).reshape(n, 1)     # prediction form from the filter gain
        obs_poles = np.linalg.eigvals(A - L @ C)
    else:
        obs_poles = _slowest(np.asarray(E), n) / factor
        # place_poles wants distinct poles; separate repeated ones by a hair
        for i in range(1, len(obs_poles)):
            for j in range(i):
                if abs(obs_poles[i] - obs_poles[j]) < 1e-9:
                    obs_poles[i] *= (1 + 1e-6 * (i + 1))
        from scipy.signal import place_poles
        L = place_poles(A.T, C.T, obs_poles, method="YT").gain_matrix.T
    return K, Kx, Ki, L, E, obs_poles, Q, R, Ai, Bi


def lqr_controller(A, B, C, Kx, Ki, L, Ka: float):
    """The two-input (r, y) controller of the LQR with observer: (Ac, Bc, Cc, Dc, anti-windup vector).

    States [x_hat (n), z(k-1), r(k-1)]; the observer is driven by the applied voltage (the
    anti-windup vector carries B into x_hat), the integrator has back-calculation gain Ka.
    """
    n = A.shape[0]
    m = n + 2
    Ac = np.zeros((m, m))
    Ac[:n, :n] = A - B @ Kx - L @ C
    Ac[:n, n] = -B[:, 0] * Ki
    Ac[:n, n + 1] = B[:, 0] * Ki
    Ac[n, n] = 1.0
    Ac[n, n + 1] = -1.0
    Bc = np.zeros((m, 2))
    Bc[:n, 1] = (L - B * Ki)[:, 0]
    Bc[n, 1] = 1.0
    Bc[n + 1, 0] = 1.0
    Cc = np.concatenate([-Kx[0], [-Ki, Ki]])
    Dc = np.array([0.0, -Ki])
    # back-calculation: z(k) = z(k-1) + y(k) - r(k-1) - Ka (u - u_cmd), so that while the voltage is clamped the
    # integrator relaxes by the factor 1 - Ka Ki per sample (u_cmd = ... - Ki z)
    aw = np.concatenate([B[:, 0], [-Ka * 1.0, 0.0]])
    return Ac, Bc, Cc, Dc, aw


def lqr_design(problem: DesignProblem, q: float, qi: float, cfg: LQRConfig, method: str = "search",
               factor: float | None = None, Ka: float | None = None) -> Design:
    """The LQR-with-observer controller for weights (q, q_i) as a two-input (r, y) -> u design.

    Returns
    -------
    Design
        ``controller`` has states [x_hat (n), z(k-1), r(k-1)]; ``num``/``den`` is the
        feedback part -C_y(z), so L = (num/den) G is the loop broken at the plant input.
    """
    A, B, C = _plant_matrices(problem, cfg)
    if factor is None:
        factor = cfg.observer_factor if not isinstance(cfg.observer_factor, tuple) else cfg.observer_factor[1]
    K, Kx, Ki, L, E, obs_poles, Q, R, Ai, Bi = lqr_gains(A, B, C, q, qi, cfg, factor)
    Ka = float(cfg.anti_windup) if Ka is None else float(Ka)
    Ac, Bc, Cc, Dc, aw = lqr_controller(A, B, C, Kx, Ki, L, Ka)
    ss = DiscreteSS(Ac, Bc, Cc, Dc)
    # feedback part C_y(z) from y to u; the loop at the plant input is -C_y G
    import control as ct
    sys_y = ct.ss(Ac, Bc[:, 1:2], Cc.reshape(1, -1), Dc[1], problem.Ts)
    tf_y = ct.minreal(ct.ss2tf(sys_y), tol=1e-9, verbose=False)
    num = -np.asarray(tf_y.num[0][0], float)
    den = np.asarray(tf_y.den[0][0], float)
    params = {"K": [float(v) for v in K[0]], "Kx": [float(v) for v in Kx[0]], "Ki": Ki,
              "L": [float(v) for v in L[:, 0]], "Q": Q.tolist(), "R": R.tolist(), "q": float(q), "q_i": float(qi),
              "weights_structure": cfg.weights.structure, "observer": cfg.observer, "observer_factor": float(factor) if cfg.observer == "poles" else None,
              "observer_poles": [[float(p.real), float(p.imag)] for p in obs_poles],
              "controller_poles": [[float(p.real), float(p.imag)] for p in np.linalg.eigvals(Ai - Bi @ K)],
              "Ka": Ka, "plant_basis": _basis_text(cfg),
              "state_order": "x_hat (n), z(k-1), r(k-1)", **saturated_mode(Ac, aw, Cc),
              "observer_noise": observer_noise(A, C, L, problem.Ts, num, den)}
    return Design("lqr", params, ss, aw, num, den, {}, method)


def observer_noise(A, C, L, Ts: float, num, den) -> dict:
    """How the LQR's observer filters measurement noise: its bandwidth and the noise gains it implies.

    The prediction-form observer x_hat' = (A - L C) x_hat + B u + L y_m estimates y_hat = C x_hat;
    with u held, y_m -> y_hat is C (zI - A + L C)^-1 L, whose poles are the observer's. The faster
    those poles, the more of the measurement noise the estimate, and so the voltage, follows.

    Parameters
    ----------
    A, C : ndarray
        The plant in the controller's basis (n x n, 1 x n; output unit per state).
    L : ndarray
        Observer gain (n x 1), state per output unit.
    Ts : float
        Sample time, s.
    num, den : array_like
        The feedback path C_fb(z), u = -C_fb(z) y_m, V per output unit.

    Returns
    -------
    dict
        :func:`synth.families.base.noise_figures`: ``observer_poles_hz`` (Hz), ``bandwidth_hz`` (the
        fastest pole, Hz), ``fastest_time_constant_s`` (s), ``estimate_gain_dc``, ``estimate_gain_nyquist``
        (|y_hat / y_m|, dimensionless), ``feedback_gain_nyquist_V_per_unit`` (|C_fb(-1)|, V per output unit).
    """
    A, C, L = np.asarray(A, float), np.asarray(C, float).reshape(1, -1), np.asarray(L, float).reshape(-1, 1)
    return noise_figures(A - L @ C, L[:, 0], C[0], 0.0, Ts, num, den)


def saturated_mode(Ac, aw, Cc) -> dict:
    """The controller's own dynamics while the voltage is clamped: A_sat = Ac - aw Cc (u fixed, u_cmd = Cc xc + ...).

    For the LQR its eigenvalues are the observer's (A - L C, driven by the applied voltage), the
    integrator's 1 - Ka Ki and 0 (the stored reference): the behaviour is sound when A_sat is
    Schur (no winding up) with no negative real eigenvalue (no sample-to-sample over-correction).
    """
    ev = np.linalg.eigvals(np.asarray(Ac, float) - np.outer(aw, Cc))
    neg = [float(e.real) for e in ev if abs(e.imag) < 1e-12 and e.real < -1e-12]
    rho = float(np.max(np.abs(ev))) if ev.size else 0.0
    return {"saturated_mode_eigenvalues": [[float(e.real), float(e.imag)] for e in ev],
            "saturated_mode_spectral_radius": rho, "saturated_mode_negative_real": neg,
            "saturated_mode_sound": bool(rho < 1.0 and not neg)}


def lqr_space(problem: DesignProblem, cfg: "LQRConfig"):
    """The engine's box for the LQR: log10 q, log10 q_i, log10 observer factor, integrator saturated-mode factor.

    Returns ``(names, lower, upper, kinds)``. A weight the spec leaves out gets a default range in
    the plant's gain scale K0 (output unit per V, :func:`synth.families.scales.plant_scales`): q and
    q_i weigh the output error and its sum against R = r V^2, so their defaults (1e-4, 1e2) and
    (1e-6, 1e1) are divided by K0^2 (the committed finger designs, K0 about 0.25 mm/V, lie inside
    them; a force loop of 1e-3 N/V gets weights near 1e6), and either is moved out two decades at a
    time when a design lands on it. The observer factor's range is the spec's (fixed at 10 when
    it sets none); the saturated-mode cap is an invariant.
    """
    K, _ = plant_scales(problem)
    scale = 1.0 / max(abs(K), 1e-150) ** 2
    w = cfg.weights
    qr = _fixed_or_range(w.q) if "q" in w.model_fields_set else tuple(v * scale for v in w.q)
    qir = (_fixed_or_range(w.q_i) if "q_i" in w.model_fields_set else tuple(v * scale for v in w.q_i)) \
        if w.structure == "output" else (1.0, 1.0)
    fr = _fixed_or_range(cfg.observer_factor) if cfg.observer == "poles" else (10.0, 10.0)
    lo = np.array([math.log10(qr[0]), math.log10(qir[0]), math.log10(fr[0]), 0.0])
    hi = np.array([math.log10(qr[1]), math.log10(qir[1]), math.log10(fr[1]), SAT_FACTOR_MAX])
    names = ["log10 q", "log10 q_i", "log10 observer_factor", "integrator saturated-mode factor"]
    two_decades = default_bound(2.0)
    kinds = [(two_decades, two_decades) if "q" not in w.model_fields_set else (user_bound(), user_bound()),
             (two_decades, two_decades) if "q_i" not in w.model_fields_set else (user_bound(), user_bound()),
             (user_bound(), user_bound()) if "observer_factor" in cfg.model_fields_set else (INVARIANT, INVARIANT),
             (INVARIANT, INVARIANT)]
    if isinstance(cfg.anti_windup, float):
        lo[3] = hi[3] = cfg.anti_windup
        names[3] = "Ka"
    return names, lo, hi, kinds


def _dare_batch(A, B, Q, R, iters: int = 60):
    """Stabilising solutions P of the DARE for one (A, B, R) and a batch of Q (Bn, n, n): structure-preserving doubling.

    A_{k+1} = A_k W^-1 A_k, G_{k+1} = G_k + A_k W^-1 G_k A_k', H_{k+1} = H_k + A_k' H_k W^-1 A_k with
    W = I + G_k H_k, from A_0 = A, G_0 = B R^-1 B', H_0 = Q; H_k -> P quadratically.
    """
    Bn, n = Q.shape[0], A.shape[0]
    I = np.eye(n)[None]
    Ak = np.broadcast_to(A, (Bn, n, n)).copy()
    Gk = np.broadcast_to(B @ np.linalg.solve(R, B.T), (Bn, n, n)).copy()
    Hk = Q.copy()
    for _ in range(iters):
        W = I + Gk @ Hk
        WA = np.linalg.solve(W, Ak)
        WG = np.linalg.solve(W, Gk)
        H1 = Hk + np.swapaxes(Ak, 1, 2) @ Hk @ WA
        Gk = Gk + Ak @ WG @ np.swapaxes(Ak, 1, 2)
        Ak = Ak @ WA
        done = np.max(np.abs(H1 - Hk)) <= 1e-13 * max(np.max(np.abs(H1)), 1.0)
        Hk = H1
        if done:
            break
    return Hk


def lqr_batch(problem: DesignProblem, cfg: "LQRConfig", X: np.ndarray):
    """Controllers (as a ControllerBatch) and the extra violations (saturated mode) for the points X of lqr_space.

    The gains are those of :func:`lqr_gains` computed for the whole batch at once: the DARE by
    doubling (:func:`_dare_batch`), the observer (poles: the n slowest closed-loop poles divided
    by the factor) by Ackermann's formula, which for one output gives the unique gain that
    ``place_poles`` finds too. A Kalman observer, or an observability matrix too ill-conditioned
    for Ackermann, falls back to :func:`lqr_gains` one candidate at a time.
    """
    A, B, C = _plant_matrices(problem, cfg)
    X = np.atleast_2d(X)
    n = A.shape[0]
    m = n + 2
    Bn = X.shape[0]
    q = 10.0 ** X[:, 0]
    qi = q if cfg.weights.structure == "identity" else 10.0 ** X[:, 1]
    fac = 10.0 ** X[:, 2]
    Ai = np.block([[A, np.zeros((n, 1))], [C @ A, np.ones((1, 1))]])
    Bi = np.vstack([B, C @ B])
    R = np.array([[cfg.weights.r]])
    Q = np.stack([_Q(cfg.weights, qq, qqi, C) for qq, qqi in zip(q, qi)])
    bad = np.zeros(Bn)
    with np.errstate(all="ignore"):
        P = _dare_batch(Ai, Bi, Q, R)
        BtP = np.swapaxes(Bi, 0, 1)[None] @ P
        K = np.linalg.solve(R[None] + BtP @ Bi[None], BtP @ Ai[None])[:, 0, :]       # (Bn, n+1)
        E = np.linalg.eigvals(Ai[None] - Bi[None] @ K[:, None, :])
    Kx, Ki = K[:, :n], K[:, n]
    O = np.vstack([C @ np.linalg.matrix_power(A, k) for k in range(n)])
    use_ackermann = cfg.observer == "poles" and np.linalg.cond(O) < 1e10
    if use_ackermann:
        w = np.linalg.solve(O, np.eye(n)[:, -1])
        Apw = np.stack([np.linalg.matrix_power(A, k) @ w for k in range(n + 1)])  # A^k w, k = 0..n
    L = np.zeros((Bn, n))
    for i in range(Bn):
        if not (np.all(np.isfinite(K[i])) and np.all(np.isfinite(E[i])) and np.max(np.abs(E[i])) < 1):
            bad[i] = 10.0
            continue
        if use_ackermann:
            poles = _slowest(E[i], n) / fac[i]
            c = np.real(np.poly(poles))                   # z^n + c1 z^(n-1) + ... + cn
            L[i] = sum(c[n - k] * Apw[k] for k in range(n + 1))
        else:
            try:
                _, _, _, Li, _, _, _, _, _, _ = lqr_gains(A, B, C, q[i], qi[i], cfg, fac[i], fast=True)
                L[i] = Li[:, 0]
            except (np.linalg.LinAlgError, ValueError, ArithmeticError):
                bad[i] = 10.0
    Ka = (1.0 - X[:, 3]) / Ki if not isinstance(cfg.anti_windup, float) else X[:, 3]
    Ac = np.zeros((Bn, m, m))
    Bb = B[:, 0]
    Ac[:, :n, :n] = A[None] - Bb[None, :, None] * Kx[:, None, :] - L[:, :, None] * C[0][None, None, :]
    Ac[:, :n, n] = -Bb[None] * Ki[:, None]
    Ac[:, :n, n + 1] = Bb[None] * Ki[:, None]
    Ac[:, n, n] = 1.0
    Ac[:, n, n + 1] = -1.0
    Br = np.zeros((Bn, m))
    Br[:, n + 1] = 1.0
    By = np.zeros((Bn, m))
    By[:, :n] = L - Bb[None] * Ki[:, None]
    By[:, n] = 1.0
    Cc = np.concatenate([-Kx, -Ki[:, None], Ki[:, None]], axis=1)
    aw = np.zeros((Bn, m))
    aw[:, :n] = Bb[None]
    aw[:, n] = -Ka
    # saturated mode: eig(A - L C) (observer), 1 - Ka Ki (integrator), 0 (stored reference)
    with np.errstate(all="ignore"):
        ev = np.linalg.eigvals(A[None] - L[:, :, None] * C[0][None, None, :])
    lam_i = 1.0 - Ka * Ki
    rho = np.maximum(np.max(np.abs(ev), axis=1), np.abs(lam_i))
    neg = np.sum(np.where((np.abs(ev.imag) < 1e-12) & (ev.real < -1e-12), -ev.real, 0.0), axis=1) + \
        np.where(lam_i < 0, -lam_i, 0.0)
    bad = np.maximum(bad, np.maximum(rho - (1 - 1e-9), 0.0) + neg)
    ok = np.isfinite(Ac).all(axis=(1, 2)) & np.isfinite(bad) & (bad < 10)
    Ac[~ok] = 0.0
    bad = np.where(ok, np.nan_to_num(bad), 10.0)
    return ControllerBatch(Ac, Br, By, Cc, np.zeros(Bn), -Ki, aw), bad


def synthesize_engine(problem: DesignProblem, cfg: "LQRConfig", warm: Design | None = None) -> Design:
    """``method: engine`` (the default): the weights, observer speed and anti-windup by the synthesis engine.

    Every candidate is scored on every requirement by :class:`synth.search.evaluate.BatchEvaluator`;
    the saturated-mode matrix must be Schur with no negative real eigenvalue. The best
    candidate comes back with the runners-up as ``alternatives`` for the synthesis stage.
    """
    names, lo, hi, kinds = lqr_space(problem, cfg)
    res, settings, box = run_engine(problem, names, lo, hi, lambda X: lqr_batch(problem, cfg, X), cfg.engine,
                                    kinds=kinds, warm=warm_points(warm, len(names)))

    def build(x, merit):
        q = 10 ** x[0]
        qi = q if cfg.weights.structure == "identity" else 10 ** x[1]
        d0 = lqr_design(problem, q, qi, cfg, factor=10 ** x[2], Ka=0.0)
        Ka = (1.0 - x[3]) / d0.parameters["Ki"] if not isinstance(cfg.anti_windup, float) else float(x[3])
        d = lqr_design(problem, q, qi, cfg, method="engine", factor=10 ** x[2], Ka=Ka)
        return replace(d, solver=engine_report(res, settings, box, x, merit, problem))

    designs = [build(res.x, res.merit)] + [build(x, m) for m, x in res.archive_best[1:6] if m < INFEASIBLE_BASE]
    return replace(designs[0], alternatives=tuple(designs[1:]))


def _fixed_or_range(v):
    return (v, v) if not isinstance(v, tuple) else v


def synthesize(problem: DesignProblem, tightening: Tightening = Tightening(), *, warm: Design | None = None,
               cache: dict | None = None) -> Design:
    """Choose the weights, observer speed and anti-windup of the LQR by the synthesis engine (``warm``: a design
    pool's last design, whose point and runners-up the local phase starts from)."""
    cfg: LQRConfig = problem.controller
    _plant_matrices(problem, cfg)
    cache = {} if cache is None else cache
    if "lqr-engine" not in cache:
        cache["lqr-engine"] = synthesize_engine(problem, cfg, warm)
    return cache["lqr-engine"]


def reference_design(problem: DesignProblem, ref) -> Design:
    """A published controller for comparison: an LQR by its weights, or a PID/transfer function."""
    if getattr(ref, "lqr", None) is not None:
        w = ref.lqr
        cfg = LQRConfig(family="lqr", weights=LQRWeights(structure="identity", q=w.q, q_i=w.q, r=w.r),
                        observer_factor=w.observer_factor, anti_windup=0.0)
        d = lqr_design(problem, w.q, w.q, cfg, method="published", factor=w.observer_factor)
        return Design("published-lqr", d.parameters, d.controller, d.anti_windup, d.num, d.den,
                      {"backend": "published"}, "published")
    from .pid import reference_design as pid_ref
    return pid_ref(problem, ref)
