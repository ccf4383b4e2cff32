"""Exact closed-loop verification of a design against its spec.

Every requirement is checked by its definition, never by the optimiser's
surrogate: the loop is simulated with true saturation (and the design's
back-calculation), step metrics follow STEPSPECS, margins are taken over every
gain crossover up to Nyquist, zero steady-state error is the exact DC property
of the closed loop.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from ..analysis.loop import LoopAnalysis, analyze_loop
from ..analysis.peaks import LoopPeaks
from ..analysis.stepinfo import step_metrics
from ..families.base import Design
from ..jsonio import to_plain
from ..problem import DesignProblem
from ..requirements import SCENARIO, SSE_TOL_PCT, STEP, by_scope
from ..sim.closedloop import at_limit, closed_loop_matrices, simulate
from .amplitude import amplitude_scenarios

__all__ = ["RequirementResult", "ScenarioResult", "Verification", "verify", "simulate_scenario", "requirement_check",
           "passes_unexcused", "objective_value"]


@dataclass(frozen=True)
class RequirementResult:
    """One requirement: its limit, the value achieved, and the verdict."""

    name: str
    limit: float
    value: float
    passed: bool
    unit: str
    kind: str = "max"  # "max": value <= limit; "min": value >= limit
    step: int | None = None
    detail: str = ""
    plant: str | None = None  # the member plant a loop requirement was checked on (multi-plant specs)
    excused_by: str | None = None  # a proof of infeasibility that entails this failure (synth.diagnosis)

    @property
    def slack(self) -> float:
        """How far inside the limit the value is (negative: violated), in ``unit``."""
        if self.kind == "max":
            return self.limit - self.value
        return self.value - self.limit

    def to_dict(self) -> dict:
        d = {"name": self.name, "limit": _j(self.limit), "value": _j(self.value), "passed": self.passed,
             "unit": self.unit, "kind": self.kind, "slack": _j(self.slack)}
        if self.step is not None:
            d["step"] = self.step
        if self.detail:
            d["detail"] = self.detail
        if self.plant is not None:
            d["plant"] = self.plant
        if self.excused_by is not None:
            d["excused_by"] = self.excused_by
        return d


_j = to_plain  # one convention for non-finite numbers (synth.jsonio)


def _check(name, value, limit, unit, kind="max", step=None, detail="") -> RequirementResult:
    """One requirement's verdict; a NaN value (a diverged run) fails as worse than any limit."""
    if isinstance(value, float) and math.isnan(value):
        value = math.inf if kind == "max" else -math.inf  # a diverged run: worse than any limit
    ok = (value <= limit) if kind == "max" else (value >= limit)
    ok = bool(ok and not math.isnan(value))
    return RequirementResult(name, float(limit), float(value), ok, unit, kind, step, detail)


requirement_check = _check


@dataclass
class ScenarioResult:
    name: str
    plant: str
    t: np.ndarray
    r: np.ndarray
    y: np.ndarray
    u: np.ndarray
    u_cmd: np.ndarray
    metrics: dict
    requirements: list
    csv: str = ""
    timing: dict = field(default_factory=dict)  # machine-dependent wall-clock figures (build outputs only)

    @property
    def passed(self) -> bool:
        return all(r.passed for r in self.requirements)

    def to_dict(self) -> dict:
        return {"name": self.name, "plant": self.plant, "csv": self.csv, "metrics": self.metrics,
                "requirements": [r.to_dict() for r in self.requirements], "passed": self.passed}


@dataclass
class Verification:
    scenarios: list
    loop: LoopAnalysis
    frequency_requirements: list
    diagnosis: list = field(default_factory=list)
    members: list = field(default_factory=list)  # (plant name, Verification) per member of a multi-plant spec

    @property
    def passed(self) -> bool:
        return all(s.passed for s in self.scenarios) and all(r.passed for r in self.frequency_requirements)

    def failures(self) -> list:
        out = []
        for s in self.scenarios:
            out += [(s.name, r) for r in s.requirements if not r.passed]
        out += [("loop" if r.plant is None else f"loop@{r.plant}", r) for r in self.frequency_requirements
                if not r.passed]
        return out

    def unexcused_failures(self) -> list:
        """Failures that no proof of infeasibility entails: each one fails the spec, whatever it expects."""
        return [(s, r) for s, r in self.failures() if r.excused_by is None]

    def worst(self, name: str):
        """Largest value of requirement ``name`` over all scenarios and steps (None if never checked)."""
        vals = [r.value for s in self.scenarios for r in s.requirements if r.name == name]
        return max(vals) if vals else None

    def frequency_dict(self) -> dict:
        m = self.loop.margins
        d = m.to_dict()
        d["min_abs_phase_margin_deg"] = _j(m.min_abs_phase_margin_deg)
        d["sensitivity_disk_phase_margin_deg"] = _j(m.sensitivity_disk_phase_margin_deg)
        if self.loop.peaks is not None:  # Mt, the balanced disk margin, the noise gain: reported for every design
            d.update(self.loop.peaks.to_dict())
        d["closed_loop_poles"] = [[float(p.real), float(p.imag)] for p in self.loop.closed_loop_poles]
        # one definition of stability: the full closed-loop realisation (see closed_loop_stable)
        d["stable"] = next((r.passed for r in self.frequency_requirements if r.name == "closed_loop_stable"),
                           self.loop.stable)
        d["requirements"] = [r.to_dict() for r in self.frequency_requirements]
        if self.members:
            d["plants"] = [_member_frequency(name, v) for name, v in self.members]
        return d


def _member_frequency(name: str, v: "Verification") -> dict:
    m = v.loop.margins
    return {"plant": name, "min_abs_phase_margin_deg": _j(m.min_abs_phase_margin_deg),
            "gain_crossover_hz": m.gain_crossover_hz, "crossovers": m.to_dict().get("crossovers"),
            "stable": next((r.passed for r in v.frequency_requirements if r.name == "closed_loop_stable"), v.loop.stable),
            "passed": v.passed, **(v.loop.peaks.to_dict() if v.loop.peaks is not None else {})}


def peak_requirements(req, pk: LoopPeaks, stable: bool, out_unit: str) -> list:
    """The verdicts of ``complementary_peak_max``, ``disk_margin_min``, ``noise_gain_max`` and ``unmodelled_dynamics``.

    An unstable loop fails each with the worst value (inf, or -inf for the disk margin), as Ms does.
    ``unmodelled_dynamics`` holds when max |W T| < 1 (strict: robust stability for every |Delta| <= 1).
    """
    out = []
    if req.complementary_peak_max is not None:
        v = pk.complementary_peak if stable else math.inf
        out.append(RequirementResult("complementary_peak", req.complementary_peak_max, float(v),
                                     bool(stable and v <= req.complementary_peak_max), "", "max", None,
                                     f"max |L/(1+L)| over (0, Nyquist], at {pk.complementary_peak_hz:.4g} Hz"))
    if req.disk_margin_min is not None:
        v = pk.disk_margin_deg if stable else -math.inf
        lo, hi = pk.disk_margin_gain_db
        out.append(RequirementResult("disk_margin", req.disk_margin_min, float(v),
                                     bool(stable and v >= req.disk_margin_min), "deg", "min", None,
                                     f"balanced disk margin alpha = 1/max |(S - T)/2| = {pk.disk_margin_alpha:.4g} at "
                                     f"{pk.disk_margin_hz:.4g} Hz: phase 2 atan(alpha/2), gain [{lo:.3g}, {hi:.3g}] dB"))
    if req.noise_gain_max is not None:
        v = pk.noise_gain if stable else math.inf
        out.append(RequirementResult("noise_gain", req.noise_gain_max, float(v),
                                     bool(stable and v <= req.noise_gain_max), f"V/{out_unit}", "max", None,
                                     f"max |C/(1+L)| over (0, Nyquist], at {pk.noise_gain_hz:.4g} Hz"))
    if req.unmodelled_dynamics is not None:
        v = pk.unmodelled_peak if stable else math.inf
        w = pk.unmodelled_weight
        out.append(RequirementResult("unmodelled_dynamics", 1.0, float(v), bool(stable and v < 1.0), "", "max", None,
                                     f"max |W T| < 1, at {pk.unmodelled_peak_hz:.4g} Hz; |W| {w['in_band_pct']:g} % up "
                                     f"to {w['band_top_hz']:g} Hz, {w['beyond_pct']:g} % from {w['from']:g} x that"))
    return out


_SCENARIO_DETAIL = {"tracking_error": "max |r - y| from the first reference event",
                    "commanded_voltage": "largest |commanded| voltage, before the saturation",
                    "saturated_time": "time with the applied voltage at a limit",
                    "input_noise_rms": "noise_std x ||C S||_2: rms controller output from the sensor noise, linear loop",
                    "peak_error": "max |r - y| after a load event, to the next event (worst event)",
                    "iae": "integral of |r - y| dt after a load event, to the next event (worst event)",
                    "recovery_time": "from a load event until |r - y| stays within recovery_band (worst event)"}


def passes_unexcused(problem: DesignProblem, ver: Verification) -> bool:
    """Every requirement holds except those ``problem.excused`` lists (entailed by a proof of infeasibility)."""
    for s in ver.scenarios:
        base = s.name.split("@")[0]
        for r in s.requirements:
            if not r.passed and (base, s.plant, r.step, r.name) not in problem.excused:
                return False
    return all(r.passed for r in ver.frequency_requirements)


def objective_value(problem: DesignProblem, ver: Verification) -> float:
    """The spec's objective, evaluated on a verified design by the definitions the engine minimises.

    ``fastest_settling``: the worst settling time (s) over every step that no proof excuses (the amplitude
    checks' steps included: they are requirements like the others);
    ``effort``: the largest applied |u| (V); ``iae``, ``itae``, ``ise``: the integral of |e|,
    t |e| or e^2 from each scenario's first reference event, summed over scenarios (the
    engine's ``_accumulate``). A run that diverged gives ``inf``.
    """
    if problem.objective == "fastest_settling":
        vals = [r.value for s in ver.scenarios for r in s.requirements
                if r.name == "settling_time" and r.excused_by is None]
        if not vals:
            vals = [st["settling_time_s"] for s in ver.scenarios for st in s.metrics["steps"]]
            vals = [math.inf if isinstance(v, str) else float(v) for v in vals]
        return float(max(vals)) if vals else math.nan
    if problem.objective == "effort":  # the spec's own scenarios (the amplitude checks are scaled copies of one)
        return float(max(np.max(np.abs(s.u)) for s in ver.scenarios if "amplitude" not in s.metrics))
    if problem.objective == "load_iae":  # the worst IAE after a load event (synth.analysis.load)
        return float(max(s.metrics["load_iae"] for s in ver.scenarios if "load_iae" in s.metrics))
    spec_of = {sc.name: sc for sc in problem.scenarios}
    total = 0.0
    for s in ver.scenarios:
        sc = spec_of.get(s.name.split("@")[0])
        if sc is None:  # an amplitude check: the integral objectives are the spec's own scenarios'
            continue
        first = int(np.searchsorted(s.t, min(ev.at_s for ev in sc.events) - 1e-9))
        e = s.r[first:] - s.y[first:]
        tt = s.t[first:] - s.t[first]
        if problem.objective == "itae":
            v = np.sum(tt * np.abs(e)) * problem.Ts
        elif problem.objective == "iae":
            v = np.sum(np.abs(e)) * problem.Ts
        else:  # ise
            v = np.sum(e * e) * problem.Ts
        total += float(v) if np.isfinite(v) else math.inf
    return total


def simulate_scenario(problem: DesignProblem, design: Design, sc, timed: bool = True):
    """Run one scenario of ``problem`` with ``design`` (true saturation, noise, disturbance).

    ``timed`` False lets a sample-by-sample law run its compiled loop (no per-sample times:
    :func:`synth.sim.runner.simulate_runner`).
    """
    if design.runner is not None:
        from ..sim.runner import simulate_runner
        return simulate_runner(problem.plant_ss(), design.runner, sc.t, sc.r, u_limits=(problem.u_min, problem.u_max),
                               disturbance=sc.disturbance, noise=sc.noise, load=sc.load, timed=timed)
    return simulate(problem.plant_ss(), design.controller, sc.t, sc.r, u_limits=(problem.u_min, problem.u_max),
                    disturbance=sc.disturbance, noise=sc.noise, anti_windup=design.anti_windup, load=sc.load)


def rig_metrics(problem: DesignProblem, design: Design, sc, y) -> dict:
    """A scenario's sensor-noise voltage (when required) and load metrics (when it has load events).

    ``input_noise_rms_V``: noise_std x ||C S||_2 of the linear loop (for an MPC its unconstrained
    law); ``loads``: per load event its peak error, IAE and recovery time, and the worst of each
    (``load_peak_error``, ``load_iae``, ``load_recovery_time_s``) over the noise-free output ``y``.
    """
    from ..analysis.load import load_metrics
    from ..analysis.noise import noise_to_input_h2
    out = {}
    rq = sc.requirements
    if rq.input_noise_rms_max is not None:
        out["input_noise_rms_V"] = float(sc.noise_std * noise_to_input_h2(problem.plant_ss(), design.controller))
    if sc.load_events:
        wins = sc.load_windows
        lm = load_metrics(sc.t, sc.r, y, wins, problem.Ts, rq.recovery_band)
        out["loads"] = [{"at_s": w.at_s, "value_V": w.value, "from_s": float(sc.t[min(w.k0, sc.t.size - 1)]),
                         "window_s": float((w.k1 - w.k0) * problem.Ts), "peak_error": _j(float(lm["peak_error"][0, j])),
                         "iae": _j(float(lm["iae"][0, j])),
                         **({"recovery_time_s": _j(float(lm["recovery_time_s"][0, j]))}
                            if rq.recovery_band is not None else {})}
                        for j, w in enumerate(wins)]
        out["load_peak_error"] = float(np.max(lm["peak_error"]))
        out["load_iae"] = float(np.max(lm["iae"]))
        if rq.recovery_band is not None:
            out["load_recovery_time_s"] = float(np.max(lm["recovery_time_s"]))
    return out


def verify(problem: DesignProblem, design: Design, *, timed: bool = True) -> Verification:
    """Check ``design`` against every requirement of ``problem`` by its exact definition.

    On a multi-plant problem every member is verified on its own and the results are
    merged: scenario names get ``@<plant>``, loop requirements carry the plant, the
    verdict is the conjunction, and ``loop`` is the nominal plant's analysis.

    ``timed`` False: a sample-by-sample law (an MPC) runs its compiled loop, the same law to
    rounding (:mod:`synth.families.mpc_loop`), and its scenarios carry no step times (``timing``
    empty): the Monte-Carlo members' verification, where nothing reads them.

    Returns
    -------
    Verification
        Per-scenario trajectories, metrics and requirement verdicts, and the loop analysis.
    """
    if not problem.multi_plant:
        return _verify_one(problem, design, timed)
    parts = [(p.name, _verify_one(problem.with_plant(p), design, timed)) for p in problem.members]
    scenarios, freq = [], []
    for name, v in parts:
        for s in v.scenarios:
            s.name = f"{s.name}@{name}"
            scenarios.append(s)
        freq += [replace(r, plant=name, detail=f"{name}: {r.detail}") for r in v.frequency_requirements]
    return Verification(scenarios, parts[0][1].loop, freq, members=parts)


def _verify_one(problem: DesignProblem, design: Design, timed: bool = True) -> Verification:
    plant = problem.plant
    unit = plant.output_unit
    loop = analyze_loop(plant.num, plant.den, design.num, design.den, plant.Ts, plant.band_hz,
                        settling_band_pct=problem.requirements.settling_band,
                        unmodelled=problem.requirements.unmodelled_dynamics)
    req = problem.requirements
    freq = []
    # internal stability from the full closed-loop realisation (observer and hidden modes included)
    Acl, Bcl, Cy, Dyr, _, _ = closed_loop_matrices(problem.plant_ss(), design.controller)
    eig = np.linalg.eigvals(Acl) if Acl.size else np.zeros(0)
    pmax = float(np.max(np.abs(eig))) if eig.size else 0.0
    stable = pmax < 1.0
    freq.append(RequirementResult("closed_loop_stable", 1.0, pmax, bool(stable), "max |pole|", "max", None,
                                  "all closed-loop poles (plant and controller states) strictly inside the unit circle"))
    if req.phase_margin_min is not None:
        m = loop.margins
        v = m.min_abs_phase_margin_deg
        where = ", ".join(f"{c.hz:.4g} Hz: {c.phase_margin_deg:.1f} deg{' (outside band)' if c.in_band is False else ''}"
                          for c in m.crossovers) or "no gain crossover"
        ok = stable and v >= req.phase_margin_min
        freq.append(RequirementResult("phase_margin", req.phase_margin_min, float(v), bool(ok), "deg", "min", None,
                                      f"smallest |PM| over every crossover ({where})"))
    if req.gain_margin_min is not None:
        gm = loop.margins.gain_margin_db
        v = abs(gm) if gm is not None else math.inf
        freq.append(RequirementResult("gain_margin", req.gain_margin_min, float(v), bool(stable and v >= req.gain_margin_min),
                                      "dB", "min", None, "smallest |GM| over every phase crossover"))
    if req.peak_sensitivity_max is not None:
        ms = loop.margins.peak_sensitivity if stable else math.inf
        freq.append(RequirementResult("peak_sensitivity", req.peak_sensitivity_max, float(ms),
                                      bool(stable and ms <= req.peak_sensitivity_max), "", "max", None,
                                      f"max |1/(1+L)| over (0, Nyquist], at {loop.margins.peak_sensitivity_hz:.4g} Hz"))
    if req.crossover_max is not None:
        top = loop.margins.loop_gain_top_hz
        freq.append(RequirementResult("crossover", req.crossover_max, float(top), bool(top <= req.crossover_max), "Hz",
                                      "max", None, "highest frequency at which |L| >= 1 (last gain crossover)"))
    freq += peak_requirements(req, loop.peaks, stable, unit)
    if req.zero_steady_state_error:
        if stable:
            T1 = float((Cy @ np.linalg.solve(np.eye(Acl.shape[0]) - Acl, Bcl)).item() + Dyr)
            sse = abs(1.0 - T1) * 100.0
        else:
            sse = math.inf
        freq.append(RequirementResult("zero_steady_state_error", SSE_TOL_PCT, sse, bool(stable and sse <= SSE_TOL_PCT),
                                      "%", "max", None,
                                      "|1 - T(1)| of the closed loop from r to y (zero up to rounding: 1e-6 %)"))
    results = []
    # the spec's scenarios, then the amplitude checks of the design (synth.amplitude): judged the same way
    for sc in tuple(problem.scenarios) + tuple(amplitude_scenarios(problem, design)):
        tr = simulate_scenario(problem, design, sc, timed)
        timing = {}
        rq = sc.requirements
        reqs = []
        # the applied voltage is information, not a requirement: true saturation keeps it inside the limits
        sat = at_limit(tr.u, problem.u_min, problem.u_max)
        metrics = {"steps": [], "u_max_V": float(np.max(tr.u)), "u_min_V": float(np.min(tr.u)),
                   "u_cmd_peak_V": float(np.max(np.abs(tr.u_cmd))),
                   "saturated_fraction": float(np.mean(sat)), "saturated_time_s": float(np.sum(sat)) * problem.Ts}
        if sc.amplitude is not None:
            metrics["amplitude"] = dict(sc.amplitude)
        first = int(np.searchsorted(sc.t, min(ev.at_s for ev in sc.events) - 1e-9))
        err = sc.r[first:] - tr.y[first:]
        metrics["tracking_error_max"] = float(np.max(np.abs(err)))
        metrics["tracking_error_mean"] = float(np.mean(err))
        metrics["tracking_error_rms"] = float(np.sqrt(np.mean(err ** 2)))
        if rq.step_metrics:
            for w in sc.windows:
                # include the sample before the step (at the old level), so a response that is
                # past 10 % at the step sample (direct feedthrough) still has its crossing interpolated
                ka = w.k0 - 1 if w.k0 > 0 else w.k0
                tt = sc.t[ka:w.k1] - sc.t[w.k0]
                yy = tr.y[ka:w.k1] - w.start
                if len(tt) < 2:
                    continue
                sm = step_metrics(tt, yy, yss=w.size, band_pct=rq.settling_band, target=w.size)
                md = {"step": w.index, "at_s": float(sc.t[w.k0]), "from": w.start, "to": w.value,
                      "overshoot_pct": sm.overshoot_pct, "rise_time_s": _j(sm.rise_time_s),
                      "settling_time_s": _j(sm.settling_time_s), "peak_time_s": sm.peak_time_s,
                      "undershoot_pct": sm.undershoot_pct, "final_value": sm.final_value + w.start,
                      "steady_state_error_pct": sm.steady_state_error_pct, "window_s": float(tt[-1])}
                metrics["steps"].append(md)
                lbl = f"step {w.index}: {w.start:g} -> {w.value:g} {unit} at {sc.t[w.k0]:g} s"
                for req in by_scope(STEP):
                    lim = getattr(rq, req.field)
                    if lim is not None:
                        det = f"{lbl}; {rq.settling_band:g} % band" if req.name == "settling_time" else lbl
                        reqs.append(_check(req.name, float(getattr(sm, req.metric)), lim, req.unit, req.kind,
                                           step=w.index, detail=det))
        metrics.update(rig_metrics(problem, design, sc, tr.y))
        for req in by_scope(SCENARIO):
            lim = getattr(rq, req.field) if req.field else None
            if lim is not None:
                reqs.append(_check(req.name, metrics[req.metric], lim, req.unit.replace("output", unit),
                                   req.kind, detail=_SCENARIO_DETAIL[req.name]))
        if design.runner is not None and hasattr(design.runner, "stats"):
            st = design.runner.stats
            metrics["qp_solves"] = st.osqp_calls
            metrics["qp_iterations_max"] = st.osqp_iters_max
            metrics["qp_failures"] = st.failures
            metrics["qp_fallback_samples"] = list(st.fallback_samples)
            reqs.append(_check("qp_failures", float(st.failures), 0.0, "count",
                               detail="QP solves that did not return 'solved' (the shifted previous plan was applied)"))
            # wall-clock per-sample times depend on the machine: reported beside the certificate, never in it
            ms = np.asarray(st.times_s) * 1e3
            budget = design.parameters.get("solve_time_budget_ms")
            if ms.size:  # none from a compiled run (timed False)
                timing = {"controller_step_ms_max": float(ms.max()),
                          "controller_step_ms_p99": float(np.percentile(ms, 99)),
                          "controller_step_ms_median": float(np.median(ms)), "solve_time_budget_ms": budget,
                          "p99_within_budget": None if budget is None else bool(np.percentile(ms, 99) <= budget)}
        results.append(ScenarioResult(sc.name, plant.name, sc.t, sc.r, tr.y, tr.u, tr.u_cmd, metrics, reqs,
                                      timing=timing))
    return Verification(results, loop, freq)
