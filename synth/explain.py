"""What a spec compiles into: the decision variables, the objective, every term the search uses, every check.

``explain(path)`` returns it as plain data, each item with the line of the spec file it
came from (as cvxpy's ``get_problem_data`` and CasADi Opti's named constraints let one see
a compiled problem). Nothing is solved; the physical-limit proofs, which need linear
programs, are listed as the checks they are, not computed.
"""
from __future__ import annotations

from pathlib import Path

from .diagnosis import reachability_proofs
from .requirements import BY_NAME, LOOP
from .search.evaluate import BatchEvaluator
from .spec.load import build_problem, load_spec
from .yamlio import position_of

__all__ = ["explain", "explain_text"]

_OBJECTIVES = {
    "fastest_settling": "minimise the worst settling time over every step of every scenario and plant (s)",
    "itae": "minimise the sum over scenarios of the integral of t |r - y| from the first reference event",
    "iae": "minimise the sum over scenarios of the integral of |r - y|",
    "ise": "minimise the sum over scenarios of the integral of (r - y)^2",
    "effort": "minimise the largest |u| over every scenario (V)",
    "load_iae": "minimise the worst integral of |r - y| after a load event, over every scenario and plant",
}


def _where(data, spath: str, loc: tuple) -> str:
    p = position_of(data, loc, spath)
    return f"{p.file}:{p.line}" if p.line is not None else p.file


def _as_given(cfg, name: str, lower: float, upper: float) -> dict:
    """One search coordinate; a fixed one as the parameter the spec gives (``sigma fixed at 0``, ``horizon 50``),
    not as its coordinate (``log10 sigma``, ``horizon index``)."""
    v = {"name": name, "lower": lower, "upper": upper, "fixed": bool(lower == upper)}
    if not v["fixed"]:
        return v
    if name.startswith("log10 "):
        param = name[len("log10 "):]
        given = getattr(getattr(cfg, "weights", None), param, None)
        if given is None:
            given = getattr(cfg, param, None)
        if isinstance(given, (int, float)):
            v.update(parameter=param, value=float(given))
        else:
            v.update(parameter=param, value=10.0 ** lower)
    elif name == "horizon index":
        hs = cfg.horizon if isinstance(cfg.horizon, list) else [cfg.horizon]
        v.update(parameter="horizon", value=float(hs[int(round(lower))]))
    return v


def explain(path: str | Path) -> dict:
    """The compiled form of the spec at ``path`` (see the module docstring).

    Returns
    -------
    dict
        ``variables`` (name, lower, upper, fixed), ``objective``, ``terms`` (every requirement
        instance the search scores: plant, scenario, step, requirement, kind, limit, unit,
        source line), ``checks`` (what verification adds: the exact definitions, the proofs,
        the uncertainty sets), ``proofs`` known before synthesis.
    """
    spath = str(path)
    spec, data = load_spec(path)
    problem = build_problem(spec, data, path)
    cfg = problem.controller
    from .families import get_family
    fam = get_family(cfg.family)
    names, lo, hi, kinds = fam.space(problem)
    variables = [_as_given(cfg, n, float(a), float(b)) for n, a, b in zip(names, lo, hi)]
    for v, (kl, ku) in zip(variables, kinds):
        if not v["fixed"]:  # which bounds the spec set, which the family chose (and moves out), which are invariants
            v["bounds"] = {"lower": kl.kind, "upper": ku.kind}
    ctl_line = _where(data, spath, ("controller",))
    ev = BatchEvaluator(problem)
    sc_index = {sc.name: i for i, sc in enumerate(spec.scenarios)}
    terms = []
    amp = problem.amplitude
    for c in ev.columns:
        req = BY_NAME[c.name]
        line = None
        # an amplitude check (synth.amplitude) is judged by its source scenario's lines
        scn = amp.source if amp is not None and c.scenario in amp.names else c.scenario
        if scn is not None and req.field:
            i = sc_index[scn]
            over = spec.scenarios[i].requirements
            if over is not None and getattr(over, req.field, None) is not None:
                line = _where(data, spath, ("scenarios", i, "requirements", req.field))
            else:
                line = _where(data, spath, ("requirements", req.field))
        elif req.field:
            line = _where(data, spath, ("requirements", req.field))
        else:  # stability: no spec line asks for it, every design is held to it
            line = f"{spath} (always)"
        step = None
        if scn is not None and c.step is not None:
            w = problem.scenarios[sc_index[scn]].windows[c.step]
            step = {"index": c.step, "from": w.start, "to": w.value,
                    "at": _where(data, spath, ("scenarios", sc_index[scn], "reference"))}
            if scn != c.scenario:
                step["amplitude_check"] = ("the same step at the design's linear range" if c.scenario.endswith(
                    "~linear") else f"the same step scaled to {c.scenario.split('~')[1].split('x')[0]} x the design's "
                    "linear range (at most its own size and the reachable levels)")
        terms.append({"plant": ev.plants[c.plant].name, "scenario": c.scenario, "step": step, "requirement": c.name,
                      "kind": c.kind, "limit": float(c.limit),
                      "unit": req.unit.replace("output", problem.plant.output_unit), "label": req.label,
                      "excused": c.excused, "source": line})
    checks = [
        {"check": "exact verification of the chosen design",
         "definition": "the closed loop simulated with true saturation and back-calculation; STEPSPECS metrics; "
                       "stability from the full closed-loop realisation; margins over every crossover on a grid "
                       "that follows the plant's and the controller's roots", "source": spath},
        {"check": "amplitude checks", "definition": (
            f"every step requirement also on {amp.source} at the design's linear range and at "
            f"{', '.join(f'{m:g}' for m in amp.multiples)} x it (synth.amplitude)" if amp is not None else
            "off" + (f": {spec.amplitude_checks.reason}" if not spec.amplitude_checks.check else
                     " (no scenario step is judged by a step requirement, or the actuator range excludes 0 V)")),
         "source": _where(data, spath, ("amplitude_checks",)) if "amplitude_checks" in (data or {}) else spath},
        {"check": "physical limit on settling", "definition": "LP + bisection per step (design-independent, cached); "
                  "a proof when settling by the requirement is impossible",
         "source": _where(data, spath, ("requirements", "settling_time_max"))
         if problem.requirements.settling_time_max is not None else f"{spath} (every step)"},
    ]
    if getattr(cfg, "measurement_filter", False) is not False:  # a PID's filter on y_m: part of every loop checked
        disc = "ZOH equivalent" if cfg.form == "zoh" else "bilinear map of each stage"
        checks.append({"check": "measurement filter", "definition": f"y_f = F y_m, F(s) = 1/(T_f s + 1)^2 ({disc}); "
                       "the PID acts on r and y_f, so every simulation, margin and crossover is of the loop C F G",
                       "source": _where(data, spath, ("controller", "measurement_filter"))})
    for i, u in enumerate(spec.uncertainty):
        checks.append({"check": f"uncertainty set {u.label}", "definition": f"{u.samples} members ({u.perturb}), "
                       f"verified by the same definitions; one-sided Clopper-Pearson bound at {u.confidence:g} %"
                       + (f"; requirement: bound >= {u.min_pass_fraction:g} %" if u.min_pass_fraction else ""),
                       "source": _where(data, spath, ("uncertainty", i))})
    return {"spec": spath, "family": cfg.family, "controller_source": ctl_line,
            "variables": variables, "objective": {"name": problem.objective,
                                                  "definition": _OBJECTIVES[problem.objective],
                                                  "source": _where(data, spath, ("objective",))},
            "merit": "feasible: the objective; infeasible: 1e6 + the sum over terms of log(1 + relative miss) "
                     "(Deb's rule: any feasible candidate beats every infeasible one)",
            "terms": terms, "loop_terms": sum(1 for t in terms if BY_NAME[t["requirement"]].scope == LOOP),
            "checks": checks,
            "proofs": [{k: d[k] for k in ("requirement", "scenario", "plant", "message")}
                       for d in reachability_proofs(problem)],
            "members": [p.name for p in problem.members]}


def explain_text(x: dict) -> str:
    """The human-readable form of :func:`explain`'s result."""
    lines = [f"{x['spec']}: {x['family']} controller ({x['controller_source']}), designed on "
             f"{', '.join(x['members'])}", "", "decision variables (search coordinates):"]
    for v in x["variables"]:
        if "parameter" in v:
            lines.append(f"  {v['parameter']:36s} fixed at {v['value']:.6g}")
        else:
            kind = {"user": "the spec's", "default": "default, moved out when a design lands on it",
                    "invariant": "invariant"}
            b = v.get("bounds")
            how = "" if b is None else (f"  (bounds: {kind[b['lower']]})" if b["lower"] == b["upper"] else
                                        f"  (lower: {kind[b['lower']]}; upper: {kind[b['upper']]})")
            lines.append(f"  {v['name']:36s} " + (f"fixed at {v['lower']:.6g}" if v["fixed"]
                                                 else f"in [{v['lower']:.6g}, {v['upper']:.6g}]{how}"))
    o = x["objective"]
    lines += ["", f"objective ({o['source']}): {o['definition']}", f"merit: {x['merit']}", "",
              f"terms the search scores ({len(x['terms'])}; each also a check of the verification):"]
    for t in x["terms"]:
        where = t["scenario"] or "loop"
        if t["step"] is not None:
            where += f" step {t['step']['index']} ({t['step']['from']:g} -> {t['step']['to']:g})"
        rel = "<=" if t["kind"] == "max" else ">="
        ex = "  [excused by a proof]" if t["excused"] else ""
        lines.append(f"  {t['source']:28s} {t['plant']:18s} {where:42s} {t['requirement']:24s} {rel} "
                     f"{t['limit']:g} {t['unit']}{ex}")
    lines += ["", "checks:"]
    for c in x["checks"]:
        lines.append(f"  {c['source']}: {c['check']}: {c['definition']}")
    if x["proofs"]:
        lines += ["", "proven before synthesis:"]
        lines += [f"  {p['message']}" for p in x["proofs"]]
    return "\n".join(lines)
