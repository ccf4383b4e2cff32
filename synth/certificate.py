"""The certificate: built from a design and its verification, written as JSON, read back into a design.

``certificate`` assembles the dict that ``controller.json`` holds (spec and plant hashes, the
controller as C(z) and a realisation, every requirement's limit, value and verdict, margins,
the solver's report, proofs and diagnoses); ``lock_certificate`` drops what depends on the
machine (timings) or on other specs, which is what ``controllers/<spec>.json`` holds;
``design_from_certificate`` rebuilds the controller a certificate describes.
"""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from .version import __version__
from .errors import InputError
from .families import controller_entry, design_from_entry
from .families.base import Design
from .problem import DesignProblem
from .verify.verifier import Verification

__all__ = ["certificate", "lock_certificate", "design_from_certificate", "controller_entry", "summary_of",
           "trajectories_of", "BUILD_ONLY", "CERTIFICATE_FORMAT", "box_messages", "numerical_versions", "Certificate", "validate_certificate", "read_certificate"]

# in build/<spec>/controller.json, never in the lock certificate: they depend on the machine or on this run
BUILD_ONLY = ("timing", "other_designs", "price_of_robustness", "versions", "lock")
# what a certificate holds; raised when a version derives more from a design (a new field, a renamed one): a
# committed lock of an older format then keeps its design and gets its derived sections anew (synth.lock)
CERTIFICATE_FORMAT = 2
NUMERICAL_PACKAGES = ("numpy", "scipy", "control", "osqp", "cvxpy", "casadi", "numba", "llvmlite", "highspy",
                      "clarabel", "matplotlib")


def numerical_versions() -> dict:
    """The installed versions of Python and of the numerical packages a certificate's numbers depend on."""
    import platform
    from importlib.metadata import PackageNotFoundError, version
    out = {"python": platform.python_version(), "machine": platform.machine()}
    for name in NUMERICAL_PACKAGES:
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = None
    return out


def _worst_phase_margin(ver: Verification):
    """Smallest |PM| over every crossover of every member plant (the nominal loop's when there is one plant)."""
    loops = [v.loop for _, v in ver.members] or [ver.loop]
    vals = [lp.margins.min_abs_phase_margin_deg for lp in loops if lp.margins.crossovers]
    return min(vals) if vals else None


def _worst_step(ver: Verification, name: str, metric: str):
    """The worst value of a step requirement; with no such requirement, the worst of the metric over every step
    (a number is always computed, whatever the spec asks for)."""
    v = ver.worst(name)
    if v is not None:
        return v
    vals = [st[metric] for s in ver.scenarios for st in s.metrics.get("steps", [])]
    vals = [math.inf if v == "inf" else math.nan if v == "nan" else float(v) for v in vals]
    return max(vals) if vals else None


def summary_of(ver: Verification) -> dict:
    return {"passed": ver.passed,
            "settling_time_s_worst": _worst_step(ver, "settling_time", "settling_time_s"),
            "overshoot_pct_worst": _worst_step(ver, "overshoot", "overshoot_pct"),
            "rise_time_s_worst": _worst_step(ver, "rise_time", "rise_time_s"),
            "phase_margin_deg_worst": _worst_phase_margin(ver),
            "gain_crossover_hz": ver.loop.margins.gain_crossover_hz,
            "u_peak_V": max(max(abs(s.metrics["u_max_V"]), abs(s.metrics["u_min_V"])) for s in ver.scenarios)}


def box_messages(cert: dict) -> list:
    """One console line per search-box bound the certificate's design lies on (``solver.box.bounds_hit``)."""
    box = (cert.get("solver") or {}).get("box") or {}
    return [f"the design lies on the {h['side']} bound of {h['coordinate']} ({h['bound']:.6g}): {h['note']}"
            for h in box.get("bounds_hit", [])]


def lock_certificate(cert: dict) -> dict:
    """The lock certificate: the certificate without machine-dependent fields (timings) or other specs' results."""
    return {k: v for k, v in cert.items() if k not in BUILD_ONLY}


def certificate(problem: DesignProblem, design: Design | None, ver: Verification | None, history, diagnosis,
                reference=None) -> dict:
    """The certificate (controller.json) as a plain dict (verdict fields are set by :func:`solve_problem`)."""
    plant = problem.plant
    cert = {
        "synth_version": __version__,
        "certificate_format": CERTIFICATE_FORMAT,
        "spec": problem.spec_path,
        "spec_sha256": problem.spec_sha256,
        "plant": plant.name,
        "plant_file": plant.path,
        "plant_sha256": plant.sha256,
        "plant_form_used": plant.form_used,
        "verdict": None,
        "passed": None,
        "expected_infeasible_ok": None,
        "plants": _plant_table(problem),
        "expect_infeasible": sorted(problem.expect_infeasible),
        "diagnosis": diagnosis,
        "actuator": {"min_V": problem.u_min, "max_V": problem.u_max},
        "objective": problem.objective,
    }
    odd = [p for p in (problem.plants or (plant,)) if p.open_loop != "stable"]
    if odd:
        # what is proven for a loop around an integrating or unstable plant, and what is not
        cert["stability_scope"] = (
            f"{', '.join(f'{p.name} is open-loop {p.open_loop}' for p in odd)}: proven are the linear closed loop's "
            "poles (closed_loop_stable) and the verified scenarios with the voltage limits as simulated; while the "
            "voltage is saturated the loop is open, so an unstable plant is stabilised only locally (from states "
            "like those of the scenarios) and no claim is made beyond them")
    if problem.unit_assumption is not None:
        cert["output_unit_assumption"] = problem.unit_assumption
    if problem.computation_delay_samples:
        # the spec's computation delay: already in every plant's model as input dead time (plants[].den)
        cert["computation_delay_samples"] = problem.computation_delay_samples
    timing = {}
    if design is not None:
        cert["controller"] = controller_entry(problem, design)
        cert["method"] = design.method
    if ver is not None:
        cert["verification"] = {"scenarios": [s.to_dict() for s in ver.scenarios], "frequency": ver.frequency_dict(),
                                "summary": summary_of(ver)}
        timing["scenarios"] = {s.name: s.timing for s in ver.scenarios if s.timing}
    if design is not None:
        solver = {k: v for k, v in design.solver.items() if k != "wall_s"}
        solver["rounds"] = [{k: v for k, v in h.items() if k != "wall_s"} for h in history]
        cert["solver"] = solver
        timing["solve_rounds_s"] = [h.get("wall_s") for h in history]
        timing["solve_s"] = float(sum((h.get("wall_s") or 0.0) for h in history))
    if reference is not None:
        ref_cfg, rdesign, rver = reference
        cert["comparison"] = _comparison(problem, design, ver, ref_cfg, rdesign, rver)
    cert["timing"] = timing
    return cert


def _plant_table(problem: DesignProblem) -> list:
    """Every plant the design was verified on, with its discrete model (members of sampled sets included)."""
    rows = []
    named = problem.plants or (problem.plant,)
    for i, p in enumerate(named):
        row = {"name": p.name, "role": "nominal" if i == 0 else "named", "file": p.path, "sha256": p.sha256,
               "form_used": p.form_used, "num": [float(v) for v in p.num], "den": [float(v) for v in p.den]}
        if p.open_loop != "stable":
            row["open_loop"] = p.open_loop
        if p.input_delay_samples:
            row["input_delay_samples"] = p.input_delay_samples  # included in num/den as z^-N
        if p.output_unit_assumed:
            row["output_unit_assumed"] = True
        rows.append(row)
    for p in problem.design_members:
        rows.append({"name": p.name, "role": "design_sample", "num": [float(v) for v in p.num],
                     "den": [float(v) for v in p.den]})
    return rows


def _comparison(problem, design, ver, ref_cfg, rdesign, rver) -> dict:
    ours = summary_of(ver) if ver is not None else None
    theirs = summary_of(rver)
    table = []
    for key, unit in (("settling_time_s_worst", "s"), ("overshoot_pct_worst", "%"), ("rise_time_s_worst", "s"),
                      ("phase_margin_deg_worst", "deg"), ("u_peak_V", "V")):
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


def trajectories_of(ver: Verification) -> list:
    """The sampled signals of every scenario, as the CSV columns (t, r, y, u, u_cmd)."""
    return [{"t": s.t, "r": s.r, "y": s.y, "u": s.u, "u_cmd": s.u_cmd} for s in ver.scenarios]


def design_from_certificate(cert: dict, problem: DesignProblem | None = None) -> Design:
    """Rebuild the design a certificate holds (see :func:`synth.families.design_from_entry`)."""
    return design_from_entry(cert["controller"], problem, cert.get("method", ""))


# ---------------------------------------------------------------------------------------------------
# The certificate's typed model: what every controller.json holds (JSON Schema: `synth schema --certificate`).
# Family-specific parameters, solver reports and diagnoses stay open dicts; the contract fields are typed.
# ---------------------------------------------------------------------------------------------------
Real = float | Literal["inf", "-inf", "nan"]  # non-finite numbers are these strings (strict JSON)


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)


class _Open(BaseModel):
    model_config = ConfigDict(extra="allow", strict=True)


class PlantRow(_Model):
    """One plant the design was verified on: named plants with their file and hash, design members."""

    name: str
    role: Literal["nominal", "named", "design_sample"]
    file: str | None = None
    sha256: str | None = None
    form_used: str | None = None
    num: list[float]
    den: list[float]
    open_loop: Literal["integrating", "unstable"] | None = None
    input_delay_samples: int | None = Field(default=None, ge=1)
    output_unit_assumed: bool | None = None


class Actuator(_Model):
    min_V: float
    max_V: float


class Realisation(_Model):
    """x+ = A x + B e + anti_windup (u - u_cmd), u_cmd = C x + D e (e = r - y_m, or [r, y_m] for two inputs)."""

    A: list[list[float]]
    B: list[float] | list[list[float]]
    C: list[float]
    D: float | list[float]
    anti_windup: list[float]
    inputs: str
    note: str


class ControllerEntry(_Open):
    """The controller: C(z) of the feedback path, the realisation, and the family's parameters (open)."""

    type: str
    Ts: float = Field(gt=0, description="s")
    num: list[float]
    den: list[float]
    num_den: str
    state_space: Realisation


class RequirementEntry(_Model):
    """One requirement instance: limit, value, slack and verdict (``excused_by`` names the proof that entails it)."""

    name: str
    limit: Real
    value: Real | None
    passed: bool
    unit: str
    kind: Literal["max", "min"]
    slack: Real | None
    step: int | None = None
    plant: str | None = None
    detail: str = ""
    excused_by: str | None = None


class ScenarioEntry(_Model):
    name: str
    plant: str
    csv: str
    metrics: dict[str, Any]
    requirements: list[RequirementEntry]
    passed: bool


class Summary(_Model):
    passed: bool
    settling_time_s_worst: Real | None
    overshoot_pct_worst: Real | None
    rise_time_s_worst: Real | None
    phase_margin_deg_worst: Real | None
    gain_crossover_hz: Real | None
    u_peak_V: Real
    settling_multiple_worst: Real | None = None


class Frequency(_Open):
    requirements: list[RequirementEntry]
    stable: bool
    crossovers: list[dict[str, Any]]


class VerificationEntry(_Model):
    scenarios: list[ScenarioEntry]
    frequency: Frequency
    summary: Summary
    physical_limit: dict[str, Any] | None = None
    proofs: list[str] = []
    uncertainty: list[dict[str, Any]] = []


class Certificate(_Model):
    """A synth certificate (``build/<spec>/controller.json``; the lock in ``controllers/`` omits BUILD_ONLY)."""

    synth_version: str
    certificate_format: int = Field(default=1, ge=1)  # absent in the certificates written before it was recorded
    spec: str
    spec_sha256: str
    plant: str
    plant_file: str
    plant_sha256: str
    plant_form_used: str
    verdict: Literal["pass", "fail", "infeasible_as_expected"]
    passed: bool
    expected_infeasible_ok: bool | None
    plants: list[PlantRow]
    expect_infeasible: list[str]
    diagnosis: list[dict[str, Any]]
    actuator: Actuator
    objective: str
    stability_scope: str | None = None
    output_unit_assumption: dict[str, Any] | None = None
    computation_delay_samples: int | None = Field(default=None, ge=1, description="samples from measuring y_k to "
                                                  "applying u_k, included in every plant's num/den as z^-N")
    controller: ControllerEntry | None = None
    method: str | None = None
    verification: VerificationEntry | None = None
    solver: dict[str, Any] | None = None
    comparison: dict[str, Any] | None = None
    timing: dict[str, Any] | None = None
    other_designs: list[dict[str, Any]] | None = None
    price_of_robustness: dict[str, Any] | None = None
    versions: dict[str, Any] | None = None
    lock: dict[str, Any] | None = None


def validate_certificate(cert: dict, where: str = "certificate") -> Certificate:
    """The certificate as its typed model; an :class:`~synth.errors.InputError` naming the first field that does not fit."""
    try:
        return Certificate.model_validate(cert)
    except ValidationError as exc:
        e = exc.errors()[0]
        loc = ".".join(str(x) for x in e["loc"])
        raise InputError(f"{where}: not a synth certificate: {loc}: {e['msg']} ({len(exc.errors())} problem(s))") from None


def read_certificate(path: str | Path) -> dict:
    """Read and check a certificate file (strict JSON, the certificate model); returns the plain dict."""
    path = Path(path)
    try:
        cert = json.loads(path.read_text(encoding="utf-8"),
                          parse_constant=lambda tok: (_ for _ in ()).throw(ValueError(f"bare {tok} is not JSON")))
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise InputError(f"{path}: cannot read the certificate: {exc}") from None
    if not isinstance(cert, dict):
        raise InputError(f"{path}: not a synth certificate (expected a JSON object)")
    validate_certificate(cert, str(path))
    return cert
