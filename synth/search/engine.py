"""The synthesis engine: global search, then local refinement, on the exact requirements.

A family describes its parameters as a box (:class:`SearchSpace`: names, bounds in search
coordinates, a map from a batch of points to controllers); :class:`synth.verify.batch.BatchEvaluator`
scores a batch of controllers against every requirement of the spec by its definition.
The engine then

1. **explores** the box with scipy's differential evolution (vectorised: a whole
   population per call, so the kernel simulates every candidate of a generation at once),
   the population seeded with a Latin hypercube sample plus the family's classical starting
   points, Deb's rule as a scalar (a feasible candidate always beats an infeasible one;
   among feasible ones the objective decides, among infeasible ones the total relative
   violation). With ``loop_first`` (a robust design's many plants: see
   :data:`synth.families.base.LOOP_FIRST_PLANTS`) the screen (the family's cut runs) leaves a
   candidate that misses a loop requirement (stability, margins, peaks: none needs a run)
   unsimulated: its run requirements count as undefined, so it ranks behind the candidates that
   meet the loop requirements, among its kind by its loop violation. Two thirds of a robust PID's
   candidates are such (2011 of 2928 measured on ipmc2-position-robust);
2. **refines** the best distinct candidates with a batched compass search (every
   coordinate's +/- step evaluated in one call, a longer stride after a success, steps halve
   when nothing improves), which suits a merit that is piecewise (STEPSPECS interpolation
   indices, crossovers that appear) and whose best points sit where several requirements are
   active at once (measured: it ended within 1 % of a long run more often than CMA-ES did);
   once it holds a feasible point of merit m, it asks the space for merits bounded against m
   (``SearchSpace.evaluate_below``): candidates that miss a loop requirement are not simulated,
   and the others run whole only when their runs cut m after each scenario's last event leave
   them a chance to beat m (a candidate known to be no better than m cannot be the move: the
   steps taken are those of exact merits, and :meth:`_Counted.best` scores exactly any bounded
   candidate that ranks among the best distinct points, so the runners-up are exact too);
3. returns the best candidate, the archive's statistics and every setting, for the family to
   verify exactly and certify.

Everything is seeded: the same spec gives the same design on every run. No wall-clock
limit exists anywhere (budgets are evaluation counts).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import differential_evolution

__all__ = ["SearchSpace", "EngineSettings", "EngineResult", "engine_search"]


@dataclass(frozen=True)
class SearchSpace:
    """A family's decision variables: names, box (search coordinates), and the map to controllers.

    Attributes
    ----------
    names : tuple of str
        Variable names as the certificate reports them (with their coordinate, e.g. ``log10 Kp``).
    lower, upper : ndarray
        Box bounds; a variable with lower == upper is fixed.
    evaluate : callable
        ``evaluate(X)`` with X of shape (S, d) -> merit (S,) (lower is better), e.g. the
        batch evaluator's merit of the controllers the points describe.
    starts : list of ndarray
        Points to include in the first population (classical tuning rules).
    screen : callable, optional
        A cheaper merit for the global phase (e.g. the scenarios cut short after their last
        step); the local phase and the result always use ``evaluate``.
    """

    names: tuple
    lower: np.ndarray
    upper: np.ndarray
    evaluate: object
    starts: list = field(default_factory=list)
    screen: object = None
    parts: list = field(default_factory=list)  # sub-boxes (lower, upper): the local phase starts in each of them too
    # ``evaluate_below(X, below)`` -> (merit, exact): ``evaluate`` where a point whose merit is ``below`` (a feasible
    # merit) or more may be left with only that known (``exact`` False: a loop requirement missed, or a lower bound
    # from the first part of the runs reaching ``below``), which is all a compass step from a point of merit
    # ``below`` needs of it; the local phase uses it once it holds a feasible point
    evaluate_below: object = None


    @property
    def free(self) -> np.ndarray:
        return self.upper > self.lower


@dataclass(frozen=True)
class EngineSettings:
    """Budgets of the engine (evaluation counts, never times) and its seed."""

    seed: int = 0
    population: int = 32
    generations: int = 40
    local_evaluations: int = 400
    local_starts: int = 3
    restarts: int = 1           # independent differential-evolution runs (each ``population`` x ``generations``)
    strategy: str = "best1bin"  # scipy's differential-evolution strategy
    loop_first: bool = False    # the space's screen leaves loop-infeasible candidates unsimulated (reported only)


@dataclass
class EngineResult:
    x: np.ndarray
    merit: float
    evaluations: int
    global_evaluations: int
    local_evaluations: int
    generations: int
    feasible_evaluations: int
    wall_s: float
    archive_best: list = field(default_factory=list)  # the best distinct points found, merit ascending
    screen_repeated: bool = False  # the screen found nothing feasible: the global phase ran again on whole runs
    warm: str | None = None  # "used": the local phase from the warm points found a feasible design, no global phase;
    #                          "fell back": it did not, and the global phase ran as without them; None: no warm points
    warm_evaluations: int = 0  # whole-run evaluations of the warm points and their local phase (part of the local ones)
    bounded_evaluations: int = 0  # local evaluations decided without whole runs (SearchSpace.evaluate_below)
    rescored_evaluations: int = 0  # of those, evaluated exactly afterwards: they ranked among the best distinct points


class _Counted:
    """Wraps a merit: clips into the box, counts, and keeps an archive of every point evaluated."""

    def __init__(self, space: SearchSpace, fn):
        self.space = space
        self.fn = fn
        self.X: list = []
        self.m: list = []
        self.exact: list = []
        self.bounded = 0   # evaluations whose merit was only bounded
        self.rescored = 0  # of those, evaluated exactly afterwards because they ranked among the best distinct points

    def __call__(self, X: np.ndarray, below=None) -> np.ndarray:
        """Merits of the points ``X``; with ``below`` (a feasible merit) those only known to be ``below`` or more
        may come back as lower bounds (never a compass move; archived as such, see :meth:`best`)."""
        X = np.clip(np.atleast_2d(np.asarray(X, float)), self.space.lower, self.space.upper)
        with np.errstate(all="ignore"):
            if below is None:
                m, exact = np.asarray(self.fn(X), float), np.ones(len(X), bool)
            else:
                m, exact = self.space.evaluate_below(X, below)
                m, exact = np.asarray(m, float), np.asarray(exact, bool)
                self.bounded += int(np.sum(~exact))
        m = np.where(np.isfinite(m), m, 1e300)
        self.X.append(X)
        self.m.append(m)
        self.exact.append(exact)
        return m

    def arrays(self):
        """Every point and its merit: the exact one, or a lower bound where the compass needed no more (see
        :meth:`best`, which makes its picks exact)."""
        return np.concatenate(self.X), np.concatenate(self.m)

    def best(self, k: int, scale) -> list:
        """Indices into :meth:`arrays` of the ``k`` best distinct points by exact merit, best first.

        A point picked on its lower bound is evaluated exactly and the pick repeated: a bound is at most the exact
        merit, so a point passed over on its bound is passed over on its exact merit too, and the picks are those of
        a search that scored every point exactly.
        """
        while True:
            X, m = self.arrays()
            exact = np.concatenate(self.exact)
            idx = _distinct_best(X, m, k, scale)
            redo = [j for j in idx if not exact[j]]
            if not redo:
                return idx
            with np.errstate(all="ignore"):
                mr = np.asarray(self.fn(X[redo]), float)
            self.rescored += len(redo)
            # write back into the per-call arrays
            starts = np.cumsum([0] + [len(a) for a in self.m])
            for j, v in zip(redo, np.where(np.isfinite(mr), mr, 1e300)):
                c = int(np.searchsorted(starts, j, side="right") - 1)
                self.m[c][j - starts[c]] = v
                self.exact[c][j - starts[c]] = True

    def known_feasible(self, feasible_below: float) -> int:
        """Evaluations whose exact merit is feasible (a bounded one is counted only once made exact)."""
        return int(sum(np.sum(e & (m < feasible_below)) for m, e in zip(self.m, self.exact)))


def _distinct_best(X, m, k, scale):
    order = np.argsort(m, kind="stable")
    out = []
    for i in order:
        if all(np.max(np.abs(X[i] - X[j]) / scale) > 0.05 for j in out):
            out.append(i)
        if len(out) >= k:
            break
    return out


def _latin_hypercube(n: int, d: int, rng) -> np.ndarray:
    """n points in [0, 1)^d, one in each of n equal strata of every coordinate (seeded Latin hypercube sampling)."""
    u = (np.argsort(rng.random((d, n)), axis=1).T + rng.random((n, d))) / n
    return u


def _local_compass(f, x0, m0, lo, hi, free, width, budget, bounded=False, feasible_below=np.inf):
    """Compass search from ``x0``: every free coordinate's +/- step in one batch; a step halves when none improves.

    With ``bounded`` (the space has ``evaluate_below``) the candidates are scored against the merit of ``x`` once
    it is feasible (below ``feasible_below``): a candidate whose merit is only known to be no better than ``x``'s
    could not have been the move, so the search takes the same steps as on exact merits.
    """
    x, m = x0.copy(), m0

    def h(C):
        return f(C, m if (bounded and m < feasible_below) else None)
    step = 0.05 * width
    E = np.eye(len(lo))[free]
    used = 0
    while used < budget and np.any(step[free] > 1e-6 * width[free]):
        C = np.clip(np.concatenate([x + step * E, x - step * E]), lo, hi)
        mc = h(C)
        used += len(C)
        j = int(np.argmin(mc))
        if mc[j] < m:
            move = C[j] - x
            x, m = C[j], float(mc[j])
            ext = np.clip(x + move, lo, hi)  # a longer stride in the direction that worked
            me = float(h(ext[None, :])[0])
            used += 1
            if me < m:
                x, m = ext, me
        else:
            step = step * 0.5
    return used


def engine_search(space: SearchSpace, settings: EngineSettings = EngineSettings(),
                  feasible_below: float = 1e6, warm=None) -> EngineResult:
    """Global (differential evolution) then local (compass) search of ``space`` (see the module docstring).

    Parameters
    ----------
    space : SearchSpace
    settings : EngineSettings
    feasible_below : float
        Merits below this are feasible designs (the evaluator's INFEASIBLE_BASE).
    warm : array_like (k, D), optional
        Points of an earlier search of a closely related problem (the same box, a few plants more: a design
        pool's round). They are scored on whole runs and the local phase starts from the best distinct of
        them; only when that finds no feasible point does the global phase run (as without them, the warm
        points kept in the archive).

    Returns
    -------
    EngineResult
        The best point, its merit, evaluation counts and the best distinct points found.
    """
    t0 = time.perf_counter()
    f = _Counted(space, space.evaluate)
    g = _Counted(space, space.screen) if space.screen is not None else f
    free = space.free
    lo, hi = space.lower, space.upper
    width = np.where(free, hi - lo, 1.0)
    d = int(np.sum(free))
    x_fixed = lo.copy()

    def full(Z):  # free coordinates (S, d) -> full points (S, D)
        X = np.repeat(x_fixed[None, :], Z.shape[0], axis=0)
        X[:, free] = Z
        return X

    def global_phase(h) -> int:
        runs = max(settings.restarts, 1)
        seeds = np.random.SeedSequence(settings.seed).spawn(2 * runs)
        pop = max(settings.population, 5)
        nit = 0
        for r in range(runs):
            # independent runs from different samples: one run can settle into the wrong basin, several rarely all do
            P = lo[free] + (hi[free] - lo[free]) * _latin_hypercube(pop, d, np.random.default_rng(seeds[2 * r]))
            for i, s0 in enumerate(space.starts[: pop // 2]):
                P[i] = np.clip(np.asarray(s0, float)[free], lo[free], hi[free])

            def de_f(Z):  # scipy's vectorised convention: Z has shape (d, S)
                return h(full(np.asarray(Z).T))

            res = differential_evolution(de_f, list(zip(lo[free], hi[free])), vectorized=True, updating="deferred",
                                         init=P, maxiter=settings.generations, popsize=1, tol=0.0, atol=0.0,
                                         mutation=(0.5, 1.0), recombination=0.9, polish=False,
                                         strategy=settings.strategy, rng=np.random.default_rng(seeds[2 * r + 1]))
            nit += int(res.nit)
        return nit

    def local_phase():
        # a compass search from each of the best distinct points (whole runs), and from the best of each sub-box
        if not (d and settings.local_evaluations > 0):
            return
        idx = f.best(settings.local_starts, width)
        X, m = f.arrays()
        for plo, phi in space.parts:
            inside = np.flatnonzero(np.all((X >= np.asarray(plo)) & (X <= np.asarray(phi)), axis=1))
            if inside.size and not any(np.all((X[j] >= plo) & (X[j] <= phi)) for j in idx):
                idx.append(int(inside[np.argmin(m[inside])]))
        per = settings.local_evaluations // max(len(idx), 1)
        for i in idx:
            _local_compass(f, X[i], float(m[i]), lo, hi, free, width, per, space.evaluate_below is not None,
                           feasible_below)

    gens = 0
    repeated = False
    warm_used, warm_state, n_warm = False, None, 0
    if warm is not None and d:
        # a design pool's round: the problem gained a few plants, so its best designs sit near the last round's;
        # the local phase from those settles it, and the global phase is the fallback when none of them leads to
        # a feasible design (then the search is the cold one, with the warm points in its archive)
        f(np.asarray(warm, float).reshape(-1, lo.size))
        local_phase()
        n_warm = sum(len(m) for m in f.m)
        warm_used = f.known_feasible(feasible_below) > 0
        warm_state = "used" if warm_used else "fell back"
    if d == 0:
        f(x_fixed[None, :])
    elif not warm_used:
        gens = global_phase(g)
        if g is not f and float(np.min(g.arrays()[1])) >= feasible_below:
            # nothing feasible on the cut runs: a loop slower than the cut cannot show that it settles, so every
            # candidate scores alike and the search has no direction (differential evolution then stops at once);
            # the global phase runs again on whole runs, where the requirements can be judged
            repeated = True
            gens += global_phase(f)
    n_screened = sum(len(m) for m in g.m) if g is not f else 0
    n_global = n_screened + (sum(len(m) for m in f.m) - n_warm if (repeated or g is f) and not warm_used else 0)
    n_whole_global = sum(len(m) for m in f.m)  # whole-run evaluations before the local phase
    if g is not f and g.X and not repeated and not warm_used:
        # the global phase's best distinct points, re-scored exactly: the local phase starts from these; with
        # sub-boxes named by the family (structurally different controllers), the best of each joins them
        Xg, mg = g.arrays()
        idx = _distinct_best(Xg, mg, max(3 * settings.local_starts, 8), width)
        for plo, phi in space.parts:
            inside = np.flatnonzero(np.all((Xg >= np.asarray(plo)) & (Xg <= np.asarray(phi)), axis=1))
            if inside.size:
                idx.append(int(inside[np.argmin(mg[inside])]))
        f(Xg[sorted(set(idx))])
    if not warm_used:
        local_phase()
    if not f.X:
        f(x_fixed[None, :])
    picks = f.best(8, width)  # the design first: the best exact merit (a bounded one is at least the compass's)
    X, m = f.arrays()
    i = picks[0]
    best = [(float(m[j]), X[j].copy()) for j in picks]
    n_exact = len(m)
    if warm_used:  # the warm points and their local phase: every evaluation a whole run
        n_all, n_local = n_exact, n_exact
    elif g is f:  # no screen: the global phase's evaluations are whole runs, the rest is the local phase
        n_all, n_local = n_exact, n_exact - n_global
    elif repeated:  # the screened phase, then a whole-run global phase, then the local phase (the warm points' too)
        n_all, n_local = n_screened + n_exact, n_exact - n_whole_global + n_warm
    else:  # the screened phase; every whole-run evaluation (re-scoring its best, the local phase) counts as local
        n_all, n_local = n_screened + n_exact, n_exact
    return EngineResult(x=X[i].copy(), merit=float(m[i]), evaluations=n_all, global_evaluations=n_global,
                        local_evaluations=n_local, generations=gens,
                        feasible_evaluations=f.known_feasible(feasible_below), wall_s=time.perf_counter() - t0,
                        archive_best=best, screen_repeated=repeated, warm=warm_state, warm_evaluations=n_warm,
                        bounded_evaluations=f.bounded, rescored_evaluations=f.rescored)
