"""What every controller family shares: the design it returns, the engine's options, the run of the engine.

A family is one module with a configuration model (the ``controller:`` block of a spec,
discriminated by ``family``), a ``synthesize(problem, tightening, warm=, cache=) -> Design``
function and, for the engine, ``space(problem) -> (names, lower, upper)``; it is registered by
one line in :data:`synth.families.REGISTRY`. Families share the simulator, the batch
evaluator and the verifier; they differ only in their parameters and their realisation.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from pydantic import Field

from ..problem import DesignProblem
from ..quantities import Seconds
from ..sim.closedloop import DiscreteSS
from ..strict import StrictModel

__all__ = ["Design", "Tightening", "EngineOptions", "SAT_FACTOR_MAX", "run_engine", "engine_report", "warm_points", "Bound",
           "SearchBox", "BOUND_TOL", "MAX_BOX_EXTENSIONS", "bounds_hit", "default_bound", "user_bound", "INVARIANT",
           "noise_figures"]

SAT_FACTOR_MAX = 0.98  # largest saturated-mode factor the engine searches with anti_windup: auto
BOUND_TOL = 0.01        # a coordinate within this fraction of its box's width of a bound is "on" it
MAX_BOX_EXTENSIONS = 3  # a default bound is moved out at most this many times (the stated limit)


@dataclass(frozen=True)
class Bound:
    """What one side of a coordinate's box is: ``default`` (the family chose it from the plant's scales: moved
    out by ``step`` when a design lands on it, at most :data:`MAX_BOX_EXTENSIONS` times), ``user`` (the spec set
    it: reported when a design lands on it, never moved) or ``invariant`` (a property the family keeps, such as
    the saturated-mode factor's cap or a listed horizon: neither moved nor reported)."""

    kind: Literal["default", "user", "invariant"]
    step: float = 0.0  # one extension, in the coordinate's unit (decades for log10 coordinates)


INVARIANT = Bound("invariant")


def default_bound(step: float) -> Bound:
    """A bound the family chose, moved out by ``step`` (coordinate units) when a design lands on it."""
    return Bound("default", float(step))


def user_bound() -> Bound:
    """A bound the spec set."""
    return Bound("user")


@dataclass
class SearchBox:
    """The box the engine finally searched: bounds after every extension, and the record of each extension."""

    names: list
    lower: np.ndarray
    upper: np.ndarray
    kinds: list                                      # (lower Bound, upper Bound) per coordinate
    extensions: list = field(default_factory=list)   # {"coordinate", "side", "from", "to", "round"} dicts

    def report(self, x) -> dict:
        """The certificate's record of the box around the design at ``x``: extensions and the bounds it is on."""
        return {"extensions": list(self.extensions), "extension_limit": MAX_BOX_EXTENSIONS,
                "bound_tolerance": BOUND_TOL, "bounds_hit": bounds_hit(self.names, self.lower, self.upper, self.kinds,
                                                                      x, self.extensions)}


def _on(x: float, bound: float, width: float) -> bool:
    return width > 0 and abs(x - bound) <= BOUND_TOL * width


def bounds_hit(names, lower, upper, kinds, x, extensions=()) -> list:
    """The box bounds design point ``x`` lies on (within :data:`BOUND_TOL` of the width): every bound the
    spec set, and every default bound still hit after its extensions (the limit reached). Invariant caps and
    fixed coordinates are not box bounds and are never listed."""
    out = []
    moved = {}
    for e in extensions:
        moved[(e["coordinate"], e["side"])] = moved.get((e["coordinate"], e["side"]), 0) + 1
    for i, name in enumerate(names):
        w = float(upper[i] - lower[i])
        for side, b, kind in (("lower", lower[i], kinds[i][0]), ("upper", upper[i], kinds[i][1])):
            if kind.kind == "invariant" or not _on(float(x[i]), float(b), w):
                continue
            if kind.kind == "user":
                why = "the spec sets this bound: a wider box may give a better design"
            else:
                why = (f"a default bound, moved out {moved.get((name, side), 0)} time(s), the limit "
                       f"{MAX_BOX_EXTENSIONS}: a wider box (set in the spec) may give a better design")
            out.append({"coordinate": name, "side": side, "bound": float(b), "value": float(x[i]), "kind": kind.kind,
                        "note": why})
    return out


@dataclass(frozen=True)
class Tightening:
    """Margins the verify-and-refine loop adds to the optimiser's constraints.

    Fractions shrink a bound (``overshoot`` 0.1 turns 20 % into 18 %); ``phase_margin_deg``
    is added to the required margin; ``settling_target_s`` replaces the settling-time
    bound inside the optimiser when the objective pushes settling down.
    """

    overshoot: float = 0.03
    rise_time: float = 0.03
    settling_time: float = 0.03
    band: float = 0.05
    tracking_error: float = 0.05
    phase_margin_deg: float = 0.5
    settling_target_s: float | None = None
    round: int = 0


@dataclass(frozen=True)
class Design:
    """A controller chosen by a family, in a form the shared verifier can simulate.

    Attributes
    ----------
    family : str
        Family name (registry key).
    parameters : dict
        The family's parameters as the certificate reports them (units in the family's docs).
    controller : DiscreteSS
        Error-to-voltage controller at the plant's sample time.
    anti_windup : ndarray
        Back-calculation injection vector (added to the controller state update times u - u_cmd).
    num, den : ndarray
        C(z) in descending powers of z, for loop analysis.
    solver : dict
        Backend, status, iterations, wall seconds and anything else worth reporting.
    """

    family: str
    parameters: dict
    controller: DiscreteSS
    anti_windup: np.ndarray
    num: np.ndarray
    den: np.ndarray
    solver: dict = field(default_factory=dict)
    method: str = ""
    runner: object = None  # a nonlinear law (e.g. MPC) run sample by sample instead of ``controller``
    # runners-up for the synthesis stage to verify exactly; ``choose``: "first" takes the first that passes
    # (the order is the engine's), "best" verifies them all and takes the passing one that settles fastest
    alternatives: tuple = field(default=(), compare=False, repr=False)
    choose: str = "first"


# With this many plants in synthesis the engine's global phase ranks the candidates that miss a loop requirement behind
# the others without simulating them (``EngineOptions.loop_first``). Measured on fresh designs: ipmc2-position-robust
# (5 plants) gave 1.403 s against 1.443 s with no design-pool round, its solve 12.8 s against 26.3 s, and
# ipmc1-position-robust the same design in 14.5 s against 16.9 s; on every spec, ipmc1-position-pid (one plant) gave
# 1.624 s against 1.516 s.
LOOP_FIRST_PLANTS = 4


class EngineOptions(StrictModel):
    """Budgets of the synthesis engine (evaluation counts; see :mod:`synth.search.engine`)."""

    seed: int = Field(default=0, ge=0, le=2**32 - 1)
    population: int = Field(default=48, ge=5, le=1000)
    generations: int = Field(default=60, ge=0, le=10000)
    local_evaluations: int = Field(default=400, ge=0, le=100000)
    local_starts: int = Field(default=3, ge=1, le=20)
    restarts: int = Field(default=1, ge=1, le=20, description="independent differential-evolution runs")
    strategy: Literal["best1bin", "rand1bin", "currenttobest1bin", "best2bin", "rand2bin", "randtobest1bin"] = "best1bin"
    screen_s: Seconds | None = Field(default=3.0, description="global phase: runs cut this long after their last "
                                     "step (the local phase and the result use the whole runs); null: whole runs")
    loop_first: bool | None = Field(default=None, description="global phase: a candidate that misses a loop "
                                    "requirement is not simulated and ranks behind those that meet them; null: so "
                                    f"with {LOOP_FIRST_PLANTS} or more plants in synthesis (a robust design's)")


def screens_loop_first(options: EngineOptions, plants: int) -> bool:
    """Whether the engine's global phase leaves loop-infeasible candidates unsimulated (``options.loop_first``; unset:
    with :data:`LOOP_FIRST_PLANTS` or more ``plants`` in synthesis)."""
    return options.loop_first if options.loop_first is not None else plants >= LOOP_FIRST_PLANTS


def run_engine(problem: DesignProblem, names, lower, upper, batch_of, options: EngineOptions, starts=(), parts=(),
               kinds=None, warm=None):
    """Search a family's box with the synthesis engine on the exact batch evaluator.

    A design that lands on a default bound (``kinds``; within :data:`BOUND_TOL` of the box's width)
    is searched again with that bound moved out by its step, from the design found, at most
    :data:`MAX_BOX_EXTENSIONS` times per bound; the returned box is the final one.

    Parameters
    ----------
    problem : DesignProblem
    names, lower, upper :
        The box (see :class:`synth.search.engine.SearchSpace`).
    batch_of : callable
        ``batch_of(X)`` -> (ControllerBatch, extra) for points X (S, d): the controllers, and a
        violation (S,) of family-specific requirements (e.g. the saturated-mode factor), 0 when met.
    options : EngineOptions
    starts : sequence of ndarray
        Points for the first population.
    parts : sequence of (lower, upper)
        Sub-boxes of structurally different controllers: the local phase also starts from the best
        point found in each of them.
    kinds : sequence of (Bound, Bound), optional
        What each coordinate's lower and upper bounds are (default: every bound invariant, never moved).
    warm : ndarray (k, D), optional
        The points of the last design-pool round (:func:`warm_points`): the engine's local phase starts from them
        and its global phase runs only when they lead to no feasible design (:func:`synth.search.engine.engine_search`).

    Returns
    -------
    (EngineResult, EngineSettings, SearchBox)
    """
    from ..search.engine import EngineSettings, SearchSpace, engine_search
    from ..search.evaluate import INFEASIBLE_BASE, BatchEvaluator
    exact = BatchEvaluator(problem)
    screen = BatchEvaluator(problem, screen_s=options.screen_s) if options.screen_s else None

    def merit(X, ev=exact, skip=False):
        batch, extra = batch_of(np.atleast_2d(X))
        m = ev.evaluate(batch, skip_loop_infeasible=skip).merit
        return np.where(extra > 0, np.maximum(m, INFEASIBLE_BASE) + extra, m)

    def merit_below(X, below):  # SearchSpace.evaluate_below: the exact evaluator, merits bounded against ``below``
        batch, extra = batch_of(np.atleast_2d(X))
        res = exact.evaluate(batch, below=below)
        return np.where(extra > 0, np.maximum(res.merit, INFEASIBLE_BASE) + extra, res.merit), \
            res.exact if res.exact is not None else np.ones(len(extra), bool)

    loop_first = screens_loop_first(options, len(problem.members))
    settings = EngineSettings(seed=options.seed, population=options.population, generations=options.generations,
                              local_evaluations=options.local_evaluations, local_starts=options.local_starts,
                              strategy=options.strategy, restarts=options.restarts, loop_first=loop_first)
    lower, upper = np.array(lower, float), np.array(upper, float)
    kinds = list(kinds) if kinds is not None else [(INVARIANT, INVARIANT)] * len(names)
    box = SearchBox(list(names), lower, upper, kinds)
    starts, parts = list(starts), list(parts)
    count = {}
    for rnd in range(MAX_BOX_EXTENSIONS + 1):
        space = SearchSpace(tuple(names), box.lower.copy(), box.upper.copy(), merit, starts,
                            (lambda X: merit(X, screen, loop_first)) if screen is not None else None, parts,
                            merit_below)
        res = engine_search(space, settings, INFEASIBLE_BASE, warm)
        if rnd == MAX_BOX_EXTENSIONS:
            break
        moved = False
        prev_lo, prev_hi = box.lower.copy(), box.upper.copy()
        for i, name in enumerate(names):
            w = float(box.upper[i] - box.lower[i])
            for side, sign, kind in (("lower", -1.0, kinds[i][0]), ("upper", 1.0, kinds[i][1])):
                arr = box.lower if side == "lower" else box.upper
                if kind.kind != "default" or kind.step <= 0 or count.get((i, side), 0) >= MAX_BOX_EXTENSIONS:
                    continue
                if _on(float(res.x[i]), float(arr[i]), w):
                    old = float(arr[i])
                    arr[i] = old + sign * kind.step
                    count[(i, side)] = count.get((i, side), 0) + 1
                    box.extensions.append({"coordinate": name, "side": side, "from": old, "to": float(arr[i]),
                                           "round": rnd + 1})
                    moved = True
        if not moved:
            break
        # the next search starts from the design found (and the family's starts), in the wider box; sub-boxes
        # of structurally different controllers widen with it
        starts = [res.x.copy()] + starts
        if warm is not None:
            warm = np.vstack([res.x[None, :], warm])
        parts = [(np.where(np.asarray(lo_) == prev_lo, box.lower, lo_), np.where(np.asarray(hi_) == prev_hi, box.upper, hi_))
                 for lo_, hi_ in parts]
    return res, settings, box


def engine_report(res, settings, box: SearchBox, x, merit, problem, **extra) -> dict:
    """The certificate's ``solver`` entry for an engine design at point ``x`` (its batch merit ``merit``) found in
    the final ``box`` (its bounds, extensions and the bounds the design lies on)."""
    names, lower, upper = box.names, box.lower, box.upper
    from ..search.evaluate import INFEASIBLE_BASE
    feasible = res.merit < INFEASIBLE_BASE
    return {"backend": "engine: differential evolution (scipy) on runs cut after their last step, then a compass "
                       "search on whole runs, on the exact batch evaluator",
            "status": "feasible design found" if feasible else "no feasible design found (not a proof)",
            "success": bool(feasible), "iterations": res.evaluations, "wall_s": res.wall_s,
            "objective": res.merit if feasible else None,
            "violation": None if feasible else res.merit - INFEASIBLE_BASE,
            "evaluations": res.evaluations, "global_evaluations": res.global_evaluations,
            "local_evaluations": res.local_evaluations, "generations": res.generations,
            "feasible_evaluations": res.feasible_evaluations, "members": len(problem.members),
            **({"bounded_evaluations": res.bounded_evaluations, "rescored_evaluations": res.rescored_evaluations}
               if res.bounded_evaluations else {}),
            "settings": {"seed": settings.seed, "population": settings.population, "generations": settings.generations,
                         "local_evaluations": settings.local_evaluations, "local_starts": settings.local_starts,
                         **({"loop_first": True} if settings.loop_first else {})},
            "box": {"coordinates": list(names), "lower": np.asarray(lower).tolist(), "upper": np.asarray(upper).tolist(),
                    **box.report(x), **extra},
            "x": np.asarray(x).tolist(), "batch_merit": float(merit),
            "runners_up": [{"merit": m, "x": p.tolist()} for m, p in res.archive_best[1:4]],
            **({"screen_repeated": "no candidate was feasible on the cut runs: the global phase ran again on whole "
                                   "runs"} if res.screen_repeated else {}),
            **({"warm_start": {"state": res.warm, "evaluations": res.warm_evaluations,
                               "note": "a design pool's round: the local phase from the last round's design and "
                                       "runners-up" + ("" if res.warm == "used" else
                                                       "; it found nothing feasible, so the global phase ran")}}
               if res.warm else {})}


def warm_points(design, dimension: int):
    """The points of an engine design's search to start a design pool's next round from: its own point and its
    runners-up (``solver.x``, ``solver.runners_up``), shape (k, ``dimension``); None for a design of another
    method or another box."""
    if design is None or design.method != "engine":
        return None
    pts = [design.solver.get("x")] + [r.get("x") for r in design.solver.get("runners_up", [])]
    pts = [np.asarray(p, float) for p in pts if p is not None and len(p) == dimension]
    return np.vstack(pts) if pts else None


def noise_figures(Ae, Be, Ce, De, Ts: float, num, den) -> dict:
    """How an observer-based controller filters measurement noise (the LQR's and MPC's ``observer_noise``).

    Parameters
    ----------
    Ae, Be, Ce, De : array_like
        The observer's estimate of the output from the measurement with the voltage held:
        xe' = Ae xe + Be y_m, y_hat = Ce xe + De y_m (Ae's eigenvalues are the observer's poles).
    Ts : float
        Sample time, s.
    num, den : array_like
        The feedback path C_fb(z) (u = -C_fb(z) y_m), V per output unit, descending powers of z.

    Returns
    -------
    dict
        ``observer_poles_hz``: each pole's natural frequency |ln p| / (2 pi Ts), Hz (the frequency of
        the continuous pole it samples); ``bandwidth_hz``: the fastest, and ``fastest_time_constant_s``
        = 1 / (2 pi bandwidth_hz), s; ``estimate_gain_dc`` and ``estimate_gain_nyquist``: |y_hat / y_m|
        at z = 1 and z = -1 (dimensionless: how much of a slow offset, and of sample-to-sample noise,
        the estimate follows); ``feedback_gain_nyquist_V_per_unit``: |C_fb(-1)|, V per output unit
        (what sample-to-sample measurement noise puts on the voltage).
    """
    Ae = np.atleast_2d(np.asarray(Ae, float))
    n = Ae.shape[0]
    Be, Ce = np.asarray(Be, float).reshape(n), np.asarray(Ce, float).reshape(n)
    poles = np.linalg.eigvals(Ae)
    with np.errstate(divide="ignore"):
        hz = [float(abs(np.log(complex(p))) / (2 * np.pi * Ts)) if abs(p) > 0 else float("inf") for p in poles]

    def est(z):
        return abs(complex(Ce @ np.linalg.solve(z * np.eye(n) - Ae, Be.astype(complex)) + float(De)))

    fast = max(hz)
    num, den = np.asarray(num, float), np.asarray(den, float)
    return {"observer_poles_hz": hz, "bandwidth_hz": fast,
            "fastest_time_constant_s": 1.0 / (2 * np.pi * fast) if fast > 0 else float("inf"),
            "estimate_gain_dc": est(1.0), "estimate_gain_nyquist": est(-1.0),
            "feedback_gain_nyquist_V_per_unit": float(abs(np.polyval(num, -1.0) / np.polyval(den, -1.0)))}
