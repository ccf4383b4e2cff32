"""Step requirements at every amplitude: the linear step and a ladder of sizes up to the largest scenario step.

A loop with a saturating actuator answers a small step and a large one differently: a design
that passes its scenarios' (saturating) steps may overshoot far more on a small one, where the
voltage never reaches a limit, and windup overshoot peaks at steps that barely saturate. So by
default every step requirement is also checked, as scenarios of their own, on the scenario that
holds the largest step (the *source*), run

* ``<source>~linear``: without saturation (the response to any step small enough that the voltage
  stays inside the limits; step metrics of a linear loop do not depend on the size);
* ``<source>~<c>x-linear`` for each multiple c (default 1.2, 2, 4): the source's reference and
  disturbance scaled by s = min(c s_lin, 1, s_reach), where s_lin is the design's *linear range*
  (the largest scale at which the commanded voltage of the linear run stays within the limits)
  and s_reach the largest scale at which every level of the profile needs at most
  :data:`REACH_FRACTION` of the actuator's range in steady state (an integrating plant: no
  limit). A rung that meets the source's own size (s = 1) repeats the source; one capped by
  s_reach asks what any design can do near the edge of the reachable levels.

Noise is left out of these runs (they check the deterministic step response; the source keeps
its noise). Only the step requirements (overshoot, undershoot, rise, settling) apply; limits of
the source's scenario block apply as they do to the source. Saturation is positively homogeneous,
sat(s x; a, b) = s sat(x; a/s, b/s), and every family's loop is linear between the limits, so a
run of the profile scaled by s with the true limits is s times the run of the profile with the
limits divided by s: verification runs the former (the definition), the engine the latter (one
profile, limits per candidate).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .requirements import SCENARIO, by_scope

__all__ = ["AmplitudeLadder", "DEFAULT_MULTIPLES", "REACH_FRACTION", "LINEAR", "linear_range_scale",
           "reach_scale", "rung_scale", "derived_name", "choose_source", "step_only"]

DEFAULT_MULTIPLES = (1.2, 2.0, 4.0)  # rungs as multiples of the design's linear range: barely to well saturating
REACH_FRACTION = 0.95                # a rung's levels need at most this fraction of the voltage range in steady state
LINEAR = "linear"


@dataclass(frozen=True)
class AmplitudeLadder:
    """The amplitude checks of a problem: the source scenario and the rungs' multiples of the linear range."""

    source: str
    multiples: tuple = DEFAULT_MULTIPLES

    @property
    def names(self) -> tuple:
        """The derived scenarios' names, linear first."""
        return (derived_name(self.source, None),) + tuple(derived_name(self.source, c) for c in self.multiples)


def derived_name(source: str, multiple: float | None) -> str:
    """``<source>~linear`` (``multiple`` None) or ``<source>~<multiple>x-linear``."""
    return f"{source}~{LINEAR}" if multiple is None else f"{source}~{multiple:g}x-{LINEAR}"


def choose_source(scenarios) -> str | None:
    """The scenario holding the largest step (|size| over every step window), among those whose steps are judged
    by at least one step requirement; None when there is none (no ladder)."""
    best, size = None, 0.0
    for sc in scenarios:
        rq = sc.requirements
        judged = rq.step_metrics and any(getattr(rq, f) is not None for f in
                                         ("overshoot_max", "undershoot_max", "rise_time_max", "settling_time_max"))
        if not judged:
            continue
        for w in sc.windows:
            if abs(w.size) > size:
                best, size = sc.name, abs(w.size)
    return best


def linear_range_scale(u_cmd, u_min: float, u_max: float) -> np.ndarray:
    """The design's linear range: the largest s > 0 with u_min <= s u_cmd_k <= u_max for every sample of the linear
    run ``u_cmd`` (rows: loops), inf when the voltage stays at 0, 0 when no positive scale keeps it inside (an
    actuator range that excludes 0 V on the side the run needs)."""
    uc = np.atleast_2d(np.asarray(u_cmd, float))
    with np.errstate(divide="ignore", invalid="ignore"):
        up = np.where(uc > 0, (u_max / uc) if u_max > 0 else 0.0, np.inf)
        dn = np.where(uc < 0, (u_min / uc) if u_min < 0 else 0.0, np.inf)
    s = np.min(np.minimum(up, dn), axis=1)
    return np.where(np.all(np.isfinite(uc), axis=1), s, 0.0)


def reach_scale(dc_gain: float, r, d, u_min: float, u_max: float) -> float:
    """The largest scale s at which every level s (r_k - d_k) of a profile needs at most :data:`REACH_FRACTION` of the
    voltage range in steady state on a plant of DC gain ``dc_gain`` (output unit per V; inf: integrating)."""
    if not math.isfinite(dc_gain) or dc_gain == 0:
        return math.inf
    mid, half = 0.5 * (u_min + u_max), 0.5 * (u_max - u_min) * REACH_FRACTION
    lo, hi = sorted((dc_gain * (mid - half), dc_gain * (mid + half)))
    need = np.asarray(r, float) - np.asarray(d, float)
    s = math.inf
    for v in (float(need.max()), float(need.min())):
        if v > 0:
            s = min(s, hi / v) if hi > 0 else 0.0
        elif v < 0:
            s = min(s, lo / v) if lo < 0 else 0.0
    return s


def rung_scale(multiple: float, s_lin, s_reach):
    """A rung's scale of the source profile: min(multiple s_lin, 1, s_reach) (arrays allowed; the linear rung is
    ``multiple`` 1). A loop without a linear range (its linear run diverges: s_lin 0) is checked at the source's
    size, where it fails as the source does."""
    s = np.minimum(np.minimum(multiple * np.asarray(s_lin, float), 1.0), s_reach)
    return np.where(s > 0, s, 1.0)


def step_only(rq):
    """The step requirements of resolved requirements ``rq`` alone: the amplitude checks hold a design to nothing
    about a scenario's size-dependent limits (every scenario-scope requirement: tracking error, voltages ...)."""
    return rq.replace(**{r.field: None for r in by_scope(SCENARIO) if r.field and hasattr(rq, r.field)})
