"""Robust designs against a longer search of the same problem: how far the engine's answer is from the best it could find.

    python benchmarks/robust_reference.py [--specs a,b,...] [--population 96] [--generations 120]
        [--local-evaluations 1600] [--local-starts 6] [--restarts R] [--seeds 1,2] [--json OUT]

The independent reference (``benchmarks/reference_search.py``, no synth imports) does not model what
the ``-robust`` specs add (Kalman observers, the balanced basis, the computation delay, the measurement
filter, noise and load scenarios, several plants), so it skips them. This reference measures the
*search* instead: the same design problem, the same batch evaluator (:mod:`synth.search.evaluate`) and
the same exact verifier as the committed design, searched by the family's engine synthesis with a
larger budget and other seeds. A ratio above 1 is then the optimizer's gap, not a difference between
two implementations of the loop.

Per spec (default: the six ``ipmc{1,2,3}-{position,force}-robust`` and ``ipmc3-position-mpc-robust``):

* the design problem the committed lock was solved on (:func:`design_problem`): the spec's problem,
  its design members (nominal, the corners of the gain and time-constant sets), the design-pool
  members the lock says joined synthesis (:func:`synth.lock.with_joined_pool`, as the lock check
  rebuilds it), and the steps the proofs of infeasibility excuse or leave out (as
  :func:`synth.pipeline.solve_problem` sets them before synthesis; none for these specs);
* the committed controller re-verified on it (:func:`synth.verify.verifier.verify`), so that both
  worst settling times come from the same code (the lock's recorded value is reported beside it);
* per seed, ``get_family(family).synthesize(problem, Tightening(), cache={})`` with the controller's
  ``engine`` options replaced by the budget (and ``loop_first`` off: the global phase ranks every
  candidate by its exact merit, where the engine's robust designs rank the loop-infeasible ones last), the design chosen among its alternatives by exact
  verification (:func:`synth.synthesis._choose`, as ``design_and_verify`` does), its worst settling
  time and whether it passes every requirement of the design problem.

Ratio = committed worst settling / best passing reference worst settling (target <= 1.02; a ratio
below 1 means the longer search found nothing better). The reference's designs are judged on the
design problem only, like the engine's search: the Monte-Carlo sets are not re-run for them.

The committed designs used seed 0 with population 48, generations 60, local 400 (PID; the LQR's
configured budget is 40 / 45 / 300): the defaults here are twice the population and generations,
four times the local evaluations, six local starts, seeds 1 and 2: about 13 000 evaluations per seed
(96 x 121 on runs cut after their last step, the rest on whole runs), at 10-15 ms each for a force PID
and 25-35 ms for a position design on a shared 2-core machine, so the six specs take most of an hour.

``run(specs=None, **budget) -> dict`` is the entry point for ``benchmarks/run.py``; ``section(res)``
renders its RESULTS.md section.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

ROBUST_SPECS = tuple(f"ipmc{i}-{q}-robust" for q in ("position", "force") for i in (1, 2, 3)) + (
    "ipmc3-position-mpc-robust",)  # finger 3's position MPC on the same requirements and sets
BUDGET = {"population": 96, "generations": 120, "local_evaluations": 1600, "local_starts": 6, "restarts": None,
          "seeds": (1, 2)}
TARGET = 1.02
DEFAULT_JSON = ROOT / "build" / "reference" / "robust_reference.json"

__all__ = ["ROBUST_SPECS", "BUDGET", "TARGET", "design_problem", "run_spec", "run", "table", "section", "main"]


def _num(x) -> float | None:
    """A finite float, or None (JSON has no inf / nan)."""
    return float(x) if x is not None and math.isfinite(float(x)) else None


def design_problem(stem: str, controllers_dir: Path | str = ROOT / "controllers"):
    """The design problem the committed lock of ``stem`` was solved on.

    Parameters
    ----------
    stem : str
        Spec stem (``specs/<stem>.yaml``, lock ``<controllers_dir>/<stem>.json``).
    controllers_dir : path

    Returns
    -------
    problem : DesignProblem
        The spec's problem with the design-pool members that joined synthesis (in the lock's order)
        and the excused / unreachable steps solve_problem would set.
    cert : dict
        The committed certificate.

    Raises
    ------
    ValueError
        The lock is stale (spec or plants changed) or names pool members the spec's pools do not hold:
        the problem it was solved on cannot be rebuilt, so there is nothing fair to compare.
    """
    from synth.certificate import read_certificate
    from synth.diagnosis import entailed, reachability_proofs, settling_proofs, step_bounds
    from synth.lock import stale_reasons, with_joined_pool
    from synth.spec.load import load_problem
    problem = load_problem(ROOT / "specs" / f"{stem}.yaml")
    cert = read_certificate(Path(controllers_dir) / f"{stem}.json")
    stale = stale_reasons(problem, cert)
    if stale:
        raise ValueError("; ".join(stale))
    # the lock check's own reconstruction: the members the pool rounds of design_and_verify added
    problem, missing = with_joined_pool(problem, cert)
    if missing:
        raise ValueError(f"pool members {missing[:3]} that joined synthesis are not in the spec's pools")
    # solve_problem excuses what the proofs entail before it designs: reachability always, settling against the
    # physical limit when the bounds came first (a complete physical-limit section); the lock's entries are
    # the bounds it used, so no LP is solved again unless an entry is missing
    proofs = reachability_proofs(problem)
    limits = cert.get("verification", {}).get("physical_limit", {})
    if limits.get("complete") or "settling_time_physical_limit" in problem.expect_infeasible:
        cache = {e["key"]: e for e in limits.get("entries", [])}
        proofs += settling_proofs(problem, step_bounds(problem, cache))
    excused, unreachable = entailed(problem, proofs)
    return replace(problem, excused=excused, unreachable_steps=unreachable), cert


def _with_budget(problem, seed: int, budget: dict):
    """``problem`` with the controller's engine options replaced by ``budget`` and ``seed`` (pydantic copies)."""
    cfg = problem.controller
    upd = {k: budget[k] for k in ("population", "generations", "local_evaluations", "local_starts", "restarts")
           if budget.get(k) is not None}
    # the models are frozen: model_copy is how a changed one is made; the values are the ones EngineOptions
    # validates, so check them through it too (model_copy does not validate)
    # the global phase on exact merits (loop_first off): a search that differs from the engine's not only in budget
    opts = type(cfg.engine).model_validate({**cfg.engine.model_dump(), **upd, "seed": int(seed), "loop_first": False})
    return replace(problem, controller=cfg.model_copy(update={"engine": opts}))


def _verified(problem, design) -> dict:
    """Worst settling time and verdict of ``design`` on ``problem`` by the exact verifier."""
    from synth.verify.verifier import passes_unexcused, verify
    t0 = time.perf_counter()
    ver = verify(problem, design)
    ts = ver.worst("settling_time")
    return {"settling_time_s_worst": _num(ts), "passed": bool(passes_unexcused(problem, ver)),
            "failures": [f"{s}: {r.name} {r.value:.4g} (limit {r.limit:g})" for s, r in ver.unexcused_failures()][:6],
            "verify_s": time.perf_counter() - t0}


def _reference_seed(problem, seed: int, budget: dict) -> dict:
    """One engine synthesis of ``problem`` at ``budget`` and ``seed``, chosen and verified exactly."""
    from synth.families import get_family
    from synth.families.base import Tightening
    from synth.synthesis import _choose
    from synth.verify.verifier import passes_unexcused
    prob = _with_budget(problem, seed, budget)
    fam = get_family(prob.controller.family)
    t0 = time.perf_counter()
    design = fam.synthesize(prob, Tightening(), cache={})
    t1 = time.perf_counter()
    # the family's design or a runner-up, whichever exact verification keeps (design_and_verify's choice)
    design, ver = _choose(prob, design)
    t2 = time.perf_counter()
    s = design.solver
    ts = ver.worst("settling_time")
    return {"seed": int(seed), "settling_time_s_worst": _num(ts), "passed": bool(passes_unexcused(prob, ver)),
            "failures": [f"{n}: {r.name} {r.value:.4g} (limit {r.limit:g})" for n, r in ver.unexcused_failures()][:6],
            "evaluations": s.get("evaluations"), "global_evaluations": s.get("global_evaluations"),
            "local_evaluations": s.get("local_evaluations"), "generations": s.get("generations"),
            "engine_wall_s": s.get("wall_s"), "synthesis_s": t1 - t0, "choice_s": t2 - t1, "wall_s": t2 - t0,
            "candidate": s.get("candidate"), "candidates_verified": s.get("candidates_verified"),
            "x": s.get("x"), "coordinates": (s.get("box") or {}).get("coordinates"),
            "box_extensions": (s.get("box") or {}).get("extensions"),
            "settings": s.get("settings")}


def run_spec(stem: str, budget: dict, verbose: bool = True) -> dict:
    """The committed design of ``stem`` and the reference's, per seed, on the lock's design problem."""
    from synth.certificate import design_from_certificate
    from synth.lock import same_value
    t0 = time.perf_counter()
    problem, cert = design_problem(stem)
    committed = _verified(problem, design_from_certificate(cert, problem))
    recorded = cert["verification"]["summary"].get("settling_time_s_worst")
    committed["recorded_settling_time_s_worst"] = _num(recorded)
    # the lock's number and this re-verification must agree, or the ratio would compare two verifiers
    committed["agrees_with_lock"] = bool(recorded is not None and committed["settling_time_s_worst"] is not None
                                         and same_value(recorded, committed["settling_time_s_worst"], 0.0))
    sol = cert.get("solver") or {}
    committed.update(evaluations=sol.get("evaluations"), settings=sol.get("settings"), x=sol.get("x"))
    out = {"family": problem.controller.family, "members": [m.name for m in problem.members],
           "excused": len(problem.excused), "unreachable_steps": len(problem.unreachable_steps),
           "committed": committed, "seeds": []}
    if verbose:
        print(f"{stem} ({out['family']}, {len(out['members'])} design members): committed "
              f"{_fmt(committed['settling_time_s_worst'])} s (lock {_fmt(committed['recorded_settling_time_s_worst'])} s)",
              flush=True)
    for seed in budget["seeds"]:
        r = _reference_seed(problem, seed, budget)
        out["seeds"].append(r)
        if verbose:
            print(f"  seed {seed}: {_fmt(r['settling_time_s_worst'])} s, {'passes' if r['passed'] else 'FAILS'}, "
                  f"{r['evaluations']} evaluations, {r['wall_s']:.1f} s", flush=True)
    ok = [r for r in out["seeds"] if r["passed"] and r["settling_time_s_worst"] is not None]
    best = min(ok, key=lambda r: r["settling_time_s_worst"]) if ok else None
    out["best"] = None if best is None else {"seed": best["seed"], "settling_time_s_worst": best["settling_time_s_worst"]}
    c = committed["settling_time_s_worst"]
    out["ratio_committed_over_reference"] = (c / best["settling_time_s_worst"]
                                             if best is not None and c is not None else None)
    out["wall_s"] = time.perf_counter() - t0
    return out


def _fmt(x, nd: int = 4) -> str:
    if x is None or isinstance(x, str):
        return "-" if x is None else x
    return f"{x:.{nd}g}" if math.isfinite(x) else str(x)


def table(res: dict) -> str:
    """The per-spec table (Markdown) of :func:`run`'s result."""
    lines = ["| spec | family | members | committed (s) | reference best (s) | seed | per seed (s) | "
             "committed / reference | meets target | reference passes | evaluations per seed | wall per seed (s) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for stem, r in res["specs"].items():
        if "error" in r:
            lines.append(f"| {stem} | - | - | - | error: {r['error']} | | | | | | | |")
            continue
        cm, b, ratio = r["committed"], r["best"], r["ratio_committed_over_reference"]
        seeds = r["seeds"]
        lock = "" if cm["agrees_with_lock"] else f" (lock {_fmt(cm['recorded_settling_time_s_worst'])})"
        lines.append(
            f"| {stem} | {r['family']} | {len(r['members'])} | {_fmt(cm['settling_time_s_worst'])}{lock} | "
            f"{_fmt(b and b['settling_time_s_worst'])} | {b['seed'] if b else '-'} | "
            + ", ".join(f"{s['seed']}: {_fmt(s['settling_time_s_worst'])}" for s in seeds) + " | "
            f"{_fmt(ratio)} | {'-' if ratio is None else ('yes' if ratio <= TARGET else 'NO')} | "
            + ", ".join("yes" if s["passed"] else "NO" for s in seeds) + " | "
            + ", ".join(str(s["evaluations"]) for s in seeds) + " | "
            + ", ".join(f"{s['wall_s']:.0f}" for s in seeds) + " |")
    return "\n".join(lines)


def section(res: dict) -> list:
    """The RESULTS.md section of :func:`run`'s result."""
    b = res["budget"]
    ratios = [r["ratio_committed_over_reference"] for r in res["specs"].values()
              if r.get("ratio_committed_over_reference") is not None]
    lines = ["## Robust designs against a longer search of the same problem", "",
             "The independent reference does not model the `-robust` specs (observers, computation delay, measurement "
             "filter, noise and load, several plants). Here the reference is the same design problem as the committed "
             "lock's (the spec's design members and the pool members that joined synthesis, "
             "`synth.lock.with_joined_pool`), the same batch evaluator and exact verifier, searched by the family's "
             f"engine with a larger budget and other seeds: population {b['population']}, generations "
             f"{b['generations']}, local evaluations {b['local_evaluations']} from {b['local_starts']} starts"
             + (f", {b['restarts']} restarts" if b.get("restarts") else "")
             + f", seeds {', '.join(str(s) for s in b['seeds'])} (the committed designs: seed 0, 48 / 60 / 400 for "
             "a PID, 40 / 45 / 300 for an LQR). So the ratio measures the optimizer's gap, not an implementation "
             "difference. Committed: the lock's controller re-verified on that problem (the lock's own number in "
             "brackets where they differ). Ratio = committed worst settling / the best passing reference's "
             f"(target <= {TARGET}); the reference's designs are judged on the design problem, not on the "
             "Monte-Carlo sets. A ratio below 1: no seed of the longer search found a design as fast as the "
             "committed one.", "", table(res), ""]
    none = [stem for stem, r in res["specs"].items() if "error" not in r and r["best"] is None]
    lines += [(f"Worst ratio: {_fmt(max(ratios))}. " if ratios else "")
              + (f"No passing reference design: {', '.join(none)}. " if none else "")
              + f"Wall time {res['wall_s']:.0f} s ({res['cores']} cores, load average {res['load_before']:.1f} "
              f"before, {res['load_after']:.1f} after: other work may share the cores).", ""]
    return lines


def run(specs=None, population: int = BUDGET["population"], generations: int = BUDGET["generations"],
        local_evaluations: int = BUDGET["local_evaluations"], local_starts: int = BUDGET["local_starts"],
        restarts: int | None = BUDGET["restarts"], seeds=BUDGET["seeds"], json_out=False,
        verbose: bool = True) -> dict:
    """Run the reference for ``specs`` (stems or paths; default :data:`ROBUST_SPECS`).

    Parameters
    ----------
    specs : sequence of str or str, optional
        Spec stems (a comma-separated string is split).
    population, generations, local_evaluations, local_starts, restarts :
        The engine budget of every reference run (:class:`synth.families.base.EngineOptions`); ``restarts``
        None keeps the family's configured value.
    seeds : sequence of int
        One reference run per seed.
    json_out : path, None or False
        Where to write the JSON (None: :data:`DEFAULT_JSON`; False: nowhere).
    verbose : bool

    Returns
    -------
    dict
        ``budget``, ``specs`` (per spec: family, design members, ``committed``, ``seeds``, ``best``,
        ``ratio_committed_over_reference``, wall time; or ``error``), ``wall_s``, ``cores``, load averages.
    """
    import os
    specs = ROBUST_SPECS if specs is None else ([s for s in specs.split(",") if s.strip()]
                                                if isinstance(specs, str) else specs)
    budget = {"population": int(population), "generations": int(generations),
              "local_evaluations": int(local_evaluations), "local_starts": int(local_starts),
              "restarts": None if restarts is None else int(restarts), "seeds": [int(s) for s in seeds]}
    t0 = time.perf_counter()
    out = {"budget": budget, "target": TARGET, "cores": os.cpu_count(), "load_before": os.getloadavg()[0],
           "specs": {}}
    for s in specs:
        stem = Path(str(s).strip()).stem
        try:
            out["specs"][stem] = run_spec(stem, budget, verbose)
        except (OSError, ValueError) as exc:  # a stale or missing lock: reported, the other specs still run
            out["specs"][stem] = {"error": f"{type(exc).__name__}: {exc}"}
    out["wall_s"] = time.perf_counter() - t0
    out["load_after"] = os.getloadavg()[0]
    if verbose:
        print()
        print(table(out))
    if json_out is not False:
        path = Path(json_out) if json_out else DEFAULT_JSON
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(out, indent=1, default=lambda o: o.tolist() if isinstance(o, np.ndarray) else str(o)))
        if verbose:
            print(f"wrote {path}")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--specs", default=None, help="comma-separated spec stems (default: the six -robust specs)")
    ap.add_argument("--population", type=int, default=BUDGET["population"])
    ap.add_argument("--generations", type=int, default=BUDGET["generations"])
    ap.add_argument("--local-evaluations", type=int, default=BUDGET["local_evaluations"])
    ap.add_argument("--local-starts", type=int, default=BUDGET["local_starts"])
    ap.add_argument("--restarts", type=int, default=None, help="differential-evolution runs (default: the family's)")
    ap.add_argument("--seeds", default=",".join(str(s) for s in BUDGET["seeds"]), help="comma-separated seeds")
    ap.add_argument("--json", default=None, help=f"output JSON (default {DEFAULT_JSON.relative_to(ROOT)})")
    a = ap.parse_args(argv)
    res = run(a.specs, a.population, a.generations, a.local_evaluations, a.local_starts, a.restarts,
              [int(s) for s in a.seeds.split(",") if s.strip()], json_out=a.json)
    bad = [s for s, r in res["specs"].items() if "error" in r or r["best"] is None]
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
