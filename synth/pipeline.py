"""The pipeline, as orchestration only: spec -> plant -> problem -> proofs -> synthesis -> verification -> certificate.

``solve_problem`` is the pure unit of work (no files): proofs of infeasibility known before
the design, the family's synthesis, the exact verification, the physical limit, the
conflict diagnosis, the published controller for comparison, the Monte-Carlo sets and the
verdict, assembled into a certificate. ``compile_spec`` reads a spec, solves it and writes
its outputs (:mod:`synth.report.outputs`). Re-checking committed locks is :mod:`synth.lock`.
"""
from __future__ import annotations

import json
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from .certificate import box_messages, certificate, numerical_versions, trajectories_of, validate_certificate
from .diagnosis import (PROOFS, apply_proofs, diagnose_conflicts, entailed, failed_settling, limit_section,
                        load_limit_cache, reachability_proofs, settling_proofs, step_bounds, verdict)
from .families import get_family
from .families.base import Tightening
from .jsonio import dumps, to_plain
from .certificate import CERTIFICATE_FORMAT
from .lock import (LockCheck, LockDecision, check_certificate, check_locked, decide_lock, read_lock,
                   refreshed_certificate, verify_locked)
from .problem import DesignProblem
from .report.outputs import CompileResult, write_compiled
from .spec.load import load_problem
from .synthesis import design_and_verify
from .verify.montecarlo import verify_uncertainty
from .verify.verifier import objective_value, verify

__all__ = ["SolveOutcome", "solve_problem", "compile_spec", "CompileResult", "write_compiled", "LockCheck",
           "check_locked", "verify_locked"]


@dataclass
class SolveOutcome:
    """What solving one problem produces, before anything is written: certificate, trajectories, messages."""

    certificate: dict
    trajectories: list
    messages: list
    figures: dict | None = None  # PNG bytes by file name, drawn where the solve ran
    lock: LockDecision | None = None  # what to do with the committed lock (None: no lock is kept for this compile)
    fresh: dict | None = None  # this solve's own certificate (``certificate`` is the committed one when the lock is kept)


def solve_problem(problem: DesignProblem, log=lambda s: None, physical_limit: bool = True,
                  executor=None, limit_cache: dict | None = None, figures: bool = False,
                  lock: tuple | None = None, relock: bool = False, resolve: bool = True) -> SolveOutcome:
    """Design, verify, diagnose and certify one problem; pure (reads and writes no files).

    This is the unit of work a batch compile ships to a process pool or a Dask worker.
    ``limit_cache`` holds physical-limit bounds already computed (by key); ``physical_limit``
    False bounds only the steps whose settling failed (where a proof could excuse it).
    ``lock`` is the committed lock as :func:`synth.lock.read_lock` returns it, ``(certificate
    or None, error or None)``; when given, :func:`synth.lock.decide_lock` decides whether the
    fresh design replaces it, and when the lock is kept the outcome is the committed design,
    re-verified (its CSVs and plots), so that ``build/`` and the lock always agree.
    ``resolve`` False: a committed lock that is up to date (spec and plants unchanged, the design
    re-verified) is kept without designing afresh (:func:`up_to_date_outcome`); only a stale or failing
    lock, or none, is re-solved.
    """
    t0 = time.perf_counter()
    if lock is not None and lock[0] is not None and not relock and not resolve:
        kept = up_to_date_outcome(problem, lock[0], figures, t0)
        if kept is not None:
            return kept
    proofs = reachability_proofs(problem)
    for d in proofs:
        log("  infeasible: " + d["message"])
    # the physical limit depends on the plant and the step only: bounded before the design, so that a proven
    # impossible settling requirement is excused in the search (and its best achievable value is what it finds)
    bound_first = physical_limit or "settling_time_physical_limit" in problem.expect_infeasible
    bounds = step_bounds(problem, limit_cache, log=log) if bound_first else {}
    proofs += settling_proofs(problem, bounds)
    excused, unreachable = entailed(problem, proofs)
    design, ver, history, solved = design_and_verify(replace(problem, excused=excused, unreachable_steps=unreachable),
                                                     log)
    # the pool members that joined synthesis are design members of the certificate from here on
    problem = replace(problem, design_members=solved.design_members)
    if not bound_first:
        failed = failed_settling(ver)
        if failed:
            bounds.update(step_bounds(problem, limit_cache, only=failed, log=log))
            proofs += settling_proofs(problem, {k: v for k, v in bounds.items() if k in failed})
    limits = limit_section(problem, ver, bounds, complete=physical_limit)
    apply_proofs(problem, ver, proofs)
    diagnosis = list(proofs)
    if ver.unexcused_failures() and not problem.expect_infeasible:
        fam = get_family(problem.controller.family)
        warm = design if ver.loop.stable and all(np.isfinite(s.y).all() for s in ver.scenarios) else None
        diagnosis += diagnose_conflicts(problem, design, ver,
                                        lambda pr: fam.synthesize(pr, Tightening(), warm=warm, cache={}), verify, log)
    reference = None
    if problem.compare_with is not None:
        fam = get_family(problem.controller.family)
        ref_fn = getattr(fam, "reference_design", None) or get_family("pid").reference_design
        rdesign = ref_fn(problem, problem.compare_with)
        rver = verify(problem, rdesign)
        reference = (problem.compare_with, rdesign, rver)
    cert = certificate(problem, design, ver, history, diagnosis, reference)
    unc = verify_uncertainty(problem, design, executor, log)
    if unc:
        cert["verification"]["uncertainty"] = unc
    cert["verification"]["physical_limit"] = limits
    cert["verification"]["proofs"] = [d["requirement"] for d in proofs]
    cert["verification"]["summary"]["settling_multiple_worst"] = limits["settling_multiple_worst"]
    for sd in cert["verification"]["scenarios"]:
        sd["csv"] = f"{sd['name']}.csv"
    v, why = verdict(problem, ver, proofs, all(u["passed"] for u in unc))
    cert["verdict"] = v
    cert["passed"] = v == "pass"
    cert["expected_infeasible_ok"] = v == "infeasible_as_expected"
    cert["timing"]["wall_s"] = time.perf_counter() - t0
    validate_certificate(json.loads(dumps(cert)), "the certificate synth built")  # the model is the contract
    messages = why + [d["message"] for d in diagnosis if d["requirement"] not in PROOFS]
    messages += [f"uncertainty {u['name']}: pass-fraction lower bound {u['fraction_lower_bound']:.4g} below "
                 f"{u['requirement']['limit']:g} ({u['passed_members']}/{u['samples']} members pass)"
                 for u in unc if not u["passed"]]
    messages += box_messages(cert)
    cert = to_plain(cert)
    cert["versions"] = numerical_versions()
    trajectories = trajectories_of(ver)
    messages = list(dict.fromkeys(messages))
    decision = None
    fresh = cert
    if lock is not None:
        decision = decide_lock(problem, lock[0], cert, ver, relock, lock[1], unc)
        if decision.action in ("keep", "refresh"):
            committed = lock[0] if decision.action == "keep" else refreshed_certificate(problem, lock[0], decision.check)
            cert, trajectories, messages = _kept(committed, decision, cert)
        cert["lock"] = to_plain(decision.to_dict())
    return SolveOutcome(cert, trajectories, messages, _figures(figures, cert, problem, trajectories), decision, fresh)


def up_to_date_outcome(problem: DesignProblem, committed: dict, figures: bool = False,
                       t0: float | None = None) -> SolveOutcome | None:
    """The committed design as the outcome of a compile that does not re-solve, or None when the lock is not
    up to date (stale hashes, or it no longer verifies: then the caller designs afresh).

    The lock is re-verified exactly as ``synth verify`` does (:func:`synth.lock.check_certificate`); a lock of
    an older certificate format is refreshed (its design kept, its derived sections re-derived), any other
    kept byte for byte. No engine runs, so no engine regression can be reported: ``synth compile --resolve``
    designs afresh and compares.
    """
    t0 = time.perf_counter() if t0 is None else t0
    check = check_certificate(problem, committed)
    if not check.ok:
        return None
    action = "keep" if committed.get("certificate_format", 1) >= CERTIFICATE_FORMAT else "refresh"
    dec = LockDecision(action, "up to date: spec and plants unchanged and the committed design re-verified; not "
                       "re-solved (synth compile --resolve designs afresh and compares)",
                       committed_objective=objective_value(problem, check.verification), check=check)
    base = committed if action == "keep" else refreshed_certificate(problem, committed, check)
    stub = {"timing": {"verify_s": time.perf_counter() - t0, "wall_s": time.perf_counter() - t0},
            "versions": numerical_versions()}
    cert, trajectories, messages = _kept(base, dec, stub)
    cert["lock"] = to_plain(dec.to_dict())
    return SolveOutcome(cert, trajectories, messages, _figures(figures, cert, problem, trajectories), dec, None)


def _figures(figures: bool, cert: dict, problem: DesignProblem, trajectories: list) -> dict | None:
    """The report's PNGs, drawn where the solve ran (a worker ships bytes, not matplotlib), or None."""
    if not figures:
        return None
    from .report.plots import render_plots  # matplotlib only when figures are asked for
    return render_plots(json.loads(dumps(cert)), problem.plant, trajectories)


def _kept(committed: dict, decision: LockDecision, fresh: dict) -> tuple:
    """The committed design as this compile's outcome: its certificate with this run's build-only fields,
    the re-verified trajectories, and the messages of its verdict."""
    cert = json.loads(json.dumps(committed))
    for k in ("timing", "versions"):
        cert[k] = fresh[k]
    messages = decision.check.why + [d["message"] for d in cert.get("diagnosis", []) if d["requirement"] not in PROOFS]
    messages += box_messages(cert)
    return cert, trajectories_of(decision.check.verification), list(dict.fromkeys(messages))


def compile_spec(path: str | Path, out_dir: str | Path = "build", controllers_dir: str | Path | None = "controllers",
                 log=lambda s: None, report: bool = True, physical_limit: bool = True,
                 executor=None, relock: bool = False, resolve: bool = False) -> CompileResult:
    """Compile one spec: design, verify, and write ``out_dir/<stem>/`` and the lock certificate.

    ``report`` writes plots and HTML/Markdown; ``physical_limit`` adds the LP bound on
    settling to every step (it never changes the verdict, except that a proven-impossible
    settling requirement is a proof the spec may declare). ``executor`` (see
    :mod:`synth.executor`) runs the Monte-Carlo verification of uncertainty sets.

    The lock certificate ``controllers_dir/<stem>.json`` is written only when the verdict
    is ``pass`` or ``infeasible_as_expected``, so a failed compile never replaces the last
    good controller; a committed lock that still holds is kept byte for byte unless the
    fresh design is better by more than :data:`synth.lock.LOCK_MARGIN` or ``relock`` is set
    (:func:`synth.lock.decide_lock`). An up-to-date lock is re-verified and kept without designing
    afresh unless ``resolve`` is set (then the fresh design is compared with it).

    Returns
    -------
    CompileResult
    """
    problem = load_problem(path)
    lock = read_lock(Path(controllers_dir) / f"{Path(path).stem}.json") if controllers_dir is not None else None
    outcome = solve_problem(problem, log, physical_limit, executor, load_limit_cache(controllers_dir), report,
                            lock, relock, resolve)
    return write_compiled(path, problem, outcome, out_dir, controllers_dir, report)
