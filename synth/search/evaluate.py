"""Every requirement of a spec, for a batch of linear controllers on a batch of plants at once.

This is the synthesis engine's evaluator and the Monte-Carlo verifier of uncertainty sets.
The definitions are the verifier's (:mod:`synth.verify.verifier`): the closed loop is the
numba kernel of :mod:`synth.sim.closedloop` (true saturation, back-calculation,
feedthrough), step metrics are STEPSPECS through the same compiled core
(:func:`synth.analysis.stepinfo.window_metrics`), stability is the spectral radius of the
full closed-loop realisation, zero steady-state error the exact DC gain of the loop, and
the phase margin the smallest |PM| over every gain crossover up to Nyquist. Only the
margins' frequency grid differs from the single-design verifier: it is fixed per plant
(dense, thickened around the plant's poles and zeros) instead of following each
controller's roots too, and each crossover found on it is refined on the exact loop
response (false position, to 1e-12 relative). The engine's final choice is verified once
more by :func:`synth.verify.verifier.verify`.

Dead time costs what it is: the kernel runs each plant's undelayed realisation behind a
delay line (:mod:`synth.sim.closedloop`), and the engine's merit (``evaluate(table=False)``)
takes a long-delay PID loop's poles from its characteristic polynomial z^N q1(z) - q2(z)
(:func:`_closed_loop`), with the eigenvalues of the whole closed-loop matrix wherever that
cannot decide; tables (``table=True``: Monte-Carlo verification) use the eigenvalues always.

One call evaluates B controllers on M plants and every scenario: B x M loops per scenario
in one kernel call (loops run in parallel). The result is a table of requirement values,
one column per requirement instance (plant, scenario, step, name), so the same call
serves the engine (total violation, objective) and Monte-Carlo verification (the verdict
and worst slack of each member). Requirements a proof of infeasibility entails
(``excused``) are reported but left out of the verdict, and an unreachable step out of the
objective.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numba
import numpy as np

from ..amplitude import derived_name, linear_range_scale, reach_scale, rung_scale, step_only
from ..analysis.margins import frequency_grid
from ..analysis.peaks import PEAK_NAMES, PeakBlock, stacked_peaks
from ..analysis.stepinfo import WINDOW_COLUMNS, window_metrics
from ..problem import DesignProblem
from ..requirements import SCENARIO, SSE_TOL_PCT, STEP, by_scope
from ..sim.closedloop import DiscreteSS, at_limit, delay_line_form, pad_ss, run_loops, tf_to_ss

__all__ = ["ControllerBatch", "BatchResult", "BatchEvaluator", "ModalResponse", "Column", "INFEASIBLE_BASE"]

_COL = {m: c for c, m in enumerate(WINDOW_COLUMNS)}
INFEASIBLE_BASE = 1e6  # merit of an infeasible candidate: above every feasible objective, plus its violation
UNDEFINED_VIOLATION = 10.0  # a requirement whose value is not finite (never settled, diverged) counts this much


@dataclass(frozen=True)
class ControllerBatch:
    """B linear controllers in the simulator's two-input form (inputs r and y_m, output u_cmd).

    Attributes
    ----------
    A : ndarray (B, m, m)
    Br, By, C, Baw : ndarray (B, m)
        Reference and measurement input vectors, output vector, back-calculation vector.
    Dr, Dy : ndarray (B,)
        Feedthrough from r and from y_m.
    feedback : object, optional
        ``feedback.at(rows, z)`` -> complex array: C_fb(z[i]) of controller ``rows[i]``, where
        u = -C_fb(z) y_m on the feedback path (the loop is L = C_fb G). Default: the modal
        form of the realisation (:class:`ModalResponse`).
    """

    A: np.ndarray
    Br: np.ndarray
    By: np.ndarray
    C: np.ndarray
    Dr: np.ndarray
    Dy: np.ndarray
    Baw: np.ndarray
    feedback: object = None

    @property
    def size(self) -> int:
        return self.A.shape[0]

    def take(self, rows) -> "ControllerBatch":
        """The controllers ``rows`` (their realisations; without ``feedback``, which only the loop requirements use)."""
        return ControllerBatch(self.A[rows], self.Br[rows], self.By[rows], self.C[rows], np.asarray(self.Dr)[rows],
                               np.asarray(self.Dy)[rows], self.Baw[rows])

    @classmethod
    def of(cls, controller: DiscreteSS, anti_windup) -> "ControllerBatch":
        """A batch of one linear controller (error-driven or two-input)."""
        from ..sim.closedloop import two_input
        B2, D2 = two_input(controller)
        m = controller.n
        A = np.asarray(controller.A, float).reshape(1, m, m)
        return cls(A, B2[None, :, 0].reshape(1, m), B2[None, :, 1].reshape(1, m),
                   np.asarray(controller.C, float).reshape(1, m), np.array([D2[0]]), np.array([D2[1]]),
                   np.asarray(anti_windup, float).reshape(1, m))


class ModalResponse:
    """C_fb(z) = -(C (zI - A)^-1 By + Dy) of every controller of a batch, from its eigen-decomposition.

    A basis too ill-conditioned for residues (a defective A) is evaluated by solving
    (zI - A) x = By point by point instead.
    """

    def __init__(self, batch: ControllerBatch):
        self.batch = batch
        self.m = batch.A.shape[1]
        self.modal = np.zeros(batch.size, bool)
        if self.m:
            lam, V = np.linalg.eig(batch.A)
            with np.errstate(all="ignore"):
                cond = np.linalg.cond(V)
            self.modal = np.isfinite(cond) & (cond < 1e8)
            self.lam = lam.astype(complex)
            self.res = np.zeros(lam.shape, complex)
            if np.any(self.modal):
                w = np.linalg.solve(V[self.modal], batch.By[self.modal][:, :, None].astype(complex))[:, :, 0]
                cv = np.einsum("bi,bij->bj", batch.C[self.modal].astype(complex), V[self.modal])
                self.res[self.modal] = cv * w

    def grid(self, z: np.ndarray) -> np.ndarray:
        """(B, F): every controller at every point of ``z``."""
        B = self.batch.size
        out = np.broadcast_to(-self.batch.Dy[:, None].astype(complex), (B, z.size)).copy()
        if not self.m:
            return out
        mod = np.flatnonzero(self.modal)
        if mod.size:
            part = np.zeros((mod.size, z.size), complex)
            _modal_sum(np.ascontiguousarray(self.res[mod]), np.ascontiguousarray(self.lam[mod]),
                       np.ascontiguousarray(z, complex), part)
            out[mod] -= part
        rest = np.flatnonzero(~self.modal)
        if rest.size:
            out[rest] = self.at(np.repeat(rest, z.size), np.tile(z, rest.size)).reshape(rest.size, z.size)
        return out

    def at(self, rows: np.ndarray, z: np.ndarray) -> np.ndarray:
        """C_fb of controller ``rows[i]`` at ``z[i]``."""
        b = self.batch
        out = -b.Dy[rows].astype(complex)
        if not self.m:
            return out
        mod = self.modal[rows]
        if np.any(mod):
            r = rows[mod]
            out[mod] -= np.sum(self.res[r] / (z[mod][:, None] - self.lam[r]), axis=1)
        nm = np.flatnonzero(~mod)
        if nm.size:  # one stacked solve: the same LAPACK solve per point, without a Python loop over the points
            k = rows[nm]
            M = z[nm][:, None, None] * np.eye(self.m) - b.A[k]
            x = np.linalg.solve(M, b.By[k].astype(complex)[:, :, None])[:, :, 0]
            out[nm] -= np.einsum("bi,bi->b", b.C[k].astype(complex), x)
        return out


@numba.njit(cache=True, parallel=True, error_model="numpy")
def _modal_sum(res, lam, z, out):
    """out[b, k] = sum_j res[b, j] / (z[k] - lam[b, j]): the residue sum of every controller at every point, fused
    (numpy's broadcast form builds the (B, m, F) reciprocals first: seven times slower on the engine's batches)."""
    for b in numba.prange(res.shape[0]):
        for k in range(z.size):
            s = 0j
            zk = z[k]
            for j in range(res.shape[1]):
                s += res[b, j] / (zk - lam[b, j])
            out[b, k] = s


@dataclass(frozen=True)
class Column:
    """One requirement instance of the table: where it is checked, its limit, and whether a proof excuses it."""

    plant: int            # index into the evaluator's plants
    scenario: str | None  # None for loop requirements
    step: int | None
    name: str
    kind: str             # "max": value <= limit; "min": value >= limit
    limit: float
    excused: bool = False


@dataclass
class BatchResult:
    """Per candidate: objective, total relative violation, feasibility; and the table of requirement values."""

    objective: np.ndarray
    violation: np.ndarray
    feasible: np.ndarray
    columns: list = field(default_factory=list)
    values: np.ndarray | None = None  # (B, len(columns))
    # (B,) bool: the merit is the exact one; False: with the ``below`` asked of evaluate, a lower bound that is
    # ``below`` or more; with ``skip_loop_infeasible`` alone, infeasible and left unsimulated. None: every merit exact
    exact: np.ndarray | None = None

    @property
    def merit(self) -> np.ndarray:
        """The engine's scalar (Deb's rule): the objective when feasible, else INFEASIBLE_BASE + violation."""
        obj = np.where(np.isfinite(self.objective), self.objective, INFEASIBLE_BASE / 2)
        return np.where(self.feasible, obj, INFEASIBLE_BASE + self.violation)

    def relative_slack(self) -> np.ndarray:
        """(B, K): how far inside each limit the value is, relative to the limit (negative: violated)."""
        lim = np.array([c.limit for c in self.columns], float)
        sgn = np.array([1.0 if c.kind == "max" else -1.0 for c in self.columns])
        with np.errstate(all="ignore"):
            s = sgn * (lim - self.values) / np.where(lim != 0, np.abs(lim), 1.0)
        return np.where(np.isnan(s), -np.inf, s)


def _viol(value, limit, kind):
    """How far a value misses its limit: log(1 + relative excess), 0 when met; not finite: UNDEFINED_VIOLATION.

    The logarithm keeps every miss ordered (a search among infeasible candidates needs a
    slope towards feasibility) without one large miss drowning the others.
    """
    value = np.asarray(value, float)
    with np.errstate(all="ignore"):
        if kind == "max":
            v = (value - limit) / max(abs(limit), 1e-300)
        else:
            v = (limit - value) / max(abs(limit), 1e-300)
        v = np.log1p(np.maximum(v, 0.0))
    return np.where(np.isfinite(v), v, UNDEFINED_VIOLATION)


@dataclass(frozen=True)
class _StepIndex:
    """A scenario's step metrics in the table: ``columns[n]`` holds metric ``metrics[n]`` of step ``steps[n]`` on
    plant ``plants[n]``; ``reached`` (M, W): the steps the objective counts."""

    columns: np.ndarray
    plants: np.ndarray
    steps: np.ndarray
    metrics: np.ndarray
    reached: np.ndarray


@dataclass
class _Scenario:
    name: str
    r: np.ndarray
    d: np.ndarray
    w: np.ndarray
    t: np.ndarray
    k0: np.ndarray
    k1: np.ndarray
    start: np.ndarray
    size: np.ndarray
    first: int
    req: object
    load: np.ndarray | None = None  # (1, N) V at the plant's input, or None
    lwin: tuple = ()                # load windows, samples relative to this run's start
    noise_std: float = 0.0
    rung: float | None = None  # an amplitude check: its multiple of the linear range (1: the linear rung)
    prefix: bool = False  # the scenario's first samples only (BatchEvaluator._prefix_scenarios): values are bounds


class BatchEvaluator:
    """Evaluate batches of controllers against every requirement of ``problem`` (see the module docstring).

    Parameters
    ----------
    problem : DesignProblem
    plants : sequence of Plant, optional
        The plants to check on (default: ``problem.members``).
    excused : iterable of (scenario, plant name, step or None, requirement)
        Requirements a proof of infeasibility entails (default: ``problem.excused``).
    unreachable : iterable of (scenario, plant name, step)
        Steps to or from a level no voltage holds, left out of the objective (default:
        ``problem.unreachable_steps``).
    """

    def __init__(self, problem: DesignProblem, plants=None, excused=None, unreachable=None,
                 screen_s: float | None = None):
        self.problem = problem
        self.screen_s = screen_s
        self.plants = list(problem.members if plants is None else plants)
        self.excused = set(problem.excused if excused is None else excused)
        self.unreachable = set(problem.unreachable_steps if unreachable is None else unreachable)
        self.Ts = problem.Ts
        # the whole realisation (dead time as shift-register states) for the closed-loop poles and DC gain; the
        # kernel runs the undelayed one behind a delay line (synth.sim.closedloop): a sample then costs the same
        # whatever the dead time, and gives the same numbers
        self.ss = [tf_to_ss(p.num, p.den) for p in self.plants]
        forms = [delay_line_form(G) for G in self.ss]
        n = max(1, max(G0.n for G0, _ in forms))
        padded = [pad_ss(G0, n) if G0.n else pad_ss(DiscreteSS(np.zeros((1, 1)), np.zeros(1), np.zeros(1), G0.D), n)
                  for G0, _ in forms]
        self.PA = np.stack([g.A for g in padded])
        self.PB = np.stack([g.B for g in padded])
        self.PC = np.stack([g.C for g in padded])
        self.PD = np.array([g.D for g in padded], float)
        self.PN = np.array([nd for _, nd in forms], np.int64)  # samples of input dead time per plant
        self.scenarios = []
        for sc in problem.scenarios:
            ws = sc.windows
            first = int(np.searchsorted(sc.t, min(ev.at_s for ev in sc.events) - 1e-9))
            # before anything happens (r = d = noise = 0) every state stays at zero: start the run there (exact).
            # One sample before the first event is kept, as the step metrics read the sample before a step.
            quiet = np.flatnonzero((sc.r != 0) | (sc.disturbance != 0) | (sc.noise != 0)
                                   | (sc.load != 0 if sc.load is not None else False))
            k_start = max(0, min(first, int(quiet[0]) if quiet.size else first) - 1)
            N = sc.t.size
            if screen_s is not None:  # screening: the last window cut to screen_s after its step
                last = max([w.k0 for w in ws] + [first] + [w.k0 for w in sc.load_windows])
                N = min(N, last + int(np.ceil(screen_s / self.Ts)) + 1)
            sl = slice(k_start, N)
            self.scenarios.append(_Scenario(
                sc.name, np.ascontiguousarray(sc.r[None, sl]), np.ascontiguousarray(sc.disturbance[None, sl]),
                np.ascontiguousarray(sc.noise[None, sl]), np.ascontiguousarray(sc.t[sl]),
                np.array([w.k0 - k_start for w in ws], np.int64),
                np.array([min(w.k1, N) - k_start for w in ws], np.int64),
                np.array([w.start for w in ws], float), np.array([w.size for w in ws], float), first - k_start,
                sc.requirements, None if sc.load is None else np.ascontiguousarray(sc.load[None, sl]),
                _shifted(sc.load_windows, k_start, N), sc.noise_std))
        # the amplitude checks (synth.amplitude): copies of the source scenario without noise, judged on its step
        # requirements; each run with the voltage limits divided by the rung's scale of its loop (homogeneity)
        self.reach = None
        lad = problem.amplitude
        if lad is not None and any(s.name == lad.source for s in self.scenarios):
            src = next(s for s in self.scenarios if s.name == lad.source)
            spec_src = next(s for s in problem.scenarios if s.name == lad.source)
            for c in (None,) + tuple(lad.multiples):
                self.scenarios.append(replace(src, name=derived_name(lad.source, c), w=np.zeros_like(src.w),
                                              req=step_only(src.req), rung=1.0 if c is None else float(c),
                                              load=None, lwin=(), noise_std=0.0))
            self.reach = np.array([reach_scale(p.dc_gain, spec_src.r, spec_src.disturbance, problem.u_min,
                                               problem.u_max) for p in self.plants])
        self._grids = {}
        self._plants_cache = {}
        self._index_cache = {}  # table positions of the run requirements, the columns' limits (fixed per evaluator)
        self.columns = self._columns()

    def _grid(self, i: int):
        """Frequency grid of plant i (dense, thickened at its poles and zeros) and G(z) on it."""
        if i not in self._grids:
            p = self.plants[i]
            f = frequency_grid(self.Ts, p.num, p.den, n=700)
            z = np.exp(2j * np.pi * f * self.Ts)
            self._grids[i] = (f, z, np.polyval(p.num, z) / np.polyval(p.den, z))
        return self._grids[i]

    def _columns(self) -> list:
        cols = []
        rq = self.problem.requirements
        for i, p in enumerate(self.plants):
            cols.append(Column(i, None, None, "closed_loop_stable", "max", 1.0))
            if rq.zero_steady_state_error:
                cols.append(Column(i, None, None, "zero_steady_state_error", "max", SSE_TOL_PCT))
            if rq.phase_margin_min is not None:
                cols.append(Column(i, None, None, "phase_margin", "min", rq.phase_margin_min))
            if rq.gain_margin_min is not None:
                cols.append(Column(i, None, None, "gain_margin", "min", rq.gain_margin_min))
            if rq.peak_sensitivity_max is not None:
                cols.append(Column(i, None, None, "peak_sensitivity", "max", rq.peak_sensitivity_max))
            if rq.crossover_max is not None:
                cols.append(Column(i, None, None, "crossover", "max", rq.crossover_max))
            cols += [Column(i, None, None, name, kind, lim) for name, kind, lim in _peak_limits(rq)]
            for sc in self.scenarios:
                s = sc.req
                if s.step_metrics:
                    for j in range(sc.k0.size):
                        for req in by_scope(STEP):
                            lim = getattr(s, req.field)
                            if lim is not None:
                                cols.append(Column(i, sc.name, j, req.name, req.kind, lim,
                                                   (sc.name, p.name, j, req.name) in self.excused))
                for req in by_scope(SCENARIO):
                    lim = getattr(s, req.field) if req.field else None
                    if lim is not None:
                        cols.append(Column(i, sc.name, None, req.name, req.kind, lim,
                                           (sc.name, p.name, None, req.name) in self.excused))
        return cols

    # ------------------------------------------------------------------
    def evaluate(self, batch: ControllerBatch, table: bool = False, skip_loop_infeasible: bool = False,
                 below: float | None = None) -> BatchResult:
        """Objective, violation and feasibility of every controller of ``batch`` on every plant.

        With ``table`` the values of every requirement instance are kept (``BatchResult.values``).
        With ``skip_loop_infeasible`` a controller that misses a loop requirement (stability, margins, peaks,
        crossover: none of them needs a run) on some plant is not simulated: its run requirements are undefined,
        so its merit is INFEASIBLE_BASE or more, as its exact merit is; for a search that holds a feasible point
        (the engine's local phase) the outcome is the same, at the cost of the runs of the feasible ones only.

        With ``below`` (a feasible merit: a settling time, s, of a ``fastest_settling`` problem) a controller is
        first run only until ``below`` after each scenario's last event (:meth:`_bounds`): on that prefix every run
        requirement's value, and the objective, is a lower bound of the exact one, so a controller whose bounded
        merit is ``below`` or more has an exact merit of ``below`` or more too, and is not run further. Only the
        others run whole (for any objective, a controller that misses a loop requirement is left unsimulated, as
        with ``skip_loop_infeasible``, its violation that of its loop requirements: a lower bound too). ``BatchResult.exact`` says which merits are exact; a search that only needs
        to know which candidates beat ``below`` (the engine's compass step) takes the same steps as on exact merits.
        """
        B = batch.size
        col_index = {(c.plant, c.scenario, c.step, c.name): k for k, c in enumerate(self.columns)}
        V = np.full((B, len(self.columns)), np.nan)
        excess = self._loop_columns(batch, V, col_index, table)
        run = np.arange(B)
        if below is not None and not below < INFEASIBLE_BASE:
            raise ValueError(f"below must be a feasible merit (< {INFEASIBLE_BASE:g}), got {below!r}")
        bounded = below is not None and self.bounds_runs()
        skip_loop_infeasible = skip_loop_infeasible or below is not None  # their merit is INFEASIBLE_BASE or more
        loop_viol = None
        if skip_loop_infeasible:
            loop_cols = [k for k, c in enumerate(self.columns) if c.scenario is None]
            loop_viol = self._violation(V, excess, loop_cols)
            run = np.flatnonzero(loop_viol <= 0.0)
        settle, other = np.zeros((len(self.plants), B)), np.zeros((len(self.plants), B))
        if bounded and run.size:
            # the prefix runs: the controllers whose bounded merit reaches ``below`` keep it (a lower bound)
            Vb, sb, ob = V[run].copy(), settle[:, run].copy(), other[:, run].copy()
            self._run_columns(batch.take(run), Vb, col_index, sb, ob, self._prefix_scenarios(below))
            lower = self._merit(Vb[None], {i: e[run] for i, e in excess.items()}, sb, ob)
            keep = lower >= below
            V[run[keep]], settle[:, run[keep]], other[:, run[keep]] = Vb[keep], sb[:, keep], ob[:, keep]
            run = run[~keep]
        if run.size == B:
            self._run_columns(batch, V, col_index, settle, other)
        elif run.size:
            Vr, sr, orr = V[run], settle[:, run], other[:, run]
            self._run_columns(batch.take(run), Vr, col_index, sr, orr)
            V[run], settle[:, run], other[:, run] = Vr, sr, orr
        viol = self._violation(V, excess, range(len(self.columns)))
        exact = None
        if skip_loop_infeasible:
            exact = np.zeros(B, bool)
            exact[run] = True
        if below is not None:  # an unsimulated loop-infeasible controller: its loop violation bounds the whole one
            unsimulated = loop_viol > 0.0
            viol[unsimulated] = loop_viol[unsimulated]
        return BatchResult(self._objective(settle, other), viol, viol <= 0.0, self.columns, V if table else None,
                           exact)

    def bounds_runs(self) -> bool:
        """Whether :meth:`evaluate` bounds merits on prefix runs (``below``): for a ``fastest_settling`` problem (the
        integral objectives are not bounded by a time)."""
        return self.problem.objective == "fastest_settling"

    def _objective(self, settle, other) -> np.ndarray:
        pr = self.problem
        return (settle if pr.objective == "fastest_settling" else other).max(axis=0) \
            if pr.objective in ("fastest_settling", "effort", "load_iae") else other.sum(axis=0)

    def _merit(self, V, excess, settle, other) -> np.ndarray:
        """(B,): :attr:`BatchResult.merit` of a table ``V`` (shape (1, B, K)) and its objectives."""
        viol = self._violation(V[0], excess, range(len(self.columns)))
        return BatchResult(self._objective(settle, other), viol, viol <= 0.0).merit

    def _prefix_scenarios(self, horizon_s: float) -> list:
        """The scenarios cut ``horizon_s`` (s) and two samples after their last event, each marked as a prefix
        (:class:`_Scenario` ``prefix``): their run requirements are then lower bounds of the exact ones (see
        :meth:`_run_columns`)."""
        out = []
        extra = int(np.ceil(horizon_s / self.Ts)) + 2
        for sc in self.scenarios:
            last = max([int(k) for k in sc.k0] + [sc.first] + [w.k0 for w in sc.lwin])
            N = min(sc.t.size, last + extra)
            if N >= sc.t.size:
                out.append(sc)
                continue
            out.append(replace(sc, r=sc.r[:, :N], d=sc.d[:, :N], w=sc.w[:, :N], t=sc.t[:N],
                               k1=np.minimum(sc.k1, N), load=None if sc.load is None else sc.load[:, :N],
                               lwin=tuple(replace(w, k1=min(w.k1, N)) for w in sc.lwin), prefix=True))
        return out

    def _loop_columns(self, batch: ControllerBatch, V, col_index, table: bool) -> dict:
        """Fill ``V``'s loop requirements (every plant); returns how far |L| exceeds 1 above ``crossover_max`` per
        plant (log |L|, nepers: the crossover's miss)."""
        pr = self.problem
        B, M = batch.size, len(self.plants)
        resp = batch.feedback if batch.feedback is not None else ModalResponse(batch)
        rq = pr.requirements
        excess = {}  # plant -> how far |L| exceeds 1 above crossover_max (log |L|, nepers): the crossover's miss
        blocks = []  # (plant, its stable rows, PeakBlock): the closed-loop peaks, refined together after the loop
        for i, G in enumerate(self.ss):
            pmax, T1 = _closed_loop(batch, G, exact=table, tf=(self.plants[i].num, self.plants[i].den))
            V[:, col_index[(i, None, None, "closed_loop_stable")]] = pmax
            stable = pmax < 1.0
            if rq.zero_steady_state_error:
                V[:, col_index[(i, None, None, "zero_steady_state_error")]] = np.where(stable, np.abs(1 - T1) * 100, np.inf)
            want = {k for k, f in (("phase_margin", rq.phase_margin_min), ("gain_margin", rq.gain_margin_min),
                                   ("peak_sensitivity", rq.peak_sensitivity_max), ("crossover", rq.crossover_max))
                    if f is not None} | {name for name, _, _ in _peak_limits(rq)}
            if want:
                f, z, Gz = self._grid(i)
                Cz = resp.grid(z)
                L = Cz * Gz[None, :]
                q = _loop_quantities(L, f, resp, self.plants[i], self.Ts, want, rq.crossover_max)
                if "crossover" in want:
                    excess[i] = q["crossover_excess"]
                for name in want & q.keys():
                    fill = _UNSTABLE_VALUE[name]
                    V[:, col_index[(i, None, None, name)]] = q[name] if fill is None else np.where(stable, q[name], fill)
                blocks += [(i, stable, b) for b in _peak_blocks(want, f, self.plants[i], Cz, Gz, rq.unmodelled_dynamics)]
        # every plant's peaks refined in one golden-section search (the same numbers as one plant at a time)
        peaks = stacked_peaks([b for _, _, b in blocks], resp.at, self.Ts)
        for (i, stable, b), v in zip(blocks, peaks):
            V[:, col_index[(i, None, None, b.name)]] = np.where(stable, v, _UNSTABLE_VALUE[b.name])
        return excess

    def _run_columns(self, batch: ControllerBatch, V, col_index, settle, other, scenarios=None) -> None:
        """Simulate every scenario (and amplitude check) of every plant and fill ``V``'s run requirements, the worst
        settling ``settle`` (M, B) and the other objectives' ``other`` (M, B) in place.

        ``scenarios``: these instead of the evaluator's (:meth:`_prefix_scenarios`). On a prefix every value is a
        lower bound of the whole run's: maxima, sums and counts over fewer samples; a step window the prefix cuts
        that is outside its band at the last sample settles no sooner than that sample (the exact settling time is
        then inf), and its rise time is bounded by 0; a load window's recovery likewise.
        """
        pr = self.problem
        B, M = batch.size, len(self.plants)
        # (M, B): algebraic loop without a solution (none with dead time: the feedthrough acts on u_{k-N})
        ill = ((1.0 - batch.Dy[None, :] * self.PD[:, None]) <= 0) & (self.PN[:, None] == 0)
        loops = self._loops(batch)
        s_lin = None
        for sc in (self.scenarios if scenarios is None else scenarios):
            if sc.rung is None:
                y, u, uc = self._simulate(loops, sc)  # (M*B, N), plant-major
            else:
                if s_lin is None:  # the source's linear run, once: every loop's linear range (of the whole run)
                    inf = np.full(M * B, np.inf)
                    whole = next(w for w in self.scenarios if w.name == sc.name) if sc.prefix else sc
                    s_lin = linear_range_scale(self._simulate(loops, whole, (-inf, inf))[2], pr.u_min, pr.u_max)
                scale = rung_scale(sc.rung, s_lin, np.repeat(self.reach, B))
                y, u, uc = self._simulate(loops, sc, (pr.u_min / scale, pr.u_max / scale))
            finite = np.all(np.isfinite(y), axis=1) & ~ill.reshape(-1)
            s = sc.req
            if sc.k0.size and s.step_metrics:
                nc = len(WINDOW_COLUMNS)
                out = np.empty((M * B, sc.k0.size, nc))
                window_metrics(sc.t, y, sc.k0, sc.k1, sc.start, sc.size, float(s.settling_band), out)
                if sc.prefix:
                    for j in np.flatnonzero(sc.k1 == sc.t.size):  # the windows the prefix cuts
                        col = out[:, j]
                        col[:, _COL["settling_time_s"]] = np.where(np.isinf(col[:, _COL["settling_time_s"]]),
                                                                   sc.t[-1] - sc.t[sc.k0[j]],
                                                                   col[:, _COL["settling_time_s"]])
                        col[:, _COL["rise_time_s"]] = np.where(np.isinf(col[:, _COL["rise_time_s"]]), 0.0,
                                                               col[:, _COL["rise_time_s"]])
                out[~finite] = np.inf
                out = out.reshape(M, B, sc.k0.size, nc)
                at = self._step_index(sc.name, sc.k0.size, col_index)
                V[:, at.columns] = out[at.plants, :, at.steps, at.metrics].T
                if at.reached.any():  # the worst settling of the steps in the objective, per plant
                    ts = np.where(at.reached[:, None, :], out[:, :, :, _COL["settling_time_s"]], -np.inf)
                    settle[:] = np.maximum(settle, np.max(ts, axis=2))
            fin = finite.reshape(M, B)
            per_plant = {}  # name -> (M, B): the scenario's requirements of one value per plant and controller
            if s.tracking_error_max is not None:
                te = np.max(np.abs(sc.r[:, sc.first:] - y[:, sc.first:]), axis=1).reshape(M, B)
                per_plant["tracking_error"] = np.where(fin, te, np.inf)
            if s.commanded_voltage_max is not None:
                cv = np.max(np.abs(uc), axis=1).reshape(M, B)
                per_plant["commanded_voltage"] = np.where(fin, cv, np.inf)
            if s.saturated_time_max is not None:
                st = (np.sum(at_limit(u, pr.u_min, pr.u_max), axis=1) * self.Ts).reshape(M, B)
                per_plant["saturated_time"] = np.where(fin, st, np.inf)
            rig = _rig_values(self, batch, sc, y, fin, M, B)
            for name, val in list(per_plant.items()) + list(rig.items()):
                rows = [(i, col_index[(i, sc.name, None, name)]) for i in range(M)
                        if (i, sc.name, None, name) in col_index]
                if rows:
                    i_, k_ = map(list, zip(*rows))
                    V[:, k_] = val[i_].T
            if pr.objective == "load_iae":
                if "load_iae_all" in rig:
                    other[:] = np.maximum(other, rig["load_iae_all"])
            elif pr.objective != "fastest_settling" and sc.rung is None:  # integral objectives: the spec's scenarios
                other[:] = _accumulate(pr.objective, other, sc, y, u, finite, self.Ts, M, B)

    def _step_index(self, scenario: str, steps: int, col_index) -> "_StepIndex":
        """Where a scenario's step metrics go in the table (cached: the columns are fixed)."""
        key = ("steps", scenario)
        if key not in self._index_cache:
            rows = [(col_index[(i, scenario, j, req.name)], i, j, _COL[req.metric])
                    for i in range(len(self.plants)) for j in range(steps) for req in by_scope(STEP)
                    if (i, scenario, j, req.name) in col_index]
            k, i, j, c = (np.array(v, np.int64) for v in zip(*rows)) if rows else [np.zeros(0, np.int64)] * 4
            reached = np.array([[(scenario, p.name, j) not in self.unreachable for j in range(steps)]
                                for p in self.plants], bool).reshape(len(self.plants), steps)
            self._index_cache[key] = _StepIndex(k, i, j, c, reached)
        return self._index_cache[key]

    def _violation(self, V, excess, columns) -> np.ndarray:
        """(B,): the total violation of ``columns`` (indices into the table) per controller (:func:`_viol`).

        Each column's term is computed for all columns at once; they are summed in column order (a cumulative sum:
        the same additions as one column after another)."""
        cols = np.asarray(list(columns), np.int64)
        B = V.shape[0]
        if not cols.size:
            return np.zeros(B)
        c = self._violation_terms()
        lim, sgn = c["limit"][cols], c["sign"][cols]
        X = V[:, cols]
        with np.errstate(all="ignore"):
            rel = sgn * (X - lim) / np.maximum(np.abs(lim), 1e-300)
            T = np.log1p(np.maximum(rel, 0.0))
        T = np.where(np.isfinite(T), T, UNDEFINED_VIOLATION)
        for pos in np.flatnonzero(c["special"][cols]):
            k = int(cols[pos])
            col, x = self.columns[k], X[:, pos]
            if col.name == "closed_loop_stable":
                T[:, pos] = np.where(x < 1.0, 0.0, UNDEFINED_VIOLATION + np.minimum(np.nan_to_num(x - 1.0, nan=10), 10.0))
            elif col.name == "zero_steady_state_error":
                T[:, pos] = np.where(x <= col.limit, 0.0, UNDEFINED_VIOLATION)
            elif col.plant in excess:  # the crossover: how far |L| exceeds 1 above its limit
                T[:, pos] = np.where(x <= col.limit, 0.0, np.minimum(excess[col.plant], UNDEFINED_VIOLATION) + 1e-3)
        T[:, c["excused"][cols]] = 0.0
        return np.cumsum(T, axis=1)[:, -1] + 0.0

    def _violation_terms(self) -> dict:
        if "violation" not in self._index_cache:
            cols = self.columns
            self._index_cache["violation"] = {
                "limit": np.array([c.limit for c in cols], float),
                "sign": np.array([1.0 if c.kind == "max" else -1.0 for c in cols]),
                "excused": np.array([c.excused for c in cols], bool),
                "special": np.array([c.name in ("closed_loop_stable", "zero_steady_state_error", "crossover")
                                     for c in cols], bool)}
        return self._index_cache["violation"]

    def _loops(self, batch: ControllerBatch) -> tuple:
        """Stacked plant and controller arrays of every (plant, controller) loop: plant-major rows."""
        B, M = batch.size, len(self.plants)
        key = B
        if self._plants_cache.get("B") != key:
            rep = lambda a: np.ascontiguousarray(np.repeat(a, B, axis=0))  # noqa: E731  each plant B times
            n = M * B
            self._plants_cache = {"B": key, "arrays": (rep(self.PA), rep(self.PB), rep(self.PC), np.repeat(self.PD, B),
                                                     np.full(n, self.problem.u_min), np.full(n, self.problem.u_max),
                                                     np.repeat(self.PN, B))}
        til = lambda a: np.ascontiguousarray(np.tile(a, (M,) + (1,) * (a.ndim - 1)))  # noqa: E731  controllers M times
        ctl = (til(batch.A), til(batch.Br), til(batch.By), til(batch.C), np.tile(np.asarray(batch.Dr, float), M),
               np.tile(np.asarray(batch.Dy, float), M), til(batch.Baw))
        return self._plants_cache["arrays"], ctl

    def _simulate(self, loops, sc: _Scenario, limits=None):
        """Every (plant, controller) loop of one scenario: rows plant-major (row = plant * B + candidate);
        ``limits``: (umin, umax) per row instead of the actuator's."""
        (PA, PB, PC, PD, umin, umax, PN), (A, Br, By, C, Dr, Dy, Baw) = loops
        if limits is not None:
            umin, umax = (np.ascontiguousarray(np.asarray(v, float)) for v in limits)
        return run_loops(PA, PB, PC, PD, A, Br, By, C, Dr, Dy, Baw, sc.r, sc.d, sc.w, umin, umax, PN, sc.load)


def _shifted(windows, k_start: int, N: int) -> tuple:
    """Load windows in the samples of a run that starts at ``k_start`` and ends at ``N`` (exclusive)."""
    from ..analysis.load import LoadWindow
    return tuple(LoadWindow(w.index, w.k0 - k_start, min(w.k1, N) - k_start, w.at_s, w.value) for w in windows)


def _rig_values(ev: "BatchEvaluator", batch: ControllerBatch, sc: _Scenario, y, fin, M: int, B: int) -> dict:
    """The rig requirements of one scenario, (M, B) per name: the verifier's definitions on the batch's runs.

    ``input_noise_rms``: noise_std x ||C S||_2 (:func:`synth.analysis.noise.h2_norms` on the closed loops from
    the measurement noise); ``peak_error``, ``iae``, ``recovery_time``: the worst load event
    (:func:`synth.analysis.load.load_metrics`); ``load_iae_all``: the worst load IAE for the objective.
    """
    out = {}
    s = sc.req
    if s.input_noise_rms_max is not None:
        from ..analysis.noise import loop_noise_h2
        v = np.empty((M, B))
        for i, G in enumerate(ev.ss):
            v[i] = sc.noise_std * loop_noise_h2(G, batch.A, batch.By, batch.C, np.asarray(batch.Dy, float))
        out["input_noise_rms"] = v
    if sc.lwin:
        from ..analysis.load import load_metrics
        lm = load_metrics(sc.t, sc.r, y, sc.lwin, ev.Ts, s.recovery_band)
        if sc.prefix:  # a window the prefix cuts, outside its band at the last sample: recovered no sooner than that
            rec = lm["recovery_time_s"]
            for j, w in enumerate(sc.lwin):
                if w.k1 >= sc.t.size:
                    rec[:, j] = np.where(np.isinf(rec[:, j]), sc.t[-1] - sc.t[w.k0], rec[:, j])
        bad = ~fin.reshape(-1)
        for name, key in (("peak_error", "peak_error"), ("iae", "iae"), ("recovery_time", "recovery_time_s")):
            w = np.max(lm[key], axis=1)
            w[bad] = np.inf
            out[name] = w.reshape(M, B)
        out["load_iae_all"] = out["iae"]
    return out


def _accumulate(objective, acc, sc, y, u, finite, Ts, M, B):
    """Objectives other than the worst settling time: per plant, summed over scenarios (effort: maximum)."""
    e = sc.r[:, sc.first:] - y[:, sc.first:]
    tt = sc.t[sc.first:] - sc.t[sc.first]
    if objective == "effort":
        v = np.max(np.abs(u), axis=1)
        return np.maximum(acc, np.where(finite, v, np.inf).reshape(M, B))
    if objective == "itae":
        v = np.sum(tt[None, :] * np.abs(e), axis=1) * Ts
    elif objective == "iae":
        v = np.sum(np.abs(e), axis=1) * Ts
    else:  # ise
        v = np.sum(e * e, axis=1) * Ts
    return acc + np.where(finite, v, np.inf).reshape(M, B)


def _loop_matrices(batch: ControllerBatch, G):
    """The linear closed loop of every controller with plant ``G`` (states [plant; controller]): A, Bc, Cy, Dyr, g.

    The batched form of :func:`synth.sim.closedloop.closed_loop_matrices` (g = 1 - Dy D, the
    algebraic loop's factor).
    """
    B, m = batch.A.shape[0], batch.A.shape[1]
    n = G.n
    Ap = np.asarray(G.A, float).reshape(n, n)
    Bp = np.asarray(G.B, float).reshape(n, 1)
    Cp = np.asarray(G.C, float).reshape(1, n)
    Dp = float(G.D)
    with np.errstate(all="ignore"):
        g = 1.0 - batch.Dy * Dp                                   # (B,)
        Ku_x = (batch.Dy / g)[:, None, None] * Cp[None]           # (B,1,n)
        Ku_c = batch.C[:, None, :] / g[:, None, None]             # (B,1,m)
        Ku_r = batch.Dr / g                                       # (B,)
        By = batch.By[:, :, None]                                 # (B,m,1)
        A = np.empty((B, n + m, n + m))
        A[:, :n, :n] = Ap[None] + Bp[None] @ Ku_x
        A[:, :n, n:] = Bp[None] @ Ku_c
        A[:, n:, :n] = By @ (Cp[None] + Dp * Ku_x)
        A[:, n:, n:] = batch.A + By @ (Dp * Ku_c)
        Bc = np.concatenate([Bp[None] * Ku_r[:, None, None], batch.Br[:, :, None] + By * (Dp * Ku_r)[:, None, None]],
                            axis=1)
        Cy = np.concatenate([np.broadcast_to(Cp[None], (B, 1, n)) + Dp * Ku_x, Dp * Ku_c], axis=2)
        Dyr = Dp * Ku_r
    return A, Bc, Cy, Dyr, g


# a loop with dead time of at least this many states (plant, shift register and controller) has its poles found by
# _delay_poles in the engine's merit: below it the eigenvalues of the closed-loop matrix cost less
_ROOTS_MIN_ORDER = 40
# ... when its controller has at most this many states (a PID has 2): the controller's characteristic polynomials
# come from its eigenvalues, exact to rounding for a small matrix only (an LQR's observer carries the plant's order)
_ROOTS_MAX_CONTROLLER = 4
# a loop is taken as stable by the root inclusion only this far inside the unit circle: the characteristic
# polynomial's coefficients carry the rounding of the controller's; closer to it, the eigenvalues decide
_ROOTS_MARGIN = 1e-9
# an unstable loop's radius is taken from the roots when the inclusion pins it this close (relative; the inclusion's
# radii carry a worst-case bound of the evaluation's rounding, the roots agree with the eigenvalues to about 1e-13)
_ROOTS_PIN = 1e-7


def _closed_loop(batch: ControllerBatch, G, exact: bool = True, tf=None):
    """Spectral radius of every closed loop (plant and controller states) and its DC gain from r to y.

    Parameters
    ----------
    batch : ControllerBatch
    G : DiscreteSS
        The plant's whole realisation (dead time as shift-register states).
    exact : bool
        True: every radius from the eigenvalues of the closed-loop matrix (the verifier's numbers).
        False (the engine's merit, which reads whether a loop is stable and, if not, by how much):
        a loop with dead time, many states, a small controller and a strictly proper undelayed
        plant whose poles :func:`_delay_poles` proves inside the unit circle (by 1e-9), or
        outside it with the largest modulus pinned within 1e-7 relative (a worst case of the
        evaluation's rounding; the roots agree with the eigenvalues to about 1e-13), gets that
        method's radius (O(N) work per root and iteration instead of O(N^3)) and its DC gain
        from the undelayed loop (z^-N = 1 at z = 1); every other loop as with ``exact``, so each
        stability decision is the eigenvalues' one.
    tf : tuple of ndarray, optional
        The plant's (num, den), needed for ``exact=False``.

    Returns
    -------
    pmax : ndarray (B,)
        Largest closed-loop pole modulus (inf where the loop is ill-posed or not finite).
    T1 : ndarray (B,)
        DC gain from r to y of the stable loops (NaN elsewhere).
    """
    B, m = batch.A.shape[0], batch.A.shape[1]
    n = G.n
    G0, N = (G.delay_form if G.delay_form is not None else (G, 0))
    fast = ((not exact) and N > 0 and tf is not None and n + m >= _ROOTS_MIN_ORDER and m <= _ROOTS_MAX_CONTROLLER
            and float(G0.D) == 0.0)
    pmax = np.full(B, np.inf)
    T1 = np.full(B, np.nan)
    with np.errstate(all="ignore"):
        if not fast:
            A, Bc, Cy, Dyr, g = _loop_matrices(batch, G)
            ok = np.all(np.isfinite(A), axis=(1, 2)) & (g > 0)
            if np.any(ok):
                pmax[ok] = np.max(np.abs(np.linalg.eigvals(A[ok])), axis=1)
        else:
            # the undelayed loop (n0 + m states) holds every number the whole one does: its matrix is finite when
            # that one is, and at z = 1 the delay is 1, so it gives the DC gain; the whole matrix only where the
            # eigenvalues decide
            A, Bc, Cy, Dyr, g = _loop_matrices(batch, G0)
            ok = np.all(np.isfinite(A), axis=(1, 2)) & (g > 0)
            if np.any(ok):
                rho, bound, low = _delay_poles(batch, tf, N, ok)
                # stable beyond doubt (every root proven inside the unit circle by a margin), or unstable beyond doubt
                # with the radius pinned by the inclusion: either way the eigenvalues would say the same
                stable = bound <= 1.0 - _ROOTS_MARGIN
                pinned = (low >= 1.0 + _ROOTS_MARGIN) & (bound - low <= _ROOTS_PIN * bound)
                proven = ok & (stable | pinned)
                pmax[proven] = rho[proven]
                todo = np.flatnonzero(ok & ~proven)
                if todo.size:
                    Af = _loop_matrices(_rows(batch, todo), G)[0]
                    fin = np.all(np.isfinite(Af), axis=(1, 2))
                    if np.any(fin):
                        pmax[todo[fin]] = np.max(np.abs(np.linalg.eigvals(Af[fin])), axis=1)
        good = ok & (pmax < 1.0)
        if np.any(good):
            I = np.eye(A.shape[1])[None]
            x = np.linalg.solve(I - A[good], Bc[good])
            T1[good] = (Cy[good] @ x)[:, 0, 0] + Dyr[good]
    return pmax, T1


def _rows(batch: ControllerBatch, idx: np.ndarray) -> ControllerBatch:
    """The controllers ``idx`` of a batch (realisations only)."""
    return ControllerBatch(batch.A[idx], batch.Br[idx], batch.By[idx], batch.C[idx], np.asarray(batch.Dr)[idx],
                           np.asarray(batch.Dy)[idx], batch.Baw[idx])


def _char_polys(M: np.ndarray) -> np.ndarray:
    """det(zI - M) of every matrix of a stack (B, m, m), descending powers, (B, m + 1): np.poly's, from eigenvalues."""
    B, m = M.shape[0], M.shape[1]
    c = np.zeros((B, m + 1), complex)
    c[:, 0] = 1.0
    if m:
        lam = np.linalg.eigvals(M)
        for k in range(m):  # np.poly's recursion, a(z) (z - lam_k), one root at a time
            c[:, 1:k + 2] = c[:, 1:k + 2] - lam[:, k:k + 1] * c[:, 0:k + 1]
    return c.real


def _delay_poles(batch: ControllerBatch, tf, N: int, rows: np.ndarray):
    """Closed-loop poles of a loop with N samples of dead time, from its characteristic polynomial.

    With the plant b(z) / (z^N a0(z)) (den normalised) and the controller's feedback path
    K(z) = Cc (zI - Ac)^-1 By + Dy = b_c(z) / a_c(z) (u = K y_m), the closed-loop matrix has
    det(zI - A_cl) = (z^N a0 a_c - b b_c) / (1 - Dy D): the return-difference identity, every
    mode included (a_c = det(zI - Ac), b_c = Dy a_c + a_c - det(zI - Ac - By Cc)). Its
    d = N + deg(a0 a_c) roots are found by Aberth-Ehrlich iteration (:func:`_aberth_delay`),
    each step O(d) per root with f = z^N q1 - q2 evaluated in O(deg q1) (no dense polynomial).

    Returns
    -------
    rho : ndarray (B,)
        Largest modulus of the roots found (NaN where not computed).
    bound : ndarray (B,)
        A proven upper bound on every root's modulus: the roots lie in the union of the disks
        |z - z_i| <= d |W_i| (W_i the Weierstrass correction; Carstensen's inclusion), the
        evaluation's rounding included. inf where not computed.
    low : ndarray (B,)
        A proven lower bound on the largest modulus (the largest approximation's disk, when it
        meets no other disk, holds exactly one root), -inf where there is none.
    """
    num, den = (np.asarray(v, float) for v in tf)
    num = np.trim_zeros(num, "f") / den[0]
    den = den / den[0]
    a0 = den[: den.size - N]
    idx = np.flatnonzero(rows)
    Ac = batch.A[idx]
    By = batch.By[idx]
    Cc = batch.C[idx]
    Dy = batch.Dy[idx]
    ac = _char_polys(Ac)
    acl = _char_polys(Ac + By[:, :, None] * Cc[:, None, :])
    bc = Dy[:, None] * ac + ac - acl
    q1 = np.stack([np.convolve(a0, ac[i]) for i in range(idx.size)])
    q2 = np.stack([np.convolve(num, bc[i]) for i in range(idx.size)])
    rho = np.full(rows.size, np.nan)
    bound = np.full(rows.size, np.inf)
    low = np.full(rows.size, -np.inf)
    r_, b_, l_ = np.empty(idx.size), np.empty(idx.size), np.empty(idx.size)
    fin = np.all(np.isfinite(q1), axis=1) & np.all(np.isfinite(q2), axis=1)
    _aberth_delay(np.ascontiguousarray(q1), np.ascontiguousarray(q2), int(N), 100, r_, b_, l_)
    rho[idx] = np.where(fin, r_, np.nan)
    bound[idx] = np.where(fin, b_, np.inf)
    low[idx] = np.where(fin, l_, -np.inf)
    return rho, bound, low


@numba.njit(cache=True)
def _eval_delay(q1, q2, N, z):
    """f(z) = z^N q1(z) - q2(z), f'(z), and a bound on the rounding error of the computed f (absolute)."""
    eps = 2.220446049250313e-16
    a = q1[0] + 0j
    da = 0j
    aa = abs(q1[0])
    az = abs(z)
    for k in range(1, q1.size):
        da = da * z + a
        a = a * z + q1[k]
        aa = aa * az + abs(q1[k])
    b = q2[0] + 0j
    db = 0j
    bb = abs(q2[0])
    for k in range(1, q2.size):
        db = db * z + b
        b = b * z + q2[k]
        bb = bb * az + abs(q2[k])
    # z^(N-1) by repeated squaring: at most 2 log2(N) products, each within sqrt(5) eps (a bound for the error term)
    p = 1.0 + 0j
    base = z
    e = N - 1
    steps = 0
    while e > 0:
        if e & 1:
            p *= base
            steps += 1
        e >>= 1
        if e:
            base *= base
            steps += 1
    zN1 = p
    zN = zN1 * z
    # Horner's error (gamma_2k of the sum of |terms|) for q1 and q2, the power's, and the final products and sum
    err = eps * (abs(zN) * aa * (4.0 * q1.size + 3.0 * (steps + 2)) + bb * (4.0 * q2.size + 2.0))
    return zN * a - b, N * zN1 * a + zN * da - db, err


@numba.njit(cache=True, parallel=True)
def _aberth_delay(q1, q2, N, maxit, rho, bound, low):
    """Roots of z^N q1(z) - q2(z) (q1[0] = 1) for every row: Aberth-Ehrlich, then Carstensen's inclusion radii.

    ``rho[b]``: the largest modulus found; ``bound[b]``: max_i |z_i| + d |W_i| (every root lies
    in one of those disks, whatever the iteration's convergence), inf when the approximations
    coincide or are not finite; ``low[b]``: |z_max| - d |W_max| when the disk of the largest
    approximation meets no other (it then holds exactly one root, so the spectral radius is at
    least that), else -inf.
    """
    eps = 2.220446049250313e-16
    for bi in numba.prange(q1.shape[0]):
        c1 = q1[bi]
        c2 = q2[bi]
        r = c1.size - 1
        d = N + r
        z = np.empty(d, np.complex128)
        # start on a circle of the roots' geometric-mean modulus, |q2(0)|^(1/d) (roots of a delay loop crowd there)
        R = abs(c2[c2.size - 1]) ** (1.0 / d) if c2[c2.size - 1] != 0 else 1.0
        R = min(max(R, 0.1), 10.0)
        for i in range(d):
            z[i] = R * np.exp(1j * (2.0 * np.pi * i / d + 0.4))
        done = np.zeros(d, np.bool_)
        for it in range(maxit):
            moved = False
            for i in range(d):
                if done[i]:
                    continue
                f, df, fe = _eval_delay(c1, c2, N, z[i])
                if abs(f) <= fe / 16.0:  # a root to working precision: f well inside its rounding
                    done[i] = True
                    continue
                ratio = f / df
                s = 0j
                for j in range(d):
                    if j != i:
                        s += 1.0 / (z[i] - z[j])
                w = ratio / (1.0 - ratio * s)
                z[i] -= w
                moved = True
                if abs(w) <= 4.0 * eps * abs(z[i]):
                    done[i] = True
            if not moved:
                break
        rad = np.empty(d)
        top = 0.0
        bnd = 0.0
        imax = 0
        for i in range(d):
            f, df, fe = _eval_delay(c1, c2, N, z[i])
            p = 1.0 + 0j
            for j in range(d):
                if j != i:
                    p *= z[i] - z[j]
            ap = abs(p)
            mz = abs(z[i])
            if not (ap > 0.0) or not np.isfinite(ap) or not np.isfinite(mz):
                bnd = np.inf
                top = np.nan
                break
            # |f| plus what its evaluation may have rounded away, so the disk holds the exact polynomial's root
            rad[i] = d * (abs(f) + fe) / ap
            bnd = max(bnd, mz + rad[i])
            if mz > top:
                top = mz
                imax = i
        lo = -np.inf
        if np.isfinite(bnd):
            # a disk disjoint from every other holds exactly one root: then the largest modulus is at least this
            alone = True
            for j in range(d):
                if j != imax and abs(z[imax] - z[j]) <= rad[imax] + rad[j]:
                    alone = False
                    break
            if alone:
                lo = abs(z[imax]) - rad[imax]
        rho[bi] = top
        bound[bi] = bnd
        low[bi] = lo


def _refine(f_lo, f_hi, g_lo, g_hi, fun, iters: int = 24):
    """Roots of ``fun`` in the brackets [f_lo, f_hi] (signs of g_lo, g_hi differ): Illinois false position, vectorised."""
    a, b, fa, fb = f_lo.copy(), f_hi.copy(), g_lo.copy(), g_hi.copy()
    side = np.zeros(a.size, int)  # -1: the last step replaced a, +1: it replaced b
    for _ in range(iters):
        with np.errstate(all="ignore"):
            c = b - fb * (b - a) / (fb - fa)
        c = np.where(np.isfinite(c) & (c > np.minimum(a, b)) & (c < np.maximum(a, b)), c, 0.5 * (a + b))
        fc = fun(c)
        repl_a = np.sign(fc) == np.sign(fa)
        # Illinois: when the same end is replaced twice in a row, halve the other end's value
        fb_kept = np.where(repl_a & (side == -1), fb / 2, fb)
        fa_kept = np.where(~repl_a & (side == 1), fa / 2, fa)
        a, fa = np.where(repl_a, c, a), np.where(repl_a, fc, fa_kept)
        b, fb = np.where(repl_a, b, c), np.where(repl_a, fb_kept, fc)
        side = np.where(repl_a, -1, 1)
        if np.all((np.abs(b - a) <= 1e-12 * np.maximum(np.abs(a), 1e-9)) | (np.abs(fc) <= 1e-14)):
            break
    return np.where(np.abs(fa) < np.abs(fb), a, b)


# an unstable loop's value of each loop requirement (None: the value as computed)
_UNSTABLE_VALUE = {"phase_margin": -np.inf, "gain_margin": -np.inf, "peak_sensitivity": np.inf, "crossover": None,
                   "complementary_peak": np.inf, "disk_margin": -np.inf, "noise_gain": np.inf,
                   "unmodelled_dynamics": np.inf}


def _horner(p, x):
    """np.polyval(p, x) for finite x, the same arithmetic from the leading coefficient on (no zeros_like, one
    product fewer): this runs once per refinement step of every loop quantity."""
    y = np.full_like(x, p[0])
    for c in p[1:]:
        y = y * x + c
    return y


def _peak_limits(rq) -> list:
    """(name, kind, engine limit) of the closed-loop peak requirements a spec asks (:mod:`synth.analysis.peaks`).

    ``unmodelled_dynamics`` holds when max |W T| < 1 strictly: its limit here is the largest double
    below 1, so a value of exactly 1 is infeasible for the engine as for the verifier.
    """
    out = []
    if rq.complementary_peak_max is not None:
        out.append(("complementary_peak", "max", rq.complementary_peak_max))
    if rq.disk_margin_min is not None:
        out.append(("disk_margin", "min", rq.disk_margin_min))
    if rq.noise_gain_max is not None:
        out.append(("noise_gain", "max", rq.noise_gain_max))
    if rq.unmodelled_dynamics is not None:
        out.append(("unmodelled_dynamics", "max", float(np.nextafter(1.0, 0.0))))
    return out


def _loop_quantities(L, f, resp, plant, Ts, want, crossover_max=None):
    """The loop requirements' values per row of L (on the grid ``f``), refined on the exact loop response.

    ``phase_margin``: smallest |PM| over every gain crossover, deg; ``gain_margin``: smallest |GM|
    over every phase crossover, dB; ``crossover``: the highest frequency with |L| >= 1, Hz (Nyquist if
    |L| >= 1 there). Only those in ``want``; the peaks (max |1/(1+L)|, PEAK_NAMES) are :func:`_peak_blocks`.
    """
    B = L.shape[0]
    num, den = plant.num, plant.den

    def loop(rows, fq):
        zq = np.exp(2j * np.pi * fq * Ts)
        return resp.at(rows, zq) * (_horner(num, zq) / _horner(den, zq))

    out = {}
    need_x = "phase_margin" in want or "crossover" in want
    if need_x:
        with np.errstate(all="ignore"):
            lm = np.log(np.abs(L))
        fin = np.isfinite(lm)
        bi, ki = np.nonzero(fin[:, :-1] & fin[:, 1:] & (np.sign(lm[:, :-1]) != np.sign(lm[:, 1:])))
        fc = np.zeros(0)
        if bi.size:
            with np.errstate(all="ignore"):
                fc = _refine(f[ki], f[ki + 1], lm[bi, ki], lm[bi, ki + 1], lambda x: np.log(np.abs(loop(bi, x))))
        if "phase_margin" in want:
            pm = np.full(B, np.inf)
            if bi.size:
                pmc = np.abs(np.remainder(np.degrees(np.angle(loop(bi, fc))), 360.0) - 180.0)
                np.minimum.at(pm, bi, pmc)
            out["phase_margin"] = pm
        if "crossover" in want:
            top = np.where(np.abs(L[:, 0]) >= 1, f[0], 0.0)
            if bi.size:
                np.maximum.at(top, bi, fc)
            out["crossover"] = np.where(np.abs(L[:, -1]) >= 1, f[-1], top)
            above = f > (crossover_max if crossover_max is not None else np.inf)
            with np.errstate(all="ignore"):
                out["crossover_excess"] = (np.maximum(np.max(np.where(above[None, :], lm, -np.inf), axis=1), 0.0)
                                           if np.any(above) else np.zeros(B))
    if "gain_margin" in want:
        gm = np.full(B, np.inf)
        im = np.imag(L)
        ok = np.isfinite(im)
        bi, ki = np.nonzero(ok[:, :-1] & ok[:, 1:] & (np.sign(im[:, :-1]) != np.sign(im[:, 1:])))
        if bi.size:
            fp = _refine(f[ki], f[ki + 1], im[bi, ki], im[bi, ki + 1], lambda x: np.imag(loop(bi, x)))
            Lp = loop(bi, fp)
            neg = np.real(Lp) < 0
            with np.errstate(all="ignore"):
                g = np.abs(-20 * np.log10(np.abs(Lp)))
            np.minimum.at(gm, bi[neg], g[neg])
        # at the Nyquist frequency L is real: a phase crossover there when it is negative (as the verifier counts)
        Ln = L[:, -1]
        with np.errstate(all="ignore"):
            gn = np.abs(20 * np.log10(np.abs(Ln)))
        gm = np.where(np.isfinite(Ln) & (np.real(Ln) < 0), np.minimum(gm, gn), gm)
        out["gain_margin"] = gm
    return out


def _peak_blocks(want, f, plant, C, G, unmodelled=None) -> list:
    """The closed-loop peaks ``want`` asks of one plant (max |1/(1+L)| and PEAK_NAMES), as blocks for
    :func:`synth.analysis.peaks.stacked_peaks`, which refines every plant's at once.

    ``C``, ``G``: the controllers' and the plant's responses on the grid ``f`` (Hz); ``unmodelled``: the
    weight of ``unmodelled_dynamics``.
    """
    band_top = plant.band_hz[1] if plant.band_hz is not None else None
    names = (["peak_sensitivity"] if "peak_sensitivity" in want else []) + [n for n in PEAK_NAMES if n in want]
    num, den = np.asarray(plant.num, float), np.asarray(plant.den, float)
    return [PeakBlock(n, C, G, f, num, den, *((unmodelled, band_top) if n == "unmodelled_dynamics" else ()))
            for n in names]
