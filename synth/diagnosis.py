"""What can be proven about a spec beyond one design: infeasibility proofs, the physical limit, conflicts.

Two kinds of **proof** make a requirement impossible for every controller; a spec may
declare either with ``expect_infeasible``:

``steady_state_reachability``
    a reference level that no admissible voltage holds in steady state (for a stable plant
    with DC gain K, y needs u = y / K; reachable iff u_min <= y / K <= u_max). It entails
    the failure of the requirements of the step to (and from) that level, of the scenario's
    tracking error, and of its voltage requirements (commanded voltage, time saturated).
``settling_time_physical_limit``
    the linear program of :mod:`synth.analysis.limits` proves that no input within the
    limits settles a step by the settling-time requirement. It entails the failure of that
    step's settling time only.

Every other requirement must still hold: :func:`apply_proofs` marks the entailed failures
as excused (by which proof) and nothing else.

The **physical limit** (the shortest settling any input could achieve) is attached to
every step; it depends only on the plant, the step, the band and the limits, so it is
computed once and kept in a cache keyed by content (:func:`synth.analysis.limits.limit_key`),
seeded from the committed certificates.

**Conflicts** (:func:`diagnose_conflicts`): for a design that failed without a proof, each
failed requirement is dropped in turn and the problem re-solved, to tell a requirement that
conflicts with the rest from an optimiser that merely did not find a design. A conflict
found this way is the best the search reached, not a proof.
"""
from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

from .analysis.limits import settling_time_lower_bound, limit_key
from .certificate import read_certificate
from .errors import InputError
from .problem import DesignProblem, unreachable_levels
from .requirements import BY_NAME, REQUIREMENTS, SCENARIO, STEP, by_scope

__all__ = ["PROOFS", "reachability_proofs", "step_bounds", "settling_proofs", "entailed", "limit_section",
           "apply_proofs", "load_limit_cache", "diagnose_conflicts", "verdict", "failed_settling"]

PROOFS = ("steady_state_reachability", "settling_time_physical_limit")


def _named(problem: DesignProblem) -> tuple:
    return problem.plants or (problem.plant,)


def reachability_proofs(problem: DesignProblem) -> list:
    """Reference levels that no admissible voltage can hold in steady state, on any named plant.

    Returns
    -------
    list of dict
        One entry per unreachable level and plant: scenario, plant, reference (plant unit),
        voltage needed (V), largest reachable value, message.
    """
    out = []
    named = _named(problem)
    for plant in named:
        unit = plant.output_unit
        on = f" on {plant.name}" if len(named) > 1 else ""
        for name, value, K, lo, hi in unreachable_levels(problem, plant):
            need = value / K if K != 0 else math.inf
            reach = hi if value > 0 else lo
            out.append({
                "requirement": "steady_state_reachability", "scenario": name, "plant": plant.name,
                "reference": value, "unit": unit, "voltage_needed_V": need, "dc_gain": K,
                "largest_reachable": reach,
                "message": (f"scenario {name!r}{on}: holding {value:g} {unit} needs {need:.4g} V in steady "
                            f"state (DC gain {K:.4g} {unit}/V), outside the actuator limits [{problem.u_min:g}, "
                            f"{problem.u_max:g}] V; the largest reachable value is {reach:.4g} {unit}"),
            })
    return out


def load_limit_cache(controllers_dir: str | Path | None) -> dict:
    """Physical-limit entries of every committed certificate, by key (bounds computed once, reused)."""
    cache: dict = {}
    if controllers_dir is None or not Path(controllers_dir).is_dir():
        return cache
    for f in sorted(Path(controllers_dir).glob("*.json")):
        try:  # only certificates: a lock that is not one is reported (and replaced) by its own spec's compile
            c = read_certificate(f)
        except InputError:
            continue
        for e in ((c.get("verification") or {}).get("physical_limit") or {}).get("entries", []) or []:
            if isinstance(e, dict) and isinstance(e.get("key"), str):
                cache[e["key"]] = e
    return cache


def step_bounds(problem: DesignProblem, cache: dict | None = None, only=None, log=lambda s: None) -> dict:
    """The physical limit of every step of every scenario on every named plant (design-independent).

    Parameters
    ----------
    problem : DesignProblem
    cache : dict, optional
        Bounds already computed, by key; new ones are added to it.
    only : set of (scenario, plant, step), optional
        Bound only these steps.

    Returns
    -------
    dict
        (scenario, plant, step) -> bound entry (see :func:`synth.analysis.limits.settling_time_lower_bound`).
    """
    cache = {} if cache is None else cache
    unreachable = {(d["scenario"], d["plant"], d["reference"]) for d in reachability_proofs(problem)}
    out = {}
    computed = 0
    for plant in _named(problem):
        G = problem.with_plant(plant).plant_ss()
        for sc in problem.scenarios:
            rq = sc.requirements
            for w in sc.windows:
                where = (sc.name, plant.name, w.index)
                if only is not None and where not in only:
                    continue
                if (sc.name, plant.name, w.value) in unreachable:
                    continue  # a level no voltage holds: the reachability proof already says all there is
                window_s = float(sc.t[min(w.k1, len(sc.t)) - 1] - sc.t[w.k0])
                t_up = rq.settling_time_max if rq.settling_time_max is not None else window_s
                a, b = float(w.start), float(w.value)
                if math.isclose(problem.u_min, -problem.u_max) and (a < 0 or (a == 0 and b < 0)):
                    a, b = -a, -b  # symmetric limits: a step and its mirror image have the same bound
                key = limit_key(G, problem.Ts, a, b, problem.u_min, problem.u_max, rq.settling_band, t_up)
                if key not in cache:
                    res = settling_time_lower_bound(G, problem.Ts, a, b, problem.u_min, problem.u_max,
                                                    rq.settling_band, t_upper=t_up)
                    cache[key] = {"key": key, "plant": plant.name, "from": a, "to": b, "band_pct": rq.settling_band,
                                  "u_min_V": problem.u_min, "u_max_V": problem.u_max, **res}
                    computed += 1
                out[where] = cache[key]
    if computed:
        log(f"  physical limit: {computed} bound(s) computed, {len(set(e['key'] for e in out.values())) - computed} reused")
    return out


def settling_proofs(problem: DesignProblem, bounds: dict) -> list:
    """Proofs that a step's settling requirement cannot be met by any input within the limits."""
    out = []
    multi = problem.multi_plant
    reqs = {sc.name: sc.requirements for sc in problem.scenarios}
    for (scn, pl, step), e in sorted(bounds.items()):
        rq = reqs[scn]
        if not e.get("settling_impossible") or rq.settling_time_max is None:
            continue
        w = next(w for sc in problem.scenarios if sc.name == scn for w in sc.windows if w.index == step)
        name = f"{scn}@{pl}" if multi else scn
        unit = next(p.output_unit for p in _named(problem) if p.name == pl)
        out.append({"requirement": "settling_time_physical_limit", "scenario": name, "plant": pl, "step": step,
                    "from": w.start, "to": w.value, "limit_s": rq.settling_time_max, "key": e["key"],
                    "message": (f"scenario {name!r} step {step} ({w.start:g} -> {w.value:g} {unit}): no input within "
                                f"[{problem.u_min:g}, {problem.u_max:g}] V settles it into the {rq.settling_band:g} % "
                                f"band by {rq.settling_time_max:g} s (linear program with a dual-bound proof)")})
    return out


def entailed(problem: DesignProblem, proofs: list) -> tuple[frozenset, frozenset]:
    """What the proofs excuse, as the synthesis engine reads it.

    Returns
    -------
    excused : frozenset of (scenario, plant, step or None, requirement)
    unreachable : frozenset of (scenario, plant, step)
        Steps to or from an unreachable level (left out of the objective: they never settle).
    """
    exc, unr = set(), set()
    for d in proofs:
        scn = d["scenario"].split("@")[0]
        if d["requirement"] == "steady_state_reachability":
            for sc in problem.scenarios:
                if sc.name != scn:
                    continue
                for w in sc.windows:
                    if d["reference"] in (w.start, w.value):
                        unr.add((scn, d["plant"], w.index))
                        for req in by_scope(STEP):
                            if req.unreachable_entails:
                                exc.add((scn, d["plant"], w.index, req.name))
                for req in by_scope(SCENARIO):
                    if req.unreachable_entails:
                        exc.add((scn, d["plant"], None, req.name))
        elif d["requirement"] == "settling_time_physical_limit":
            exc.add((scn, d["plant"], d["step"], "settling_time"))
    return frozenset(exc), frozenset(unr)


def limit_section(problem: DesignProblem, ver, bounds: dict, complete: bool = True) -> dict:
    """Attach the physical limit to every step of ``ver``; the certificate's ``physical_limit`` section.

    Each step gets ``settling_lower_bound_s``, ``settling_limit`` (the shortest settling any input
    achieves, or "> x s (proven up to the requirement)" when the bisection stopped at the
    requirement: then there is no multiple), ``settling_multiple`` (design / bound) and the key of
    its bound; the section lists every bound used (``entries``) and the worst multiple.
    """
    worst = None
    used = {}
    for s in ver.scenarios:
        base = s.name.split("@")[0]
        for st in s.metrics["steps"]:
            e = bounds.get((base, s.plant, st["step"]))
            if e is None:
                continue
            used[e["key"]] = e
            lb = e.get("lower_bound_s")
            ts = st.get("settling_time_s")
            ts = float(ts) if isinstance(ts, (int, float)) else math.inf
            st["settling_lower_bound_s"] = lb
            st["physical_limit_key"] = e["key"]
            if e.get("settling_impossible"):
                # the bisection stopped at the requirement: the shortest settling is somewhere above it, unknown,
                # so no multiple of it is a number anyone could use
                st["settling_limit"] = f"> {lb:g} s (proven up to the requirement)"
                st["settling_multiple"] = None
                continue
            st["settling_limit"] = f"{lb:g} s" if lb is not None else None
            st["settling_multiple"] = (ts / lb) if (lb and math.isfinite(ts)) else None
            if st["settling_multiple"] is not None:
                worst = st["settling_multiple"] if worst is None else max(worst, st["settling_multiple"])
    return {"definition": "design settling time / shortest settling time of any input within the voltage limits "
                          "(LP with dual-bound proofs; see synth.analysis.limits)",
            "entries": [used[k] for k in sorted(used)], "settling_multiple_worst": worst, "complete": bool(complete)}


def _step_level(problem: DesignProblem, scenario: str, step: int):
    base = scenario.split("@")[0]
    for sc in problem.scenarios:
        if sc.name == base:
            for w in sc.windows:
                if w.index == step:
                    return w.start, w.value
    return None


def apply_proofs(problem: DesignProblem, ver, proofs: list) -> set:
    """Mark, in ``ver``, the failed requirements each proof entails (``excused_by``); return the proofs' kinds used.

    Only failures are marked; a requirement that holds is left as it is.
    """
    reach = {}
    for d in proofs:
        if d["requirement"] == "steady_state_reachability":
            reach.setdefault((d["scenario"], d["plant"]), set()).add(d["reference"])
    settle = {(d["scenario"], d["step"]) for d in proofs if d["requirement"] == "settling_time_physical_limit"}
    for s in ver.scenarios:
        base = s.name.split("@")[0]
        levels = reach.get((base, s.plant), set())
        new = []
        for r in s.requirements:
            why = None
            if not r.passed:
                if levels and r.step is not None:
                    lv = _step_level(problem, s.name, r.step)
                    if lv is not None and (lv[0] in levels or lv[1] in levels):
                        why = "steady_state_reachability"
                elif levels and BY_NAME[r.name].scope == SCENARIO and BY_NAME[r.name].unreachable_entails:
                    why = "steady_state_reachability"
                if why is None and r.name == "settling_time" and (s.name, r.step) in settle:
                    why = "settling_time_physical_limit"
            new.append(replace(r, excused_by=why) if why else r)
        s.requirements = new
    return {d["requirement"] for d in proofs}


# ---------------------------------------------------------------- conflicts

_REQ_FIELD = {r.name: r.field for r in REQUIREMENTS if r.field}


def _without(problem: DesignProblem, name: str) -> DesignProblem:
    field = _REQ_FIELD[name]
    off = False if field == "zero_steady_state_error" else None
    scs = tuple(replace(sc, requirements=sc.requirements.replace(**{field: off})) for sc in problem.scenarios)
    return replace(problem, requirements=problem.requirements.replace(**{field: off}), scenarios=scs)


def diagnose_conflicts(problem: DesignProblem, design, ver, synthesize, verify, log=lambda s: None) -> list:
    """Which failed requirements conflict with the rest, and the best value each reaches while the others hold.

    For every failed requirement R the problem is re-solved without R (``synthesize(problem)
    -> Design``) and the result is verified against the *full* spec (``verify``). If everything
    but R then holds, {R} is a smallest conflicting set on its own, and R's value in that
    design is the best the search found while the others hold (an achievable value, not a
    proof of optimality).
    """
    out = []
    failed = sorted({r.name for _, r in ver.failures() if r.name in _REQ_FIELD})

    def values_of(v, name):
        return [r for s in v.scenarios for r in s.requirements if r.name == name] + \
               [r for r in v.frequency_requirements if r.name == name]

    for name in failed:
        relaxed = _without(problem, name)
        try:
            d = synthesize(relaxed)
        except Exception as exc:  # a diagnosis must not turn a "not met" into a crash
            out.append({"requirement": "conflict", "relaxed": name, "message": f"re-solve without {name} failed: {exc}"})
            continue
        v = verify(problem, d)
        # every value reported is one of a verified design: the re-solve's, or the design itself when it
        # already meets every other requirement and its value of R is the better one
        candidates = [(v, [f"{s}: {r.name}" for s, r in v.failures() if r.name != name])]
        if not [1 for _, r in ver.failures() if r.name != name]:
            candidates.append((ver, []))
        best = None
        for cv, others in candidates:
            vals = values_of(cv, name)
            worst = max(vals, key=lambda r: -r.slack) if vals else None
            key = (bool(others), -(worst.slack if worst is not None else -math.inf))
            if best is None or key < best[0]:
                best = (key, others, worst)
        _, others, worst = best
        entry = {"requirement": "conflict", "relaxed": name, "others_hold": not others,
                 "best_value": worst.value if worst else None, "limit": worst.limit if worst else None,
                 "unit": worst.unit if worst else None}
        if not others and worst is not None:
            entry["message"] = (f"{name} conflicts with the other requirements: with all of them met, the best "
                                f"{name} found is {worst.value:.4g} {worst.unit} against the limit {worst.limit:g} "
                                "(the best the search found, not a proof)")
        else:
            shown = ", ".join(others[:3]) + (f" and {len(others) - 3} more" if len(others) > 3 else "")
            entry["message"] = (f"without {name} the design still fails {len(others)} other requirement(s) "
                                f"({shown}): the conflict involves more than {name}")
        log("  diagnosis: " + entry["message"])
        out.append(entry)
    if not design.solver.get("success", True):
        out.append({"requirement": "solver", "status": design.solver.get("status"),
                    "message": f"the optimiser stopped with status {design.solver.get('status')} after "
                               f"{design.solver.get('iterations')} iterations: no design meeting every requirement "
                               "was found, which does not prove that none exists"})
    return out


def failed_settling(ver) -> set:
    """(scenario, plant, step) of every step whose settling requirement failed."""
    return {(s.name.split("@")[0], s.plant, r.step) for s in ver.scenarios for r in s.requirements
            if r.name == "settling_time" and not r.passed}


def verdict(problem: DesignProblem, ver, proofs: list, uncertainty_ok: bool = True) -> tuple[str, list]:
    """The spec's verdict and why: ``pass``, ``infeasible_as_expected`` or ``fail``.

    ``infeasible_as_expected`` needs every declared proof found and every requirement the
    proofs do not entail met; anything else that fails makes the verdict ``fail``, whatever
    the spec expects.
    """
    expected = set(problem.expect_infeasible)
    found = {d["requirement"] for d in proofs}
    missing = sorted(expected - found)
    unexpected = [d for d in proofs if d["requirement"] not in expected]
    unexcused = ver.unexcused_failures()
    failed = bool(missing or unexpected or unexcused or not uncertainty_ok or (not expected and not ver.passed))
    why = []
    if failed:
        why += [f"{s}: {r.name} = {r.value:.4g} {r.unit}, limit {r.limit:g}"
                + (f" (proven impossible: {r.excused_by})" if r.excused_by else "") for s, r in ver.failures()]
        why += [f"the spec expects {m} to be proven infeasible, but no proof was found" for m in missing]
        why += [d["message"] for d in unexpected]
        if not uncertainty_ok:
            why.append("an uncertainty set's pass-fraction requirement is not met")
        return "fail", why or ["requirements not met"]
    if expected:  # what was proven, and what it excuses
        return "infeasible_as_expected", [d["message"] for d in proofs] + [
            f"{s}: {r.name} = {r.value:.4g} {r.unit}, limit {r.limit:g} (entailed by {r.excused_by})"
            for s, r in ver.failures()]
    return "pass", []
