"""Lock certificates: re-check a committed certificate without re-solving, and decide when a compile may replace it.

A lock is pinned like a dependency lock. ``synth verify`` rebuilds the controller from the
certificate, verifies it again and recomputes the proofs; every recorded requirement value must
come out the same within :data:`VERIFY_REL_TOL` of the value or of the requirement's limit (or
:data:`VERIFY_ABS_TOL` absolute, whichever is largest), the verdict and every uncertainty
set's pass count exactly, and every other field of a set's record as :func:`report_changes` compares it. Tolerance relative to the limit as well as to the value, because a
small value that is a difference of large ones (0.11 % overshoot of a 1 mm step) moves by more
than 1e-6 of itself when the controller's coefficients move by 1e-10.

``synth compile`` solves afresh and then asks :func:`decide_lock` what to do with the committed
lock: keep it byte for byte while the spec's and plants' hashes are those it records, it still
verifies, and the fresh design is not better by more than :data:`LOCK_MARGIN` of the objective;
rewrite it otherwise (or with ``--relock``). A fresh design worse by more than the margin, or
one that fails where the lock passes, is an engine regression: the lock is kept and the
decision says so. Because keeping requires the lock to pass the very check ``synth verify``
makes, no kept lock can fail verify.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, replace
from pathlib import Path

from .certificate import CERTIFICATE_FORMAT, design_from_certificate, read_certificate, summary_of
from .families import get_family
from .families.base import bounds_hit
from .diagnosis import apply_proofs, failed_settling, reachability_proofs, settling_proofs, step_bounds, verdict
from .errors import InputError
from .jsonio import to_plain
from .problem import DesignProblem
from .spec.load import load_problem
from .verify.montecarlo import recorded_uncertainty, verify_uncertainty
from .verify.verifier import Verification, objective_value, verify

__all__ = ["LockCheck", "LockDecision", "check_certificate", "report_changes", "stale_reasons", "check_locked",
           "verify_locked", "read_lock",
           "decide_lock", "refreshed_certificate", "changed_numbers", "same_value", "LOCK_MARGIN", "VERIFY_REL_TOL", "VERIFY_ABS_TOL"]

VERIFY_REL_TOL = 1e-6  # a re-simulated requirement value may differ from the recorded one by this much, relative
#                        to the value or to the requirement's limit ...
VERIFY_ABS_TOL = 1e-9  # ... or by this much (absolute, in the requirement's unit), whichever is largest
LOCK_MARGIN = 0.01     # a fresh design replaces a valid lock only when its objective is better by more than 1 %


@dataclass
class LockCheck:
    """Outcome of re-checking a lock certificate: verdict, reasons, and the re-simulation (for CSVs)."""

    ok: bool
    messages: list
    verification: Verification | None = None
    certificate: dict | None = None
    why: list = field(default_factory=list)  # the verdict's reasons for the re-verified design
    uncertainty: list = field(default_factory=list)  # the uncertainty sets' reports, recomputed
    members: str = "simulated"  # how the sets' members were checked: "simulated" again, or their "recorded" summaries


def stale_reasons(problem: DesignProblem, cert: dict) -> list:
    """Why certificate ``cert`` is not the current one of ``problem``, without re-simulating (empty: it is).

    The spec's hash, every plant's hash and the computation delay must be those the certificate
    records; then an MPC's law must be the embedded OSQP law (a lock written before the law was
    OSQP's generated code is stale). Each reason ends in what to do.
    """
    msgs = []
    lock = cert.get("spec", "the certificate")
    if cert.get("spec_sha256") != problem.spec_sha256:
        msgs.append(f"spec {problem.spec_path} changed since {lock} was locked (sha256 {problem.spec_sha256[:12]} != "
                    f"{str(cert.get('spec_sha256'))[:12]}): recompile")
    locked = {p.get("name"): p.get("sha256") for p in cert.get("plants", [])}
    locked.setdefault(cert.get("plant"), cert.get("plant_sha256"))
    for p in problem.plants or (problem.plant,):
        if locked.get(p.name) != p.sha256:
            msgs.append(f"plant {p.name} ({p.path}) changed since the lock was written (or was not part of it): "
                        "recompile")
    if (cert.get("computation_delay_samples") or 0) != problem.computation_delay_samples:
        msgs.append(f"{lock} records a computation delay of {cert.get('computation_delay_samples') or 0} samples, the "
                    f"spec {problem.computation_delay_samples}: recompile")
    if msgs:
        return msgs
    entry = cert.get("controller") or {}
    if entry.get("type") == "mpc":  # the law verified and exported is OSQP's embedded one; an older law is stale
        from .families.mpc import embedded_law_problems
        bad = embedded_law_problems(entry.get("law"), getattr(problem.controller, "osqp_max_iter", 4000))
        if bad:
            why = "; ".join(bad[:4]) + ("; ..." if len(bad) > 4 else "")
            return [f"the MPC law of the certificate of {lock} is not the embedded OSQP law this "
                    f"synth verifies and exports ({why}): recompile with --relock"]
    return []


def check_certificate(problem: DesignProblem, cert: dict, ver: Verification | None = None,
                      uncertainty: list | None = None, members: str = "simulated", timed: bool = True) -> LockCheck:
    """Re-check certificate ``cert`` against ``problem`` (pure: no files).

    The controller is rebuilt from the certificate and verified again (``ver``, when given,
    is that verification already computed for the same controller in this process); the
    proofs of infeasibility are recomputed; every recorded requirement value must come out
    the same within :data:`VERIFY_REL_TOL` / :data:`VERIFY_ABS_TOL`, the verdict and the pass
    counts of the uncertainty sets exactly, and the rest of each set's record as :func:`report_changes`
    says. An MPC certificate whose law is not the embedded OSQP law
    (:func:`synth.families.mpc.embedded_law_problems`: a lock written before the law was OSQP's generated
    code) is refused before anything is re-simulated.

    ``members`` says how the uncertainty sets' members are checked: ``"simulated"`` (each verified
    again, the Monte-Carlo of :func:`synth.verify.montecarlo.verify_uncertainty`) or ``"recorded"``
    (their recorded summaries: drawn again from the seed, their models' DC gains and unreachable
    levels, every derived number of the report and a gain set's interval, but not their simulations;
    :func:`synth.verify.montecarlo.recorded_uncertainty`). The design and its design members are verified
    again either way. ``uncertainty``, when given, is the simulated reports already computed.

    ``timed`` False runs an MPC's scenarios in its compiled loop (the same law to rounding, about ten
    times faster, no per-sample step times; :func:`synth.verify.verifier.verify`): what ``synth
    verify`` needs, where nothing reads step times. A compile and a C export keep the timed runs: the
    build reports the step times, and the export replays the law sample by sample.
    """
    if members not in ("simulated", "recorded"):
        raise ValueError(f"members must be 'simulated' or 'recorded', not {members!r}")
    msgs = stale_reasons(problem, cert)
    if msgs:
        return LockCheck(False, msgs, None, cert)
    problem, missing = with_joined_pool(problem, cert)
    if missing:
        return LockCheck(False, [f"design-pool member {n} that joined synthesis is not in the spec's pool: recompile"
                                 for n in missing[:3]], None, cert)
    design = design_from_certificate(cert, problem)
    ver = verify(problem, design, timed=timed) if ver is None else ver
    cache = {e["key"]: e for e in cert.get("verification", {}).get("physical_limit", {}).get("entries", [])}
    failed = failed_settling(ver)
    proofs = reachability_proofs(problem) + (settling_proofs(problem, step_bounds(problem, cache, only=failed))
                                             if failed else [])
    apply_proofs(problem, ver, proofs)
    if uncertainty is not None:
        unc = uncertainty
    elif members == "recorded" and problem.uncertainty:
        unc, problems = recorded_uncertainty(problem, design, cert["verification"].get("uncertainty") or [],
                                             VERIFY_REL_TOL)
        msgs += problems
    else:
        unc = verify_uncertainty(problem, design) if problem.uncertainty else []
    v, why = verdict(problem, ver, proofs, all(u["passed"] for u in unc))
    if v != cert.get("verdict"):
        msgs.append(f"verdict is {v} now, certificate says {cert.get('verdict')}")
    if v == "fail":
        msgs += why
    # the certificate's numbers must be the ones the checked-in controller produces now
    old = {(s["name"], r["name"], r.get("step")): r["value"] for s in cert["verification"]["scenarios"]
           for r in s["requirements"]}
    for s in ver.scenarios:
        for r in s.requirements:
            v0 = old.get((s.name, r.name, r.step))
            if isinstance(v0, (int, float)) and math.isfinite(r.value) and not same_value(v0, r.value, r.limit):
                msgs.append(f"{s.name}: {r.name} re-simulated as {r.value:.6g}, certificate says {v0:.6g}")
    if unc:
        old_u = {u["name"]: u for u in cert["verification"].get("uncertainty", [])}
        for rep in unc:
            u0 = old_u.get(rep["name"])
            if u0 is None:
                msgs.append(f"uncertainty set {rep['name']} is not in the certificate: recompile")
                continue
            if u0["passed_members"] != rep["passed_members"] or u0["samples"] != rep["samples"]:
                msgs.append(f"uncertainty {rep['name']}: {rep['passed_members']}/{rep['samples']} members pass now, "
                            f"certificate says {u0['passed_members']}/{u0['samples']}")
            msgs += report_changes(rep, u0, compare_members=uncertainty is not None or members == "simulated")
    mode = "recorded" if members == "recorded" and uncertainty is None and problem.uncertainty else "simulated"
    return LockCheck(not msgs, msgs, ver, cert, why, unc, mode)


# text that prints numbers (to a few digits): a recomputed number may print differently; the numbers are compared
_PRINTED = frozenset({"failures", "statement", "proven_by"})
CHANGES_LISTED = 5  # per set, the record's changes named in full (then how many more)


def report_changes(report: dict, recorded: dict, compare_members: bool = True) -> list:
    """How an uncertainty set's recorded entry differs from the report made again (simulated or derived from its
    recorded members): every field both hold, numbers within the tolerance of ``synth verify``
    (:data:`VERIFY_REL_TOL` relative to the larger, or :data:`VERIFY_ABS_TOL`), other values exactly; text that
    prints numbers is left to the numbers. ``compare_members`` False leaves the members out (a report derived
    from them). A field the report has and the record lacks is of an older certificate, and not compared."""
    diffs: list = []
    for key in sorted(set(report) & set(recorded)):
        if key == "members" and not compare_members:
            continue
        _differences(report[key], recorded[key], key, diffs)
    out = [f"uncertainty {report['name']}: {d}" for d in diffs[:CHANGES_LISTED]]
    if len(diffs) > CHANGES_LISTED:
        out.append(f"uncertainty {report['name']}: {len(diffs) - CHANGES_LISTED} more recorded fields differ")
    return out


def _as_number(x):
    """A number of a report or a certificate as a float (``"inf"``, ``"-inf"``, ``"nan"`` too), else None."""
    if isinstance(x, bool) or x is None:
        return None
    if isinstance(x, (int, float)):
        return float(x)
    if isinstance(x, str) and x in ("inf", "-inf", "nan"):
        return float(x)
    try:  # numpy scalars
        return float(x) if hasattr(x, "dtype") else None
    except (TypeError, ValueError):
        return None


def _differences(now, rec, path: str, out: list) -> None:
    a, b = _as_number(now), _as_number(rec)
    if a is not None and b is not None:
        same = a == b or (math.isnan(a) and math.isnan(b)) or (
            math.isfinite(a) and math.isfinite(b) and abs(a - b) <= max(VERIFY_REL_TOL * max(abs(a), abs(b)),
                                                                           VERIFY_ABS_TOL))
        if not same:
            out.append(f"{path} is {now!r} now, certificate says {rec!r}")
    elif isinstance(now, dict) and isinstance(rec, dict):
        for k in sorted(set(now) & set(rec)):
            if k not in _PRINTED:
                _differences(now[k], rec[k], f"{path}.{k}", out)
    elif isinstance(now, (list, tuple)) and isinstance(rec, list):
        if len(now) != len(rec):
            out.append(f"{path} has {len(now)} entries now, certificate {len(rec)}")
        else:
            for i, (x, y) in enumerate(zip(now, rec)):
                _differences(x, y, f"{path}[{i}]", out)
    elif now != rec:
        out.append(f"{path} is {now!r} now, certificate says {rec!r}")


def with_joined_pool(problem: DesignProblem, cert: dict) -> tuple:
    """``problem`` with the design-pool members the certificate says joined synthesis (in its order), and the
    names it lists that the spec's pools do not hold."""
    names = [n for u in (cert.get("verification") or {}).get("uncertainty") or []
             for n in (u.get("design_pool") or {}).get("joined_synthesis") or []]
    have = {m.name for m in problem.design_members}
    names = [n for n in names if n not in have]
    if not names:
        return problem, []
    pool = {m.name: m for us in problem.uncertainty for m in us.pool}
    missing = [n for n in names if n not in pool]
    if missing:
        return problem, missing
    return replace(problem, design_members=tuple(problem.design_members) + tuple(pool[n] for n in names)), []


def same_value(recorded: float, value: float, limit: float) -> bool:
    """Whether a re-verified requirement value matches the recorded one (the tolerance of ``synth verify``)."""
    lim = abs(limit) if math.isfinite(limit) else 0.0
    tol = max(VERIFY_REL_TOL * max(abs(recorded), abs(value), lim), VERIFY_ABS_TOL)
    return abs(recorded - value) <= tol


def check_locked(spec_path: str | Path, controllers_dir: str | Path = "controllers",
                 members: str = "simulated", timed: bool = True) -> LockCheck:
    """Re-check the committed certificate ``controllers_dir/<stem>.json`` of a spec (see :func:`check_certificate`,
    and there for ``members`` and ``timed``)."""
    spec_path = Path(spec_path)
    lock = Path(controllers_dir) / f"{spec_path.stem}.json"
    if not lock.is_file():
        return LockCheck(False, [f"no certificate {lock}: run 'synth compile {spec_path}' and commit it"])
    cert = read_certificate(lock)
    res = check_certificate(load_problem(spec_path), cert, members=members, timed=timed)
    res.messages = [m.replace(f"{cert.get('spec', 'the certificate')} was locked", f"{lock} was written")
                    for m in res.messages]
    return res


def verify_locked(spec_path: str | Path, controllers_dir: str | Path = "controllers",
                  members: str = "simulated") -> tuple[bool, list]:
    """Re-check the checked-in certificate of a spec, as ``synth verify`` does (:func:`check_locked`, an MPC's
    scenarios in its compiled loop).

    Parameters
    ----------
    spec_path : path
    controllers_dir : path
    members : {"simulated", "recorded"}
        Verify the uncertainty sets' members again, or check their recorded summaries (see
        :func:`check_certificate`).

    Returns
    -------
    ok : bool
    messages : list of str
        Why it failed (hash mismatch, requirement no longer met, values that moved).
    """
    res = check_locked(spec_path, controllers_dir, members, timed=False)
    return res.ok, res.messages


def read_lock(path: str | Path) -> tuple[dict | None, str | None]:
    """The committed lock at ``path``: ``(certificate, None)``, ``(None, None)`` when there is none, or
    ``(None, why)`` when the file is not valid JSON or not a synth certificate (a successful compile replaces it)."""
    path = Path(path)
    if not path.exists():
        return None, None
    try:
        return read_certificate(path), None
    except InputError as exc:
        return None, f"{exc}; it is replaced only by a successful compile"


@dataclass
class LockDecision:
    """What a compile does with the committed lock, and why (recorded in ``build/<spec>/controller.json``)."""

    action: str                       # "keep" (the file is not touched), "refresh" (the committed design, its
    #                                   certificate re-derived in this version's format) or "write" (the fresh design)
    reason: str
    changes: list = field(default_factory=list)   # "settling 0.56 -> 0.54 s" lines for a rewritten lock
    regression: str | None = None     # the fresh design is worse than the committed one beyond the margin
    committed_objective: float | None = None
    fresh_objective: float | None = None
    check: LockCheck | None = None

    def to_dict(self) -> dict:
        return {"action": self.action, "reason": self.reason, "changes": list(self.changes),
                "engine_regression": self.regression, "margin": LOCK_MARGIN,
                "committed_objective": self.committed_objective, "fresh_objective": self.fresh_objective}


def _finite(x) -> bool:
    return isinstance(x, (int, float)) and math.isfinite(x)


def decide_lock(problem: DesignProblem, committed: dict | None, fresh: dict, fresh_ver: Verification,
                relock: bool = False, committed_error: str | None = None, fresh_uncertainty: list | None = None
                ) -> LockDecision:
    """Keep the committed lock or write the fresh certificate ``fresh`` (see the module docstring).

    ``fresh_ver`` is the fresh design's verification; when the fresh controller is the committed
    one to the last bit, it stands in for the lock's re-verification (same process, same inputs).
    """
    fresh_ok = fresh.get("verdict") in ("pass", "infeasible_as_expected")
    f_obj = objective_value(problem, fresh_ver) if fresh_ver is not None else None
    if committed is None:
        reason = committed_error or "no lock was committed"
        return LockDecision("write", reason, fresh_objective=f_obj)
    if relock:
        return LockDecision("write", "asked to (--relock)", changed_numbers(committed, fresh, problem.objective),
                            fresh_objective=f_obj)
    # observer_noise is derived from the law (LQR, MPC), and locks written before it lack it: the same law either way
    same = ({k: v for k, v in (committed.get("controller") or {}).items() if k != "observer_noise"}
            == {k: v for k, v in (fresh.get("controller") or {}).items() if k != "observer_noise"})
    check = check_certificate(problem, committed, fresh_ver if same else None,
                              fresh_uncertainty if same else None)
    if not check.ok:
        return LockDecision("write", "the committed lock no longer holds: " + "; ".join(check.messages[:3]),
                            changed_numbers(committed, fresh, problem.objective), fresh_objective=f_obj, check=check)
    c_obj = objective_value(problem, check.verification)
    dec = LockDecision("keep", "spec and plants unchanged and the committed design re-verified",
                       committed_objective=c_obj, fresh_objective=f_obj, check=check)
    what = f"{problem.objective} {_num(f_obj)} against the committed {_num(c_obj)}"
    if not fresh_ok:
        dec.regression = f"the fresh design's verdict is {fresh.get('verdict')} where the committed design passes"
    elif _finite(c_obj) and _finite(f_obj):
        scale = max(abs(c_obj), 1e-300)
        if f_obj < c_obj - LOCK_MARGIN * scale:
            dec.action, dec.reason = "write", f"the fresh design is better by more than {LOCK_MARGIN:.0%}: {what}"
            dec.changes = changed_numbers(committed, fresh, problem.objective)
        elif f_obj > c_obj + LOCK_MARGIN * scale:
            dec.regression = (f"the fresh design is worse by more than {LOCK_MARGIN:.0%} ({what}, "
                              f"{(f_obj / c_obj - 1) * 100:+.2f} %)")
        else:
            dec.reason += f"; the fresh design is within {LOCK_MARGIN:.0%} ({what})"
    if dec.action == "keep" and committed.get("certificate_format", 1) < CERTIFICATE_FORMAT:
        dec.action = "refresh"
        dec.reason = (f"certificate format {committed.get('certificate_format', 1)} -> {CERTIFICATE_FORMAT}: the "
                      f"committed design is kept and its certificate re-derived by this version ({dec.reason})")
    elif _finite(c_obj) and not _finite(f_obj):
        dec.regression = f"the fresh design's {problem.objective} is {_num(f_obj)}, the committed {_num(c_obj)}"
    elif _finite(f_obj) and not _finite(c_obj):
        dec.action, dec.reason = "write", f"the fresh design has a finite objective: {what}"
        dec.changes = changed_numbers(committed, fresh, problem.objective)
    return dec


def refreshed_certificate(problem: DesignProblem, committed: dict, check: LockCheck) -> dict:
    """The committed certificate in this version's format: its design, hashes, solver report and proofs as
    committed, every section derived from the design (scenarios, frequency, summary, uncertainty) taken from the
    re-verification ``check`` made (which passed, so each recorded value is unchanged within the verify tolerance)."""
    cert = json.loads(json.dumps(committed))
    ver = check.verification
    old = cert.setdefault("verification", {})
    csv = {s["name"]: s.get("csv") for s in old.get("scenarios", [])}
    old["scenarios"] = [dict(s.to_dict(), csv=csv.get(s.name) or f"{s.name}.csv") for s in ver.scenarios]
    old["frequency"] = ver.frequency_dict()
    summary = summary_of(ver)
    summary["settling_multiple_worst"] = old.get("summary", {}).get("settling_multiple_worst")
    old["summary"] = summary
    if check.uncertainty:
        old["uncertainty"] = check.uncertainty
    solver = cert.get("solver") or {}
    box = solver.get("box")
    if box and solver.get("x") is not None:  # the bounds the committed design lies on, by this version's box kinds
        names, _, _, kinds = get_family(problem.controller.family).space(problem)
        if list(names) == list(box.get("coordinates", [])):
            box["bounds_hit"] = bounds_hit(names, box["lower"], box["upper"], kinds, solver["x"])
    keys = list(cert)
    cert["certificate_format"] = CERTIFICATE_FORMAT
    # the field sits where a fresh certificate has it (after synth_version): the file reads like a new one
    order = keys[:1] + ["certificate_format"] + [k for k in keys[1:] if k != "certificate_format"]
    return to_plain({k: cert[k] for k in order})


def _num(x) -> str:
    return f"{x:.6g}" if _finite(x) else str(x)


_SUMMARY = (("settling_time_s_worst", "settling", "s"), ("overshoot_pct_worst", "overshoot", "%"),
            ("rise_time_s_worst", "rise", "s"), ("phase_margin_deg_worst", "PM", "deg"))
_PARAMS = ("Kc", "Kp", "Ki", "Kd", "T", "T_f", "Ka", "b", "c", "q", "q_i", "observer_factor", "horizon", "rho", "sigma",
           "disturbance_noise")


def changed_numbers(old: dict, new: dict, objective: str = "fastest_settling", limit: int = 8) -> list:
    """The few numbers that differ between two certificates: verdict, summary metrics, controller parameters.

    Each as ``"name old -> new unit"`` (6 significant digits), differences below 1e-9 relative ignored.
    """
    out = []
    if old.get("verdict") != new.get("verdict"):
        out.append(f"verdict {old.get('verdict')} -> {new.get('verdict')}")

    def differ(a, b) -> bool:
        if _finite(a) and _finite(b):
            return not math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12)
        return a != b

    so = (old.get("verification") or {}).get("summary", {})
    sn = (new.get("verification") or {}).get("summary", {})
    for key, label, unit in _SUMMARY:
        if key in so or key in sn:
            a, b = so.get(key), sn.get(key)
            if differ(a, b):
                out.append(f"{label} {_num(a)} -> {_num(b)} {unit}")
    co, cn = old.get("controller") or {}, new.get("controller") or {}
    if co.get("type") != cn.get("type"):
        out.append(f"family {co.get('type')} -> {cn.get('type')}")
    for k in _PARAMS:
        a, b = co.get(k), cn.get(k)
        if (a is not None or b is not None) and not isinstance(a, (list, dict)) and differ(a, b):
            out.append(f"{k} {_num(a)} -> {_num(b)}")
    if not out and json.dumps(co, sort_keys=True) != json.dumps(cn, sort_keys=True):
        out.append("controller realisation changed (parameters as before to 9 digits)")
    return out[:limit]
