"""Synthesis of one problem by its family, exactly verified; the refine loop of the NLP methods.

The engine methods (the default for every family) verify every candidate by the
requirements' definitions, so their design is final. The NLP methods optimise a smooth
surrogate; their design is verified exactly and, while it fails, the surrogate's margins
are tightened (by how much each requirement missed) and the NLP re-solved, a bounded
number of times; with ``objective: fastest_settling`` the settling bound is then pushed down.
"""
from __future__ import annotations

import math
from dataclasses import replace

from .families import get_family
from .families.base import Tightening
from .problem import DesignProblem
from .requirements import BY_NAME
from .verify.verifier import Verification, passes_unexcused, verify

__all__ = ["design_and_verify", "POOL_ROUNDS", "POOL_JOIN"]

POOL_ROUNDS = 3  # at most this many re-solves with failing design-pool members added
POOL_JOIN = 4    # at most this many failing pool members per set join synthesis each round (the worst first)


def _worst_settling(ver: Verification) -> float:
    v = ver.worst("settling_time")
    return v if v is not None else math.nan


def _tighten(t: Tightening, ver: Verification) -> Tightening:
    """Tighten the surrogate's margins of every failed requirement by how much it missed (the registry names the field)."""
    kw = {}
    for _, r in ver.failures():
        field, extra = BY_NAME[r.name].tightening if r.name in BY_NAME else (None, 0.0)
        if field is None:
            continue
        if field == "phase_margin_deg":
            deficit = (r.limit - r.value) if r.name == "phase_margin" and math.isfinite(r.value) else 5.0
            kw[field] = t.phase_margin_deg + max(deficit, 0) + 2.0
            continue
        excess = abs(r.value - r.limit) / max(abs(r.limit), 1e-12) if math.isfinite(r.value) else 0.2
        kw[field] = min(0.9, max(kw.get(field, getattr(t, field)), getattr(t, field) + excess + extra))
        if r.name == "settling_time":
            kw["band"] = min(0.9, t.band + 0.1)
    return replace(t, round=t.round + 1, **kw)


def _failing_pool_members(problem: DesignProblem, design) -> list:
    """The design-pool members (not yet in synthesis) that ``design`` fails, the worst first, at most
    :data:`POOL_JOIN` per set."""
    from .verify.montecarlo import controller_part, verify_members  # the Monte-Carlo layer, only with a pool
    inside = {m.name for m in problem.design_members}
    out = []
    for us in problem.uncertainty:
        pool = [m for m in us.pool if m.name not in inside]
        if not pool:
            continue
        rows = verify_members(problem, controller_part(problem, design), pool)
        bad = sorted((r["worst_relative_slack"], i) for i, r in enumerate(rows) if not r["passed"])
        out += [pool[i] for _, i in bad[:POOL_JOIN]]
    return out


def design_and_verify(problem: DesignProblem, log=lambda s: None):
    """Synthesize with the spec's family, verify exactly, and refine a bounded number of times.

    With a ``design_pool`` on an uncertainty set, each design is screened on the pool's members, and
    the ones it fails join the design members for another solve (at most :data:`POOL_ROUNDS`), warm
    started from the last design.

    Returns
    -------
    design : Design
    verification : Verification
    history : list of dict
        One entry per solve: what was tightened, solver status, verdict.
    problem : DesignProblem
        The problem solved last: ``problem`` with the pool members that joined synthesis.
    """
    fam = get_family(problem.controller.family)
    cfg = problem.controller
    t = Tightening()
    history = []
    cache: dict = {}
    design = fam.synthesize(problem, t, cache=cache)
    design, ver = _choose(problem, design)
    history.append(_round_entry("initial", t, design, ver))
    for k in range(POOL_ROUNDS if any(us.pool for us in problem.uncertainty) else 0):
        joining = _failing_pool_members(problem, design)
        if not joining:
            break
        log(f"  design pool, round {k + 1}: {len(joining)} member(s) the design fails join synthesis: "
            + ", ".join(m.name for m in joining))
        problem = replace(problem, design_members=tuple(problem.design_members) + tuple(joining))
        # a few plants more: the best designs sit near the last one, so the search starts there (an engine runs its
        # global phase again only when the last design and its runners-up lead to nothing feasible)
        d2 = fam.synthesize(problem, t, warm=design, cache={})
        d2, v2 = _choose(problem, d2)
        history.append(_round_entry(f"pool {k + 1} (+{len(joining)} members)", t, d2, v2))
        design, ver = d2, v2  # the problem grew: the new design is the one that holds on it
    # an exact search already verified every candidate it tried: tightening a surrogate has nothing to act on
    exact = design.method in ("search", "engine")
    for _ in range(0 if exact else getattr(cfg, "max_refinements", 3)):
        if ver.passed:
            break
        t = _tighten(t, ver)
        log(f"  refine {t.round}: " + "; ".join(f"{r.name} {r.value:.4g} vs {r.limit:g}" for _, r in ver.failures()[:4]))
        d2 = fam.synthesize(problem, t, warm=design, cache=cache)
        v2 = verify(problem, d2)
        history.append(_round_entry(f"refine {t.round}", t, d2, v2))
        if v2.passed or len(v2.failures()) <= len(ver.failures()):
            design, ver = d2, v2
    if ver.passed and problem.objective == "fastest_settling" and problem.requirements.settling_time_max:
        # push the settling-time bound down: accept a target when the exact check confirms it,
        # otherwise move the target halfway back towards the last verified value
        lo = 0.0
        for k in range(0 if exact else getattr(cfg, "settling_rounds", 0)):
            ts = _worst_settling(ver)
            if not math.isfinite(ts):
                break
            target = max(0.8 * ts, 0.5 * (lo + ts)) if lo > 0 else 0.8 * ts
            if ts - target < 0.01 * ts:
                break
            t2 = replace(t, settling_target_s=target, round=t.round + 1)
            d2 = fam.synthesize(problem, t2, warm=design, cache=cache)
            v2 = verify(problem, d2)
            history.append(_round_entry(f"settle {k + 1} (target {target:.3g} s)", t2, d2, v2))
            if v2.passed and _worst_settling(v2) < ts - 1e-6:
                log(f"  settling {ts:.3f} s -> {_worst_settling(v2):.3f} s")
                design, ver, t = d2, v2, t2
            else:
                lo = target
    return design, ver, history, problem


def _choose(problem: DesignProblem, design):
    """The family's design or one of its alternatives, by exact verification (see ``Design.choose``)."""
    if not design.alternatives:
        return design, verify(problem, design)
    tried = []
    for i, d in enumerate((design,) + tuple(design.alternatives)):
        v = verify(problem, d)
        ok = passes_unexcused(problem, v)
        tried.append((not ok, _worst_settling(v) if problem.objective == "fastest_settling" else 0.0, i, d, v))
        if ok and design.choose == "first":
            break
    tried.sort(key=lambda e: (e[0], e[1] if e[1] == e[1] else math.inf, e[2]))
    bad, _, i, d, v = tried[0]
    solver = dict(d.solver, exactly_verified_choice=not bad, candidate=i, candidates_verified=len(tried),
                  candidates=[{"candidate": e[2], "passed": not e[0], "worst_settling_s": e[1]}
                              for e in sorted(tried, key=lambda e: e[2])])
    return replace(d, solver=solver, alternatives=()), v


def _round_entry(label, t, design, ver):
    return {"round": label, "status": design.solver.get("status"), "iterations": design.solver.get("iterations"),
            "wall_s": design.solver.get("wall_s"), "passed": ver.passed,
            "failures": [f"{s}: {r.name} {r.value:.4g} (limit {r.limit:g})" for s, r in ver.failures()],
            "tightening": {k: v for k, v in t.__dict__.items() if k != "round"}}
