"""Monte-Carlo verification of one controller over the members of a sampled uncertainty set.

Each member is verified with the same exact checks as the nominal design
(:func:`synth.verify.verifier.verify`). The report gives the fraction of members that meet
every requirement, a one-sided Clopper-Pearson lower confidence bound on the true fraction,
the sample count, the seed, the worst member (smallest relative slack) and why members fail:
per requirement, how many members fail it, the worst value and that member. A member on which
a reference level cannot be held at all (its DC gain times the voltage limits does not reach
it: :func:`synth.problem.unreachable_levels`) fails by physics, not by the controller: such
members are counted apart and named, while the pass fraction and ``min_pass_fraction`` still
count every member.

Members are verified in chunks on an executor (serial, a local process pool or a Dask
cluster, :mod:`synth.executor`). A chunk carries the problem, the controller as its
certificate describes it and the member plants, so a worker needs no files; the result
does not depend on where a chunk ran.
"""
from __future__ import annotations

import math
import uuid

import numpy as np

from ..families import controller_entry, design_from_entry
from ..families.base import Design
from ..jsonio import number
from ..problem import DesignProblem, unreachable_levels
from ..requirements import BY_NAME

__all__ = ["clopper_pearson_lower", "member_summary", "verify_members", "verify_member_sets", "uncertainty_report",
           "verify_uncertainty", "recorded_uncertainty", "failure_breakdown", "gain_set_proof"]

CHUNK = 100  # members per task: large enough to amortise shipping the problem, small enough to spread
CHUNKS_PER_WORKER = 4  # on a pool: tasks per worker, so that a chunk of slow (saturating) members does not run alone


def clopper_pearson_lower(k: int, n: int, confidence: float = 0.95) -> float:
    """One-sided lower confidence bound on a success probability from ``k`` successes in ``n`` trials."""
    from scipy.stats import beta  # only where a bound is computed (scipy.stats is slow to import)
    if k == 0:
        return 0.0
    return float(beta.ppf(1 - confidence, k, n - k + 1))


def _unreachable(problem, plant) -> list:
    return sorted({float(v) for _, v, *_ in unreachable_levels(problem, plant)}) if problem is not None else []


def member_summary(plant, ver, problem=None) -> dict:
    """Verdict, DC gain, worst relative slack, every failure and the unreachable levels of one member."""
    from ..plant.uncertainty import member_dc_gain
    reqs = [r for s in ver.scenarios for r in s.requirements] + list(ver.frequency_requirements)
    worst = min(((r.slack / abs(r.limit)) if r.limit else (0.0 if r.passed else -math.inf))
                if math.isfinite(r.slack) else -math.inf for r in reqs)
    fails = ver.failures()
    return {"member": plant.name, "passed": bool(ver.passed), "dc_gain": member_dc_gain(plant),
            "num": [float(v) for v in plant.num], "den": [float(v) for v in plant.den],
            "worst_relative_slack": float(worst),
            "failures": [f"{s}: {r.name} {r.value:.4g} (limit {r.limit:g})" for s, r in fails[:5]],
            "failed": [{"where": s.split("@")[0], "requirement": r.name, "step": r.step, "value": float(r.value),
                        "limit": float(r.limit), "unit": r.unit, "kind": r.kind} for s, r in fails],
            "unreachable_levels": _unreachable(problem, plant)}


def _batch_summaries(problem, design, plants) -> list:
    """Member summaries of a linear controller from one batch evaluation over all ``plants``.

    The batch evaluator applies the verifier's definitions (kernel, STEPSPECS core, full
    closed-loop spectral radius, margins over every crossover on a dense per-plant grid).
    """
    from ..plant.uncertainty import member_dc_gain
    from ..search.evaluate import BatchEvaluator, ControllerBatch
    ev = BatchEvaluator(problem, plants=plants, excused=(), unreachable=())
    res = ev.evaluate(ControllerBatch.of(design.controller, design.anti_windup), table=True)
    slack = res.relative_slack()[0]
    vals = res.values[0]
    out = []
    for i, p in enumerate(plants):
        cols = [k for k, c in enumerate(res.columns) if c.plant == i]
        ok = []
        for k in cols:
            c = res.columns[k]
            good = vals[k] < 1.0 if c.name == "closed_loop_stable" else bool(slack[k] >= 0)
            ok.append(bool(good))
        worst = float(min(slack[k] for k in cols))
        bad = [(k, res.columns[k]) for k, g in zip(cols, ok) if not g]
        fails = [f"{c.scenario or 'loop'}{'' if c.step is None else f' step {c.step}'}: {c.name} {vals[k]:.4g} "
                 f"(limit {c.limit:g})" for k, c in bad]
        unit = lambda c: BY_NAME[c.name].unit.replace("output", p.output_unit)  # noqa: E731  "V/output": V/mm
        out.append({"member": p.name, "passed": all(ok), "dc_gain": member_dc_gain(p),
                    "num": [float(v) for v in p.num], "den": [float(v) for v in p.den],
                    "worst_relative_slack": worst, "failures": fails[:5],
                    "failed": [{"where": c.scenario or "loop", "requirement": c.name, "step": c.step,
                                "value": float(vals[k]), "limit": float(c.limit), "unit": unit(c), "kind": c.kind}
                               for k, c in bad],
                    "unreachable_levels": _unreachable(problem, p)})
    return out


_LAW: dict = {}  # this process's last rebuilt controller, by the token of the verify_members call it serves


def _verify_chunk(task) -> list:
    """Worker: rebuild the controller from its certificate entry and verify each member plant.

    A worker that runs several chunks of one :func:`verify_members` call (the same token) rebuilds the
    controller once: an MPC's rebuild (prediction matrices, DARE, OSQP's setup, the linear law's minimal
    realisation) costs a few tenths of a second, and every run starts from rest (``reset``) whatever ran before.
    """
    from .verifier import verify
    problem, cert_part, plants, token = task
    design = _LAW.get(token)
    if design is None:
        design = design_from_entry(cert_part["controller"], problem, cert_part.get("method", ""))
        _LAW.clear()
        _LAW[token] = design
    if design.runner is None:
        return _batch_summaries(problem, design, plants)
    # timed False: an MPC's members run its compiled loop (the same law; the step times are the build's, not theirs)
    return [member_summary(p, verify(problem.with_plant(p), design, timed=False), problem) for p in plants]


def verify_members(problem, cert_part: dict, plants, executor=None) -> list:
    """Summaries of ``plants`` verified against the controller ``cert_part`` describes, in member order.

    In this process the members go in chunks of :data:`CHUNK`; on an executor with several workers in
    chunks of at most that many and about :data:`CHUNKS_PER_WORKER` per worker (each chunk rebuilds the
    controller once; members differ a great deal in cost, a saturating one running a QP every sample).
    Where a chunk ran changes no result.
    """
    return verify_member_sets([(problem, cert_part, plants)], executor)[0]


def verify_member_sets(jobs: list, executor=None) -> list:
    """Member summaries of several controllers, each on its own plants, as one batch of chunks.

    Parameters
    ----------
    jobs : list of (DesignProblem, dict, list of Plant)
        Per controller: its problem, its certificate part (``controller``, ``method``) and its member plants.
    executor : synth.executor.Executor, optional
        Where the chunks run (default: this process). The chunks of every job are submitted together, so a
        pool verifies several controllers at once instead of one controller's single chunk at a time; each
        job is chunked as :func:`verify_members` says.

    Returns
    -------
    list of list of dict
        Per job, in job order, the summaries of its members in member order (as :func:`verify_members`).
    """
    workers = int(getattr(executor, "workers", 1) or 1) if executor is not None else 1
    tasks, owner = [], []
    for j, (problem, part, plants) in enumerate(jobs):
        plants = list(plants)
        # ship the nominal problem alone: the members of every set would otherwise travel with each chunk
        nominal = problem.with_plant(problem.plant)
        size = CHUNK if workers <= 1 else max(1, min(CHUNK, math.ceil(len(plants) / (CHUNKS_PER_WORKER * workers))))
        token = uuid.uuid4().hex  # one controller for every chunk of this job, rebuilt once per worker (_verify_chunk)
        for i in range(0, len(plants), size):
            tasks.append((nominal, part, plants[i:i + size], token))
            owner.append(j)
    mapper = executor.map if executor is not None else map
    out = [[] for _ in jobs]
    for j, chunk in zip(owner, mapper(_verify_chunk, tasks)):
        out[j].extend(chunk)
    return out


def failure_breakdown(members: list) -> dict:
    """Why members fail: members that cannot reach a reference level apart (named), then per requirement over the
    other failing members: how many fail it (in any scenario), the worst value, its member and scenario."""
    unreachable = [m for m in members if m.get("unreachable_levels")]
    rest = [m for m in members if not m["passed"] and not m.get("unreachable_levels")]
    rows: dict = {}
    for m in rest:
        for f in m.get("failed", []):
            key = f["requirement"]
            row = rows.setdefault(key, {"requirement": f["requirement"], "where": f["where"], "members": 0,
                                        "worst_value": None, "limit": f["limit"], "unit": f["unit"],
                                        "kind": f["kind"], "worst_member": None, "_seen": set()})
            if m["member"] not in row["_seen"]:
                row["_seen"].add(m["member"])
                row["members"] += 1
            v = f["value"]
            worse = row["worst_value"] is None or (v > row["worst_value"] if f["kind"] == "max" else
                                                    v < row["worst_value"]) or (isinstance(v, float) and math.isnan(v))
            if worse:
                row["worst_value"], row["worst_member"], row["where"] = v, m["member"], f["where"]
    table = sorted(rows.values(), key=lambda r: (-r["members"], r["requirement"]))
    for r in table:
        del r["_seen"]
    return {"failing_members": sum(not m["passed"] for m in members),
            "unreachable": {"members": len(unreachable), "names": [m["member"] for m in unreachable],
                            "why": "a reference level is beyond the member's DC gain times the voltage limits: no "
                                   "controller holds it (counted in the pass fraction all the same)"},
            "by_requirement": table}


def gain_set_proof(plant, design: Design, amount: float) -> dict:
    """What is proven about a gain set: the interval of plant-gain factors over which the loop stays stable.

    Parameters
    ----------
    plant : Plant
        The plant the set perturbs (its numerator times a factor k).
    design : Design
        The controller (its C(z) and its realisation: every closed-loop state counts).
    amount : float
        The set's half-width as a fraction: its factors are [1 - amount, 1 + amount].

    Returns
    -------
    dict
        ``low``, ``high`` (the open interval of factors, :func:`synth.analysis.gain_interval.gain_interval`),
        ``low_hz``, ``high_hz``, ``phase_crossovers``, ``proven_by``, the set's ``set_range`` and
        ``set_range_proven_stable`` (the whole range inside the interval), and ``statement`` in words.
    """
    from ..analysis.gain_interval import gain_interval
    from ..sim.closedloop import closed_loop_matrices, tf_to_ss
    num, den = np.asarray(plant.num, float), np.asarray(plant.den, float)

    def rho(k: float) -> float:  # the whole closed loop (observer and hidden modes too), plant times k
        A = closed_loop_matrices(tf_to_ss(num * k, den), design.controller)[0]
        return float(np.max(np.abs(np.linalg.eigvals(A)))) if A.size else 0.0
    gi = gain_interval(np.polymul(design.num, num), np.polymul(design.den, den), plant.Ts, rho)
    lo, hi = 1.0 - amount, 1.0 + amount
    if gi is None:
        return {"low": None, "high": None, "low_hz": None, "high_hz": None, "phase_crossovers": [],
                "proven_by": "the closed loop is not stable at factor 1 (or no consistent interval was found)",
                "set_range": [lo, hi], "set_range_proven_stable": False,
                "statement": "no interval of plant-gain factors around 1 is proven stable"}
    d = gi.to_dict()
    ok = gi.covers(lo, hi)
    where = "inside it: every member is stable" if ok else "partly outside it: factors just beyond an end are unstable"
    d.update({"set_range": [lo, hi], "set_range_proven_stable": bool(ok),
              "statement": f"the loop is stable for every plant-gain factor in ({gi.low:.6g}, {gi.high:.6g}); the "
                           f"set's range [{lo:g}, {hi:g}] lies {where}"})
    return d


def uncertainty_report(label: str, of: str, config, members: list) -> dict:
    """The report of one uncertainty set from its members' summaries (see the module docstring)."""
    n = len(members)
    k = sum(m["passed"] for m in members)
    conf = float(config.confidence) / 100.0  # the spec writes it in %
    lb = clopper_pearson_lower(k, n, conf)
    worst = min(members, key=lambda m: (m["passed"], m["worst_relative_slack"]))
    gains = np.array([m["dc_gain"] for m in members], float)
    fin = gains[np.isfinite(gains)]
    rep = {"name": label, "plant": of, "perturb": config.perturb, "amount_pct": config.amount,
           "digits": config.digits, **({"form": config.form} if config.form else {}), "samples": n, "seed": int(config.seed),
           "design_samples": int(config.design_samples), "design_stream": "independent of the verification members",
           "passed_members": int(k), "fraction": k / n,
           "confidence": conf, "fraction_lower_bound": lb,
           "bound": "one-sided Clopper-Pearson lower bound on the probability that a member meets every requirement",
           "dc_gain_range": [float(fin.min()), float(fin.max())] if fin.size else None,
           "worst_member": worst, "breakdown": failure_breakdown(members), "members": members}
    if config.min_pass_fraction is not None:
        need = config.min_pass_fraction / 100.0
        rep["requirement"] = {"name": "pass_fraction_lower_bound", "limit": need, "value": lb, "passed": bool(lb >= need),
                              "unit": "fraction", "kind": "min"}
    rep["passed"] = rep.get("requirement", {}).get("passed", True)
    return rep


def controller_part(problem: DesignProblem, design: Design) -> dict:
    """The controller and method entries of a certificate, as :func:`verify_members` takes them."""
    return {"controller": controller_entry(problem, design), "method": design.method}


def _set_report(problem: DesignProblem, design: Design, us, members: list) -> dict:
    """The report of uncertainty set ``us`` from its members' summaries: the pass fraction and its bound, the
    design pool's record and, for a gain set, the interval of gain factors proven stable."""
    rep = uncertainty_report(us.label, us.of, us.config, members)
    if us.pool:
        pooled = {m.name for m in us.pool}
        rep["design_pool"] = {"size": len(us.pool),
                              "joined_synthesis": [m.name for m in problem.design_members if m.name in pooled]}
    if us.config.perturb == "gain" and us.base is not None:
        rep["gain_interval"] = gain_set_proof(us.base, design, float(us.config.amount) / 100.0)
    return rep


def verify_uncertainty(problem: DesignProblem, design: Design, executor=None, log=lambda s: None) -> list:
    """Monte-Carlo report of every uncertainty set of ``problem`` for ``design``.

    A set with a design pool reports its size and the pool members that joined synthesis
    (``design_pool``: they are among the problem's design members).
    """
    if not problem.uncertainty:
        return []
    part = controller_part(problem, design)
    out = []
    for us in problem.uncertainty:
        rep = _set_report(problem, design, us, verify_members(problem, part, us.members, executor))
        log(f"  uncertainty {us.label}: {rep['passed_members']}/{rep['samples']} members pass "
            f"(lower bound {rep['fraction_lower_bound']:.3f} at {rep['confidence']:g})")
        out.append(rep)
    return out


def recorded_uncertainty(problem: DesignProblem, design: Design, recorded: list, rel_tol: float) -> tuple:
    """The uncertainty reports derived from the member summaries a certificate records, without simulating them.

    Each recorded member must be one the spec's seed draws (its name, and coefficients within ``rel_tol``
    of the largest), with its model's DC gain and unreachable levels, and a summary consistent in itself:
    ``passed`` a boolean that is true exactly when no failure is listed, a worst relative slack of that sign,
    and each listed failure's value beyond its limit. The set's report (pass count, fraction, Clopper-Pearson
    bound, worst member, failure breakdown, design pool, a gain set's proven interval) is then derived from
    those summaries, for the caller to compare with the recorded one (:func:`synth.lock.check_certificate`
    does, as it does for a simulated report). Whether each recorded verdict is what the member's simulation
    gives is what :func:`verify_uncertainty` checks; this is the check for a lock whose Monte-Carlo is too slow
    to repeat on every test run (an MPC's, whose saturated samples each solve a QP).

    Parameters
    ----------
    problem : DesignProblem
    design : Design
        The controller the certificate describes (for a gain set's interval).
    recorded : list of dict
        The certificate's ``verification.uncertainty`` entries.
    rel_tol : float
        Largest difference of a member coefficient from the one drawn again, relative to the member's largest
        coefficient magnitude, and of a DC gain from its model's.

    Returns
    -------
    reports : list of dict
        Per set of the spec, in order, the report derived from its recorded members (a set the certificate
        lacks, or one with an unreadable member or members other than those drawn, is left out and named in
        ``problems``).
    problems : list of str
        Every disagreement between a recorded member and the one drawn again, and every inconsistent summary.
    """
    by_name = {u.get("name"): u for u in recorded}
    out, msgs = [], []
    labels = {us.label for us in problem.uncertainty}
    msgs += [f"uncertainty set {n} of the certificate is not one of the spec's: recompile" for n in by_name
             if n not in labels]
    for us in problem.uncertainty:
        u0 = by_name.get(us.label)
        if u0 is None:
            msgs.append(f"uncertainty set {us.label} is not in the certificate: recompile")
            continue
        raw = u0.get("members") or []
        try:
            mem = [_read_member(m) for m in raw]
        except (KeyError, TypeError, ValueError) as exc:
            msgs.append(f"uncertainty {us.label}: a recorded member is unreadable ({type(exc).__name__}: {exc}): "
                        "recompile")
            continue
        names = [m["member"] for m in mem]
        drawn = [p.name for p in us.members]
        if names != drawn:
            first = next((i for i, (a, b) in enumerate(zip(names, drawn)) if a != b), min(len(names), len(drawn)))
            msgs.append(f"uncertainty {us.label}: the recorded members are not those the spec's seed draws "
                        f"({len(names)} recorded, {len(drawn)} drawn; first difference at {first})")
            continue
        for m, m0, p in zip(mem, raw, us.members):
            msgs += [f"uncertainty {us.label}: member {p.name}'s {why}"
                     for why in _member_problems(problem, m, p, rel_tol, listed="failed" in m0)]
        out.append(_set_report(problem, design, us, mem))
    return out, msgs


def _member_problems(problem: DesignProblem, m: dict, plant, rel_tol: float, listed: bool = True) -> list:
    """How recorded member summary ``m`` disagrees with the member ``plant`` drawn again, or with itself
    (``listed``: the record lists its failures, as every certificate since the failure breakdown does)."""
    from ..plant.uncertainty import member_dc_gain
    out = []
    for what, got, want in (("num", m["num"], plant.num), ("den", m["den"], plant.den)):
        got, want = np.asarray(got, float), np.asarray(want, float)
        scale = max(float(np.max(np.abs(want))) if want.size else 0.0, 1e-300)
        if got.shape != want.shape or not np.all(np.abs(got - want) <= rel_tol * scale):
            out.append(f"recorded {what} is not the model the spec's seed draws")
    dc = member_dc_gain(plant)
    if not (dc == m["dc_gain"] or (math.isfinite(dc) and math.isfinite(m["dc_gain"])
                                   and abs(dc - m["dc_gain"]) <= rel_tol * abs(dc))):
        out.append(f"dc_gain {m['dc_gain']:.6g} is not its model's {dc:.6g}")
    if m.get("unreachable_levels", []) != _unreachable(problem, plant):
        out.append(f"unreachable levels {m.get('unreachable_levels')} are not its model's "
                   f"{_unreachable(problem, plant)}")
    passed, failed, slack = m["passed"], m["failed"], m["worst_relative_slack"]
    if not isinstance(passed, bool):
        out.append(f"passed is {passed!r}, not true or false")
    elif listed and passed == bool(failed):
        out.append(f"passed is {passed} with {len(failed)} failure(s) listed")
    elif not math.isnan(slack) and (slack < 0 if passed else slack > 0):
        out.append(f"worst relative slack {slack:.6g} is not that of a member that {'passes' if passed else 'fails'}")
    for f in failed:
        v, lim = f["value"], f["limit"]
        if f.get("kind") == "max" and v < lim or f.get("kind") == "min" and v > lim:
            out.append(f"listed failure {f.get('requirement')} {v:.6g} is within its limit {lim:g}")
    return out


def _read_member(m: dict) -> dict:
    """A recorded member summary with its certificate numbers (``"inf"``, ``"-inf"``) read back as floats."""
    m = dict(m)
    for key in ("member", "passed", "num", "den"):
        if key not in m:
            raise KeyError(key)
    for key in ("dc_gain", "worst_relative_slack"):
        m[key] = number(m.get(key))
    if "failed" in m:
        m["failed"] = [dict(f, value=number(f.get("value")), limit=number(f.get("limit"))) for f in m["failed"]]
    else:
        m["failed"] = []
    return m
