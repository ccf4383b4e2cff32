"""The amplitude checks of a certificate, re-derived without synth: the linear step and a ladder of step sizes.

Part of the independent checker (``checker.py``, which loads this file by path and sets ``_CHECKER``):
it shares no code with ``synth``. From the README's definitions:

* a spec's ``amplitude_checks`` (default on, ``multiples`` [1.2, 2, 4]; ``check: false`` only with a
  ``reason``) asks for the *source* scenario's step requirements again at other step sizes. The source
  is the scenario with the largest |step| over all its steps, among those whose steps are judged by a
  step requirement (overshoot, undershoot, rise or settling time; ``step_metrics`` on); the first such
  scenario in spec order on a tie. There is none (no ladder) when no scenario qualifies, when the checks
  are off, or when the actuator range does not hold 0 V strictly inside (no unsaturated step around a
  level then);
* linear range s_lin: the largest s > 0 with u_min <= s u_cmd_k <= u_max over the *linear run*, the
  design's linear law (PID/LQR: its realisation; MPC: the QP's unconstrained law) without any limit,
  on the source's reference and output disturbance, no noise, no load; inf when the voltage stays 0,
  0 when a sample is not finite (a diverging loop) or the range excludes the sign a sample needs;
* reach scale s_reach: the largest s at which every level s (r_k - d_k) of the source needs at most 95 %
  of the voltage range in steady state, on the plant's DC gain K (levels within K (centre +/- 0.95 half
  range)); inf for an integrating plant (K infinite) or K = 0;
* rungs ``<source>~linear`` (multiple 1) and ``<source>~<c:g>x-linear`` per multiple c, at
  scale min(c s_lin, 1, s_reach), a scale <= 0 (or nan) becoming 1: the source's r, d, events and step
  windows (their levels) scaled, no noise, no load, the true voltage limits and the design's own law;
  judged on the source's step requirements alone (its scenario block's overrides and settling band
  included), with the step metrics of the checker's own definitions. Multi-plant certificates have
  them per member (``<rung>@<plant>``), each member's s_lin and s_reach its own.

The rungs become :class:`ScenarioSpec` objects of the checker, so every number of theirs (metrics,
requirements, verdicts; an MPC's replay of synth's trajectory through the checker's law) is compared by
the checker's scenario code at its tolerances. Their ``metrics.amplitude`` block (source, multiple,
scale, linear_range_scale, reach_scale) is compared here at the checker's RTOL/ATOL: s_lin is a ratio
of the limit to one sample of a linear run (rounding ~1e-13 relative), s_reach a ratio of a limit to a
profile level, so any faithful certificate agrees to far better than that.
"""
from __future__ import annotations

import math
import re

import numpy as np

__all__ = ["DEFAULT_MULTIPLES", "REACH_FRACTION", "STEP_LIMITS", "read", "derived_name", "choose_source",
           "linear_range_scale", "reach_scale", "rung_scale", "rungs", "what", "check_meta", "spec_entries",
           "unexpected"]

DEFAULT_MULTIPLES = (1.2, 2.0, 4.0)
REACH_FRACTION = 0.95
STEP_LIMITS = ("overshoot_max", "undershoot_max", "rise_time_max", "settling_time_max")
SPEC_KEYS = ("check", "reason", "multiples")
# a rung's name: <source>~linear or <source>~<c>x-linear, then @<plant> on a multi-plant certificate
_RUNG = re.compile(r"~(?:linear|[0-9.eE+-]+x-linear)(?:@|$)")

_CHECKER = None  # the checker module: checker.py loads this one by path and sets it (its loop, metrics, YAML)


def _ck():
    return _CHECKER


# ------------------------------------------------------------------------------------------------
# the spec's ladder
# ------------------------------------------------------------------------------------------------
def derived_name(source: str, multiple) -> str:
    """A rung's scenario name.

    Parameters
    ----------
    source : str
        The source scenario's name.
    multiple : float or None
        The rung's multiple of the linear range; None for the linear rung.

    Returns
    -------
    str
        ``<source>~linear`` or ``<source>~<multiple:g>x-linear``.
    """
    return f"{source}~linear" if multiple is None else f"{source}~{multiple:g}x-linear"


def choose_source(scenarios) -> str | None:
    """The source scenario of the ladder.

    Parameters
    ----------
    scenarios : list of ScenarioSpec
        The spec's scenarios in spec order (limits resolved, steps cut at load events).

    Returns
    -------
    str or None
        The name of the scenario with the largest |step| among those whose steps are judged by a step
        requirement (the first in spec order on a tie); None when no scenario qualifies.
    """
    best, size = None, 0.0
    for sc in scenarios:
        if not (sc.step_metrics and any(sc.limits.get(k) is not None for k in STEP_LIMITS)):
            continue
        for w in sc.windows:
            if abs(w.value - w.start) > size:
                best, size = sc.name, abs(w.value - w.start)
    return best


def read(cx, spec, spec_file) -> None:
    """Read the spec's ``amplitude_checks`` and choose the source.

    Parameters
    ----------
    cx : checker context
        Receives a problem for an entry the checker cannot read or verify.
    spec : SpecData
        The spec as the checker read it; gets ``amplitude`` ({"source", "multiples"} or None: no ladder) and
        ``amplitude_why`` (why there is none, for the messages).
    spec_file : Path
        The spec file.
    """
    doc = _ck().load_yaml(spec_file) or {}
    amp = doc.get("amplitude_checks")
    amp = {} if amp is None else amp
    spec.amplitude, spec.amplitude_why = None, ""
    if not isinstance(amp, dict):
        cx.problem("spec", f"amplitude_checks is {amp!r}, not a mapping (check, reason, multiples)")
        return
    for k in sorted(set(amp) - set(SPEC_KEYS)):
        cx.problem("spec", f"amplitude_checks.{k} is unknown to the checker (cannot verify it)")
    check = amp.get("check", True)
    if not isinstance(check, bool):
        cx.problem("spec", f"amplitude_checks.check is {check!r}, not true/false")
    try:
        multiples = tuple(float(m) for m in amp.get("multiples", DEFAULT_MULTIPLES))
    except (TypeError, ValueError):
        cx.problem("spec", f"amplitude_checks.multiples {amp.get('multiples')!r} are not numbers")
        return
    if not multiples or any(not m > 1 for m in multiples) or sorted(set(multiples)) != list(multiples):
        cx.problem("spec", f"amplitude_checks.multiples {list(multiples)} are not distinct ascending numbers above 1")
    if check is False:
        if not amp.get("reason"):
            cx.problem("spec", "amplitude_checks are off without a reason")
        spec.amplitude_why = f"amplitude_checks.check is false ({amp.get('reason')!r})"
        return
    if not spec.u_min < 0.0 < spec.u_max:
        spec.amplitude_why = f"the actuator range [{spec.u_min:g}, {spec.u_max:g}] V does not hold 0 V inside"
        return
    source = choose_source(spec.scenarios)
    if source is None:
        spec.amplitude_why = "no scenario's steps are judged by a step requirement"
        return
    spec.amplitude = {"source": source, "multiples": multiples}


# ------------------------------------------------------------------------------------------------
# scales
# ------------------------------------------------------------------------------------------------
def linear_range_scale(u_cmd, u_min: float, u_max: float) -> float:
    """The design's linear range.

    Parameters
    ----------
    u_cmd : sequence of float
        Commanded voltage of the linear run, V.
    u_min, u_max : float
        Actuator limits, V.

    Returns
    -------
    float
        The largest s > 0 with u_min <= s u_k <= u_max for every sample; inf when u stays 0; 0 when a
        sample is not finite (a diverging loop) or the range excludes the sign a sample needs.
    """
    s = math.inf
    for v in u_cmd:
        if not math.isfinite(v):
            return 0.0
        if v > 0.0:
            s = min(s, u_max / v if u_max > 0 else 0.0)
        elif v < 0.0:
            s = min(s, u_min / v if u_min < 0 else 0.0)
    return s


def reach_scale(K: float, r, d, u_min: float, u_max: float) -> float:
    """The largest scale of a profile whose levels need at most :data:`REACH_FRACTION` of the voltage range.

    Parameters
    ----------
    K : float
        The plant's DC gain, output unit per V (inf: integrating).
    r, d : sequence of float
        Reference and output disturbance of the source, output unit.
    u_min, u_max : float
        Actuator limits, V.

    Returns
    -------
    float
        The largest s with every s (r_k - d_k) within K (centre +/- 0.95 half range); inf for K infinite or 0.
    """
    if not math.isfinite(K) or K == 0.0:
        return math.inf
    mid, half = 0.5 * (u_min + u_max), 0.5 * (u_max - u_min) * REACH_FRACTION
    lo, hi = sorted((K * (mid - half), K * (mid + half)))
    need = [a - b for a, b in zip(r, d)]
    s = math.inf
    for v in (max(need), min(need)):
        if v > 0:
            s = min(s, hi / v) if hi > 0 else 0.0
        elif v < 0:
            s = min(s, lo / v) if lo < 0 else 0.0
    return s


def rung_scale(multiple: float, s_lin: float, s_reach: float) -> float:
    """min(multiple s_lin, 1, s_reach); a loop without a linear range (scale <= 0 or nan) is checked at size 1."""
    s = min(multiple * s_lin, 1.0, s_reach)
    return s if s > 0 else 1.0


def _linear_law(ctrl, law):
    """The design's linear law: an MPC's unconstrained law from its rebuilt QP (else the certificate's realisation),
    without back-calculation (no limit is ever reached)."""
    ck = _ck()
    if law is not None:
        A, Br, By, C, Dr, Dy = law.linear_equivalent()
        return ck.Controller(A, Br, By, C, Dr, Dy, np.zeros(A.shape[0]), True)
    return ck.Controller(ctrl.A, ctrl.Br, ctrl.By, ctrl.C, ctrl.Dr, ctrl.Dy, np.zeros(ctrl.m), ctrl.two_input)


def _stated_scale(cert_scen, nm: str):
    """The scale a certificate states for rung ``nm`` (None: none, or not a number)."""
    a = ((cert_scen or {}).get(nm) or {}).get("metrics") or {}
    try:
        return _ck().number((a.get("amplitude") or {})["scale"])
    except (KeyError, TypeError, ValueError, AttributeError):
        return None


def rungs(spec, pm, ctrl, law=None, cert_scen=None, multi: bool = False) -> list:
    """The amplitude checks of a spec on one plant, as scenarios of the checker.

    A rung is run at the scale the certificate states for it (``cert_scen``: name -> scenario entry, named
    ``<rung>@<plant>`` when ``multi``) when that agrees with the checker's within RTOL/ATOL, else at the
    checker's: two exact evaluations of s_lin differ by rounding (~1e-12 relative through an MPC's
    observer), which the profile would carry into quantities compared far more tightly than the scale
    itself (an MPC's CSV reference, per ulp), while a scale outside the tolerance is reported by
    :func:`check_meta` and its rung then also disagrees in its metrics.

    Parameters
    ----------
    spec : SpecData
        The spec, after :func:`read`.
    pm : PlantModel
        The member plant (its own DC gain and linear run).
    ctrl : Controller
        The certificate's realisation (the loop the rungs run with; PID/LQR: also the linear law).
    law : MPCLaw, optional
        An MPC's rebuilt QP law: its unconstrained law is the linear run's.
    cert_scen : dict, optional
        The certificate's scenario entries by name (the stated scales).
    multi : bool
        Whether the certificate names scenarios ``<name>@<plant>``.

    Returns
    -------
    list of ScenarioSpec
        Linear rung first, then one per multiple; none without a ladder.  Each carries ``amplitude``:
        source, multiple (None: linear), scale, linear_range_scale, reach_scale (the checker's).
    """
    ck = _ck()
    lad = getattr(spec, "amplitude", None)
    src = None if lad is None else next((s for s in spec.scenarios if s.name == lad["source"]), None)
    if src is None:
        return []
    zeros = [0.0] * src.N
    _, _, uc = ck.simulate_loop(pm, _linear_law(ctrl, law), src.r, src.d, zeros, -math.inf, math.inf)
    s_lin = linear_range_scale(uc, spec.u_min, spec.u_max)
    s_reach = reach_scale(pm.dc_gain, src.r, src.d, spec.u_min, spec.u_max)
    limits = {k: v for k, v in src.limits.items() if k in STEP_LIMITS + ("settling_band",)}
    out = []
    for c in (None,) + tuple(lad["multiples"]):
        mine = rung_scale(1.0 if c is None else c, s_lin, s_reach)
        name = derived_name(src.name, c)
        theirs = _stated_scale(cert_scen, f"{name}@{pm.name}" if multi else name)
        s = theirs if (theirs is not None and math.isfinite(theirs) and
                       math.isclose(mine, theirs, rel_tol=ck.RTOL, abs_tol=ck.ATOL)) else mine
        wins = [ck.StepWindow(w.index, w.k0, w.k1, w.start * s, w.value * s) for w in src.windows]
        sc = ck.ScenarioSpec(name, src.N, src.t, [v * s for v in src.r], [v * s for v in src.d],
                             zeros, [(at, v * s, ramp) for at, v, ramp in src.events], wins, dict(limits), True,
                             src.first_event_k)
        sc.amplitude = {"source": src.name, "multiple": c, "scale": mine, "linear_range_scale": s_lin,
                        "reach_scale": s_reach}
        out.append(sc)
    return out


# ------------------------------------------------------------------------------------------------
# the comparison with the certificate
# ------------------------------------------------------------------------------------------------
def what(sc) -> str:
    """`` (an amplitude check: ...)`` for a rung, else empty (for the checker's messages)."""
    a = getattr(sc, "amplitude", None)
    if a is None:
        return ""
    m = "the linear step" if a["multiple"] is None else f"{a['multiple']:g} x the linear range"
    return f" (an amplitude check of {a['source']!r}: {m}, scale {a['scale']!r})"


def check_meta(cx, nm: str, sc, cs: dict) -> None:
    """Compare ``metrics.amplitude`` of one certificate scenario.

    Parameters
    ----------
    cx : checker context
    nm : str
        The scenario's name in the certificate.
    sc : ScenarioSpec
        The checker's scenario (a rung carries ``amplitude``; a spec scenario none, and must have none).
    cs : dict
        The certificate's entry.
    """
    mine = getattr(sc, "amplitude", None)
    theirs = (cs.get("metrics") or {}).get("amplitude")
    if mine is None:
        if theirs is not None:
            cx.problem(nm, f"metrics.amplitude {theirs!r} on a scenario of the spec (only amplitude checks have it)")
        return
    if not isinstance(theirs, dict):
        cx.problem(nm, f"amplitude check without metrics.amplitude (expected {mine!r})")
        return
    cx.equal(nm, "metrics.amplitude.source", mine["source"], theirs.get("source"))
    if mine["multiple"] is None or theirs.get("multiple") is None:
        cx.equal(nm, "metrics.amplitude.multiple", mine["multiple"], theirs.get("multiple"))
    else:
        cx.close(nm, "metrics.amplitude.multiple", mine["multiple"], theirs["multiple"], rtol=1e-12, atol=0.0)
    for k in ("scale", "linear_range_scale", "reach_scale"):
        if k not in theirs:
            cx.problem(nm, f"metrics.amplitude.{k} missing (checker: {mine[k]!r})")
        else:
            cx.close(nm, f"metrics.amplitude.{k}", mine[k], theirs[k], stat=f"amplitude {k}")


def spec_entries(entries: list) -> list:
    """The certificate's scenario entries that are no amplitude check.

    Parameters
    ----------
    entries : list of dict
        ``verification.scenarios`` of a certificate.

    Returns
    -------
    list of dict
        Those neither named as a rung nor carrying ``metrics.amplitude``.
    """
    return [e for e in entries if not (_RUNG.search(str(e.get("name"))) or "amplitude" in (e.get("metrics") or {}))]


def unexpected(cx, extra: list, spec, cert_scen: dict) -> list:
    """Report unexpected scenarios that are amplitude checks, saying why none (or other ones) are expected.

    Parameters
    ----------
    cx : checker context
    extra : list of str
        The certificate's scenario names the checker did not expect.
    spec : SpecData
        The spec, after :func:`read`.
    cert_scen : dict
        The certificate's scenario entries by name.

    Returns
    -------
    list of str
        The other unexpected names (reported by the caller as scenarios the spec does not define).
    """
    amp = [n for n in extra if not spec_entries([dict(cert_scen.get(n) or {}, name=n)])]
    if amp:
        why = getattr(spec, "amplitude_why", "") or "they are not among the expected rungs"
        lad = getattr(spec, "amplitude", None)
        if lad is not None:
            why += f"; the expected ones are {[derived_name(lad['source'], c) for c in (None,) + lad['multiples']]}"
        cx.problem("scenarios", f"certificate has amplitude checks the spec does not ask for: {amp} ({why})")
    return [n for n in extra if n not in amp]
