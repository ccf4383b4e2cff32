"""The one place the stages meet: spec -> plant -> problem -> solve -> controller -> verify -> report.

``compile_spec`` runs the whole chain for one spec and writes its outputs;
``verify_locked`` re-checks a checked-in certificate without re-solving.
"""
from __future__ import annotations

import hashlib
import json
import math
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from . import __version__
from .errors import SpecError
from .families import get_family
from .families.base import Design, Tightening
from .problem import DesignProblem
from .report.files import csv_text, staged_directory, write_json_atomic, write_text_atomic
from .sim.closedloop import StateSpace
from .spec.load import load_problem
from .verify.verifier import Verification, verify

__all__ = ["CompileResult", "SolveOutcome", "compile_spec", "solve_problem", "write_compiled", "verify_uncertainty",
           "diagnose_reachability", "design_and_verify", "verify_locked", "design_from_certificate", "certificate"]


@dataclass
class CompileResult:
    """Outcome of compiling one spec."""

    spec: str
    passed: bool
    expected_infeasible_ok: bool
    certificate: dict
    messages: list
    out_dir: Path | None = None

    @property
    def ok(self) -> bool:
        return self.passed or self.expected_infeasible_ok


def diagnose_reachability(problem: DesignProblem) -> list:
    """Reference levels that no admissible voltage can hold in steady state, on any named plant.

    For a stable plant with DC gain K, a constant output y needs u = y / K; it is
    reachable iff u_min <= y / K <= u_max. Returns one diagnosis per unreachable level and plant.
    """
    out = []
    named = problem.plants or (problem.plant,)
    for plant in named:
        K = plant.dc_gain
        unit = plant.output_unit
        lo, hi = sorted((K * problem.u_min, K * problem.u_max))
        on = f" on {plant.name}" if len(named) > 1 else ""
        for sc in problem.scenarios:
            for ev in sc.events:
                if not (lo - 1e-12 <= ev.value <= hi + 1e-12):
                    need = ev.value / K if K != 0 else math.inf
                    reach = hi if ev.value > 0 else lo
                    out.append({
                        "requirement": "steady_state_reachability", "scenario": sc.name, "plant": plant.name,
                        "reference": ev.value, "unit": unit, "voltage_needed_V": need,
                        "largest_reachable": reach,
                        "message": (f"scenario {sc.name!r}{on}: holding {ev.value:g} {unit} needs {need:.4g} V in steady "
                                    f"state (DC gain {K:.4g} {unit}/V), outside the actuator limits [{problem.u_min:g}, "
                                    f"{problem.u_max:g}] V; the largest reachable value is {reach:.4g} {unit}"),
                    })
    return out


def attach_settling_limits(problem: DesignProblem, ver: Verification) -> dict:
    """Add, to every step's metrics, the physical lower bound on its settling time and the design's multiple of it.

    Returns a summary: the worst (largest) multiple and the LP count.
    """
    from .analysis.limits import settling_time_lower_bound
    plants = {p.name: p for p in problem.members}
    cache = {}
    worst = None
    solves = 0
    for s in ver.scenarios:
        plant = plants.get(s.plant, problem.plant)
        G = problem.with_plant(plant).plant_ss()
        for st in s.metrics["steps"]:
            ts = st.get("settling_time_s")
            if not isinstance(ts, (int, float)) or not math.isfinite(ts):
                continue
            key = (plant.name, round(st["from"], 15), round(st["to"], 15))
            mirrored = (plant.name, round(-st["from"], 15), round(-st["to"], 15))
            if math.isclose(problem.u_min, -problem.u_max) and mirrored in cache:
                key = mirrored
            if key not in cache:
                cache[key] = settling_time_lower_bound(G, problem.Ts, st["from"], st["to"], problem.u_min,
                                                       problem.u_max, problem.requirements.settling_band,
                                                       t_upper=max(min(ts, 10.0), problem.Ts))
                solves += cache[key]["lp_solves"]
            lb = cache[key]["lower_bound_s"]
            st["settling_lower_bound_s"] = lb
            st["settling_multiple"] = (ts / lb) if lb else None
            st["settling_lower_bound_lp_timeouts"] = cache[key].get("lp_timeouts", 0)
            if st["settling_multiple"] is not None:
                worst = st["settling_multiple"] if worst is None else max(worst, st["settling_multiple"])
    return {"settling_multiple_worst": worst, "lp_solves": solves,
            "definition": "design settling time / shortest settling time of any input within the voltage limits "
                          "(LP feasibility + bisection on the plant model)"}


def _worst_settling(ver: Verification) -> float:
    v = ver.worst("settling_time")
    return v if v is not None else math.nan


def _tighten(t: Tightening, ver: Verification) -> Tightening:
    kw = {}
    for _, r in ver.failures():
        excess = abs(r.value - r.limit) / max(abs(r.limit), 1e-12) if math.isfinite(r.value) else 0.2
        if r.name == "overshoot":
            kw["overshoot"] = min(0.9, max(kw.get("overshoot", t.overshoot), t.overshoot + excess + 0.05))
        elif r.name == "rise_time":
            kw["rise_time"] = min(0.9, max(kw.get("rise_time", t.rise_time), t.rise_time + excess + 0.03))
        elif r.name == "settling_time":
            kw["settling_time"] = min(0.9, max(kw.get("settling_time", t.settling_time), t.settling_time + excess + 0.03))
            kw["band"] = min(0.9, t.band + 0.1)
        elif r.name == "tracking_error":
            kw["tracking_error"] = min(0.9, t.tracking_error + excess + 0.05)
        elif r.name in ("phase_margin", "closed_loop_stable"):
            deficit = (r.limit - r.value) if r.name == "phase_margin" and math.isfinite(r.value) else 5.0
            kw["phase_margin_deg"] = t.phase_margin_deg + max(deficit, 0) + 2.0
    return replace(t, round=t.round + 1, **kw)


def design_and_verify(problem: DesignProblem, log=lambda s: None):
    """Synthesize with the spec's family, verify exactly, and refine a bounded number of times.

    Returns
    -------
    design : Design
    verification : Verification
    history : list of dict
        One entry per solve: what was tightened, solver status, verdict.
    """
    fam = get_family(problem.controller.family)
    cfg = problem.controller
    t = Tightening()
    history = []
    cache: dict = {}
    design = fam.synthesize(problem, t, cache=cache)
    ver = verify(problem, design)
    history.append(_round_entry("initial", t, design, ver))
    # an exact search already verified every candidate it tried: tightening a surrogate has nothing to act on
    exact = design.method == "search"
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
    return design, ver, history


_REQ_FIELD = {"overshoot": "overshoot_max", "rise_time": "rise_time_max", "settling_time": "settling_time_max",
              "phase_margin": "phase_margin_min", "gain_margin": "gain_margin_min",
              "tracking_error": "tracking_error_max", "zero_steady_state_error": "zero_steady_state_error"}


def _without(problem: DesignProblem, name: str) -> DesignProblem:
    field = _REQ_FIELD[name]
    off = False if field == "zero_steady_state_error" else None
    scs = tuple(replace(sc, requirements=sc.requirements.replace(**{field: off})) for sc in problem.scenarios)
    return replace(problem, requirements=problem.requirements.replace(**{field: off}), scenarios=scs)


def diagnose_conflicts(problem: DesignProblem, design: Design, ver: Verification, log=lambda s: None) -> list:
    """Which failed requirements conflict with the rest, and the best value each reaches while the others hold.

    For every failed requirement R the problem is re-solved without R (warm-started from the
    failed design) and the result is verified against the *full* spec. If everything but R then
    holds, {R} is a smallest conflicting set on its own, and R's value in that design is the best
    the optimiser found while the others hold (an achievable bound, not a proof of optimality).
    """
    fam = get_family(problem.controller.family)
    out = []
    failed = sorted({r.name for _, r in ver.failures() if r.name in _REQ_FIELD})
    for name in failed:
        relaxed = _without(problem, name)
        try:
            warm = design if ver.loop.stable and all(np.isfinite(s.y).all() for s in ver.scenarios) else None
            d = fam.synthesize(relaxed, Tightening(), warm=warm, cache={})
        except Exception as exc:  # a diagnosis must not turn a "not met" into a crash
            out.append({"requirement": "conflict", "relaxed": name, "message": f"re-solve without {name} failed: {exc}"})
            continue
        v = verify(problem, d)
        others = [f"{s}: {r.name}" for s, r in v.failures() if r.name != name]
        vals = [r for s in v.scenarios for r in s.requirements if r.name == name] + \
               [r for r in v.frequency_requirements if r.name == name]
        worst = max(vals, key=lambda r: -r.slack) if vals else None
        entry = {"requirement": "conflict", "relaxed": name, "others_hold": not others,
                 "best_value": worst.value if worst else None, "limit": worst.limit if worst else None,
                 "unit": worst.unit if worst else None}
        if not others and worst is not None:
            entry["message"] = (f"{name} conflicts with the other requirements: with all of them met, the best "
                                f"{name} found is {worst.value:.4g} {worst.unit} against the limit {worst.limit:g}")
        else:
            entry["message"] = (f"without {name} the design still fails {len(others)} other requirement(s) "
                                f"({', '.join(others[:3])}): the conflict involves more than {name}")
        log("  diagnosis: " + entry["message"])
        out.append(entry)
    if not design.solver.get("success", True):
        out.append({"requirement": "solver", "status": design.solver.get("status"),
                    "message": f"the optimiser stopped with status {design.solver.get('status')} after "
                               f"{design.solver.get('iterations')} iterations"})
    return out


def _round_entry(label, t, design, ver):
    return {"round": label, "status": design.solver.get("status"), "iterations": design.solver.get("iterations"),
            "wall_s": design.solver.get("wall_s"), "passed": ver.passed,
            "failures": [f"{s}: {r.name} {r.value:.4g} (limit {r.limit:g})" for s, r in ver.failures()],
            "tightening": {k: v for k, v in t.__dict__.items() if k != "round"}}


def _worst_phase_margin(ver: Verification):
    """Smallest |PM| over every crossover of every member plant (the nominal loop's when there is one plant)."""
    loops = [v.loop for _, v in ver.members] or [ver.loop]
    vals = [lp.margins.min_abs_phase_margin_deg for lp in loops if lp.margins.crossovers]
    return min(vals) if vals else None


def _summary(ver: Verification) -> dict:
    return {"passed": ver.passed,
            "settling_time_s_worst": ver.worst("settling_time"), "overshoot_pct_worst": ver.worst("overshoot"),
            "rise_time_s_worst": ver.worst("rise_time"),
            "phase_margin_deg": _worst_phase_margin(ver),
            "gain_crossover_hz": ver.loop.margins.gain_crossover_hz,
            "u_peak_V": max(max(abs(s.metrics["u_max_V"]), abs(s.metrics["u_min_V"])) for s in ver.scenarios)}


def _controller_dict(problem: DesignProblem, design: Design) -> dict:
    ss = design.controller
    d = {"type": design.family, "Ts": problem.Ts, "num": [float(v) for v in design.num],
         "den": [float(v) for v in design.den]}
    d.update(design.parameters)
    d["state_space"] = {"A": ss.A.tolist(), "B": ss.B.tolist(), "C": ss.C.tolist(), "D": ss.D,
                        "anti_windup": [float(v) for v in design.anti_windup],
                        "note": "error-to-voltage realisation; back-calculation adds anti_windup * (u - u_cmd) to the state update"}
    return d


def certificate(problem: DesignProblem, design: Design | None, ver: Verification | None, history, diagnosis,
                reference=None) -> dict:
    """The certificate (controller.json) as a plain dict."""
    plant = problem.plant
    expected = set(problem.expect_infeasible)
    found = {d["requirement"] for d in diagnosis}
    cert = {
        "synth_version": __version__,
        "spec": problem.spec_path,
        "spec_sha256": problem.spec_sha256,
        "plant": plant.name,
        "plant_file": plant.path,
        "plant_sha256": plant.sha256,
        "plant_form_used": plant.form_used,
        "passed": bool(ver is not None and ver.passed
                       and not any(d["requirement"] == "steady_state_reachability" for d in diagnosis)),
        "plants": _plant_table(problem),
        "expect_infeasible": sorted(expected),
        "diagnosis": diagnosis,
        "actuator": {"min_V": problem.u_min, "max_V": problem.u_max},
        "objective": problem.objective,
    }
    cert["expected_infeasible_ok"] = bool(expected) and expected <= found
    if design is not None:
        cert["controller"] = _controller_dict(problem, design)
        cert["method"] = design.method
    if ver is not None:
        cert["verification"] = {"scenarios": [s.to_dict() for s in ver.scenarios], "frequency": ver.frequency_dict(),
                                "summary": _summary(ver)}
    if design is not None:
        solver = {k: v for k, v in design.solver.items()}
        solver["rounds"] = history
        solver["wall_s_total"] = float(sum((h.get("wall_s") or 0.0) for h in history))
        cert["solver"] = solver
    if reference is not None:
        ref_cfg, rdesign, rver = reference
        cert["comparison"] = _comparison(problem, design, ver, ref_cfg, rdesign, rver)
    return cert


def _plant_table(problem: DesignProblem) -> list:
    """Every plant the design was verified on, with its discrete model (members of sampled sets included)."""
    rows = []
    named = problem.plants or (problem.plant,)
    for i, p in enumerate(named):
        rows.append({"name": p.name, "role": "nominal" if i == 0 else "named", "file": p.path, "sha256": p.sha256,
                     "form_used": p.form_used, "num": [float(v) for v in p.num], "den": [float(v) for v in p.den]})
    for p in problem.design_members:
        rows.append({"name": p.name, "role": "design_sample", "num": [float(v) for v in p.num],
                     "den": [float(v) for v in p.den]})
    return rows


def verify_uncertainty(problem: DesignProblem, design: Design, executor=None, log=lambda s: None) -> list:
    """Monte-Carlo report of every uncertainty set of ``problem`` for ``design``."""
    from .verify.montecarlo import uncertainty_report, verify_members
    if not problem.uncertainty:
        return []
    part = {"controller": _controller_dict(problem, design), "method": design.method}
    out = []
    for us in problem.uncertainty:
        members = verify_members(problem, part, us.members, executor)
        rep = uncertainty_report(us.label, us.of, us.config, members)
        log(f"  uncertainty {us.label}: {rep['passed_members']}/{rep['samples']} members pass "
            f"(lower bound {rep['fraction_lower_bound']:.3f} at {rep['confidence']:g})")
        out.append(rep)
    return out


def _comparison(problem, design, ver, ref_cfg, rdesign, rver) -> dict:
    ours = _summary(ver) if ver is not None else None
    theirs = _summary(rver)
    table = []
    for key, unit in (("settling_time_s_worst", "s"), ("overshoot_pct_worst", "%"), ("rise_time_s_worst", "s"),
                      ("phase_margin_deg", "deg"), ("u_peak_V", "V")):
        a = ours.get(key) if ours else None
        b = theirs.get(key)
        table.append({"metric": key, "unit": unit, "design": a, "published": b,
                      "ratio": (a / b if (a is not None and b not in (None, 0) and math.isfinite(a) and math.isfinite(b)) else None)})
    return {"published": {"name": ref_cfg.name, "source": ref_cfg.source, "note": ref_cfg.note,
                          "controller": {"num": [float(v) for v in rdesign.num], "den": [float(v) for v in rdesign.den],
                                         **({k: v for k, v in rdesign.parameters.items() if k not in ("num", "den")})},
                          "passed": rver.passed,
                          "failures": [f"{s}: {r.name} {r.value:.4g} (limit {r.limit:g})" for s, r in rver.failures()],
                          "frequency": {k: v for k, v in rver.frequency_dict().items() if k in
                                        ("min_abs_phase_margin_deg", "gain_crossover_hz", "crossovers", "stable")},
                          "scenarios": [{"name": s.name, "passed": s.passed, "steps": s.metrics["steps"],
                                         "tracking_error_max": s.metrics["tracking_error_max"]} for s in rver.scenarios]},
            "table": table}


def _write_outputs(out: Path, cert: dict, trajectories: list, plant, report: bool = True) -> None:
    from .report.build import write_report
    from .report.files import plain
    with staged_directory(out) as tmp:
        for tr, sd in zip(trajectories, cert["verification"]["scenarios"]):
            write_text_atomic(tmp / sd["csv"], csv_text(tr))
        write_json_atomic(tmp / "controller.json", cert)
        if report:
            write_report(json.loads(json.dumps(plain(cert))), tmp, plant)


@dataclass
class SolveOutcome:
    """What solving one problem produces, before anything is written: certificate, trajectories, messages."""

    certificate: dict
    trajectories: list
    messages: list


def solve_problem(problem: DesignProblem, log=lambda s: None, physical_limit: bool = True,
                  executor=None) -> SolveOutcome:
    """Design, verify, diagnose and certify one problem; pure (reads and writes no files).

    This is the unit of work a batch compile ships to a process pool or a Dask worker.
    """
    t0 = time.perf_counter()
    diagnosis = diagnose_reachability(problem)
    for d in diagnosis:
        log("  infeasible: " + d["message"])
    design, ver, history = design_and_verify(problem, log)
    if not ver.passed and not diagnosis:
        diagnosis = diagnose_conflicts(problem, design, ver, log)
    limits = attach_settling_limits(problem, ver) if physical_limit else {"settling_multiple_worst": None,
                                                                             "skipped": True}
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
        cert["passed"] = bool(cert["passed"] and all(u["passed"] for u in unc))
    cert["verification"]["physical_limit"] = limits
    cert["verification"]["summary"]["settling_multiple_worst"] = limits["settling_multiple_worst"]
    for sd in cert["verification"]["scenarios"]:
        sd["csv"] = f"{sd['name']}.csv"
    cert["wall_s"] = time.perf_counter() - t0
    messages = [f"{s}: {r.name} = {r.value:.4g} {r.unit}, limit {r.limit:g} ({'short' if r.kind == 'min' else 'over'} by "
                f"{abs(r.slack):.3g} {r.unit})" for s, r in ver.failures()]
    messages = messages + [d["message"] for d in diagnosis]
    messages += [f"uncertainty {u['name']}: pass-fraction lower bound {u['fraction_lower_bound']:.4g} below "
                 f"{u['requirement']['limit']:g} ({u['passed_members']}/{u['samples']} members pass)"
                 for u in unc if not u["passed"]]
    trajectories = [{"t": s.t, "r": s.r, "y": s.y, "u": s.u} for s in ver.scenarios]
    return SolveOutcome(cert, trajectories, messages)


def write_compiled(path: str | Path, problem: DesignProblem, outcome: SolveOutcome, out_dir: str | Path = "build",
                   controllers_dir: str | Path | None = "controllers", report: bool = True) -> CompileResult:
    """Write a solved problem's outputs: ``out_dir/<stem>/`` (staged, atomic) and, when it verified, the lock."""
    path = Path(path)
    cert = outcome.certificate
    if controllers_dir is not None:
        cert["other_designs"] = _other_designs(Path(controllers_dir), path.stem, problem.plant.name)
    out = Path(out_dir) / path.stem
    _write_outputs(out, cert, outcome.trajectories, problem.plant, report)
    res = CompileResult(str(path), cert["passed"], cert["expected_infeasible_ok"], cert, outcome.messages, out)
    if controllers_dir is not None and res.ok:
        write_json_atomic(Path(controllers_dir) / f"{path.stem}.json", cert)
    return res


def compile_spec(path: str | Path, out_dir: str | Path = "build", controllers_dir: str | Path | None = "controllers",
                 log=lambda s: None, report: bool = True, physical_limit: bool = True,
                 executor=None) -> CompileResult:
    """Compile one spec: design, verify, and write ``out_dir/<stem>/`` and the lock certificate.

    ``report`` writes plots and HTML/Markdown; ``physical_limit`` adds the LP bound on
    settling to every step (neither changes the verdict). ``executor`` (see
    :mod:`synth.executor`) runs the Monte-Carlo verification of uncertainty sets.

    The lock certificate ``controllers_dir/<stem>.json`` is written only when the spec
    verified (or was diagnosed as its ``expect_infeasible`` says), so a failed compile
    never replaces the last good controller.

    Returns
    -------
    CompileResult
    """
    problem = load_problem(path)
    outcome = solve_problem(problem, log, physical_limit, executor)
    return write_compiled(path, problem, outcome, out_dir, controllers_dir, report)


def _other_designs(controllers_dir: Path, stem: str, plant: str) -> list:
    """Summaries of the committed certificates of other specs on the same plant (e.g. PID beside LQR)."""
    out = []
    for f in sorted(controllers_dir.glob("*.json")):
        if f.stem == stem:
            continue
        try:
            c = json.loads(f.read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError):
            continue
        if c.get("plant") == plant and "verification" in c:
            out.append({"spec": c.get("spec"), "family": c.get("controller", {}).get("type"), "passed": c.get("passed"),
                        **c["verification"].get("summary", {})})
    return out


def design_from_certificate(cert: dict, problem: DesignProblem | None = None) -> Design:
    """Rebuild the design a certificate holds.

    A linear controller comes back from its state-space realisation and C(z); a controller
    that runs an optimisation each sample (MPC) is rebuilt by its family from the certified
    parameters (horizon, weights, settings), which needs the ``problem``.
    """
    c = cert["controller"]
    if c["type"] == "mpc":
        from .families.mpc import mpc_design
        if problem is None:
            raise ValueError("an MPC certificate is rebuilt against its problem")
        return mpc_design(problem, problem.controller, int(c["horizon"]), float(c["q"]), float(c["rho"]),
                          float(c["sigma"]))
    s = c["state_space"]
    m = len(s["B"])
    D = s["D"]
    ss = StateSpace(np.asarray(s["A"], float).reshape(m, m), np.asarray(s["B"], float),
                    np.asarray(s["C"], float), float(D) if not isinstance(D, list) else np.asarray(D, float))
    return Design(c["type"], {k: v for k, v in c.items() if k not in ("state_space",)}, ss,
                  np.asarray(s["anti_windup"], float), np.asarray(c["num"], float), np.asarray(c["den"], float),
                  {}, cert.get("method", ""))


def verify_locked(spec_path: str | Path, controllers_dir: str | Path = "controllers") -> tuple[bool, list]:
    """Re-check the checked-in certificate of a spec against the current spec and plant.

    Returns
    -------
    ok : bool
    messages : list of str
        Why it failed (hash mismatch, requirement no longer met, values that moved).
    """
    spec_path = Path(spec_path)
    lock = Path(controllers_dir) / f"{spec_path.stem}.json"
    if not lock.is_file():
        return False, [f"no certificate {lock}: run 'synth compile {spec_path}' and commit it"]
    try:
        cert = json.loads(lock.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise SpecError(f"certificate is not valid JSON: {exc}", None) from None
    problem = load_problem(spec_path)
    msgs = []
    if cert.get("spec_sha256") != problem.spec_sha256:
        msgs.append(f"spec {spec_path} changed since {lock} was written (sha256 {problem.spec_sha256[:12]} != "
                    f"{str(cert.get('spec_sha256'))[:12]}): recompile")
    locked = {p.get("name"): p.get("sha256") for p in cert.get("plants", [])}
    locked.setdefault(cert.get("plant"), cert.get("plant_sha256"))
    for p in problem.plants or (problem.plant,):
        if locked.get(p.name) != p.sha256:
            msgs.append(f"plant {p.name} ({p.path}) changed since {lock} was written (or was not part of it): recompile")
    if msgs:
        return False, msgs
    diagnosis = diagnose_reachability(problem)
    design = design_from_certificate(cert, problem)
    ver = verify(problem, design)
    expected = set(problem.expect_infeasible)
    if expected:
        found = {d["requirement"] for d in diagnosis}
        if not expected <= found:
            msgs.append(f"spec expects {sorted(expected)} to be infeasible but the diagnosis found {sorted(found)}")
    else:
        for s, r in ver.failures():
            msgs.append(f"{s}: {r.name} = {r.value:.4g} {r.unit}, limit {r.limit:g}")
        msgs += [d["message"] for d in diagnosis]
    # the certificate's numbers must be the ones the checked-in controller produces now
    old = {(s["name"], r["name"], r.get("step")): r["value"] for s in cert["verification"]["scenarios"]
           for r in s["requirements"]}
    for s in ver.scenarios:
        for r in s.requirements:
            if r.advisory:
                continue  # wall-clock timings are re-measured, not reproduced
            v0 = old.get((s.name, r.name, r.step))
            if isinstance(v0, (int, float)) and math.isfinite(r.value) and not math.isclose(v0, r.value, rel_tol=1e-6, abs_tol=1e-9):
                msgs.append(f"{s.name}: {r.name} re-simulated as {r.value:.6g}, certificate says {v0:.6g}")
    if problem.uncertainty:
        old_u = {u["name"]: u for u in cert["verification"].get("uncertainty", [])}
        for rep in verify_uncertainty(problem, design):
            u0 = old_u.get(rep["name"])
            if u0 is None:
                msgs.append(f"uncertainty set {rep['name']} is not in the certificate: recompile")
                continue
            if u0["passed_members"] != rep["passed_members"] or u0["samples"] != rep["samples"]:
                msgs.append(f"uncertainty {rep['name']}: {rep['passed_members']}/{rep['samples']} members pass now, "
                            f"certificate says {u0['passed_members']}/{u0['samples']}")
            if not rep["passed"]:
                msgs.append(f"uncertainty {rep['name']}: pass-fraction lower bound {rep['fraction_lower_bound']:.4g} "
                            f"below {rep['requirement']['limit']:g}")
    return (not msgs), msgs


def sha256_file(path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()
