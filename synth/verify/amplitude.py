"""The amplitude checks of a design as scenarios of their own (definitions in :mod:`synth.amplitude`).

Verification runs each rung by its definition: the source scenario's reference and disturbance
scaled by the rung's scale, with the true voltage limits, the design's own law (an MPC's QP
included), no noise. The linear range comes from the run of the design's linear law (an MPC: its
unconstrained law, the QP's solution whenever no bound is active) without limits.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..amplitude import derived_name, linear_range_scale, reach_scale, rung_scale, step_only
from ..families.base import Design
from ..problem import DesignProblem, ScenarioData
from ..sim.closedloop import simulate
from ..sim.reference import ReferenceEvent

__all__ = ["amplitude_scenarios"]


def amplitude_scenarios(problem: DesignProblem, design: Design) -> list:
    """The rungs of ``problem.amplitude`` for ``design`` on ``problem.plant``, as ScenarioData (none when off).

    The first is ``<source>~linear`` at the design's linear range s_lin (the largest unsaturated
    step of the source's shape, capped at the source's own size and the reachable levels); then
    one per multiple c at min(c s_lin, 1, s_reach). Each carries ``amplitude``: source, multiple
    (None for the linear one), scale, linear_range_scale and reach_scale.
    """
    ladder = problem.amplitude
    src = None if ladder is None else next((sc for sc in problem.scenarios if sc.name == ladder.source), None)
    if src is None:  # off, or a problem whose scenarios were replaced (a diagnosis, a test): nothing to check
        return []
    lin = simulate(problem.plant_ss(), design.controller, src.t, src.r, disturbance=src.disturbance,
                   anti_windup=design.anti_windup)
    s_lin = float(linear_range_scale(lin.u_cmd, problem.u_min, problem.u_max)[0])
    s_reach = reach_scale(problem.plant.dc_gain, src.r, src.disturbance, problem.u_min, problem.u_max)
    rq = step_only(src.requirements)
    out = []
    for c in (None,) + tuple(ladder.multiples):
        s = float(rung_scale(1.0 if c is None else c, s_lin, s_reach))
        out.append(ScenarioData(
            name=derived_name(src.name, c), t=src.t, r=src.r * s, disturbance=src.disturbance * s,
            noise=np.zeros_like(src.noise), noise_std=0.0, noise_seed=src.noise_seed,
            windows=tuple(replace(w, start=w.start * s, value=w.value * s) for w in src.windows), requirements=rq,
            events=tuple(ReferenceEvent(e.at_s, e.value * s, e.ramp_s) for e in src.events),
            amplitude={"source": src.name, "multiple": c, "scale": s, "linear_range_scale": s_lin,
                       "reach_scale": s_reach}))
    return out
