"""The design problem a spec compiles to: plain data shared by every controller family.

A family reads the plant, the scenarios (sampled references with their step
windows) and the resolved requirements from here; the verifier checks a design
against the same object, so synthesis and verification cannot disagree about
what was asked.
"""
from __future__ import annotations

import math

from dataclasses import dataclass, replace

import numpy as np

from .analysis.peaks import UnmodelledDynamics
from .plant.model import Plant
from .sim.closedloop import DiscreteSS, tf_to_ss

__all__ = ["ResolvedRequirements", "ScenarioData", "DesignProblem", "UncertaintySample", "unreachable_levels"]


@dataclass(frozen=True)
class ResolvedRequirements:
    """Requirements as numbers: % for overshoot and band, s for times, deg, dB, output unit for errors."""

    overshoot_max: float | None = None
    undershoot_max: float | None = None
    rise_time_max: float | None = None
    settling_time_max: float | None = None
    settling_band: float = 5.0
    zero_steady_state_error: bool = False
    phase_margin_min: float | None = None
    gain_margin_min: float | None = None
    peak_sensitivity_max: float | None = None
    crossover_max: float | None = None
    tracking_error_max: float | None = None
    commanded_voltage_max: float | None = None
    saturated_time_max: float | None = None
    input_noise_rms_max: float | None = None  # V
    peak_error_max: float | None = None       # output unit
    iae_max: float | None = None              # output unit x s
    recovery_time_max: float | None = None    # s
    recovery_band: float | None = None        # output unit
    step_metrics: bool = True
    complementary_peak_max: float | None = None
    disk_margin_min: float | None = None         # deg
    noise_gain_max: float | None = None          # V per output unit
    unmodelled_dynamics: UnmodelledDynamics | None = None

    def replace(self, **kw) -> "ResolvedRequirements":
        return replace(self, **kw)


@dataclass(frozen=True)
class ScenarioData:
    """One scenario sampled at the plant's Ts: time (s), reference, disturbance and noise (output unit)."""

    name: str
    t: np.ndarray
    r: np.ndarray
    disturbance: np.ndarray
    noise: np.ndarray
    noise_std: float
    noise_seed: int
    windows: tuple
    requirements: ResolvedRequirements
    events: tuple
    load: np.ndarray | None = None  # V at the plant's input per sample (None: no load events)
    load_events: tuple = ()         # (at s, value V) per load event, in time order
    load_windows: tuple = ()        # synth.analysis.load.LoadWindow per load event: the samples it is judged on
    # an amplitude check (synth.amplitude): source scenario, multiple of the linear range, scales; None otherwise
    amplitude: dict | None = None


@dataclass(frozen=True)
class UncertaintySample:
    """A sampled uncertainty set: its spec entry, the perturbed plant's name, and the members drawn."""

    label: str
    config: object
    of: str
    members: tuple
    base: Plant | None = None  # the plant the members perturb
    pool: tuple = ()  # design-stream members after the design samples: screened after each design (design_pool)


@dataclass(frozen=True)
class DesignProblem:
    """Everything a family needs to design, and the verifier needs to check, one loop."""

    spec_path: str
    spec_sha256: str
    spec: object
    plant: Plant
    u_min: float
    u_max: float
    requirements: ResolvedRequirements
    scenarios: tuple
    objective: str
    controller: object
    compare_with: object
    expect_infeasible: tuple
    plants: tuple = ()          # every plant the spec names, nominal first (empty: the nominal alone)
    design_members: tuple = ()  # sampled members of uncertainty sets that join synthesis
    uncertainty: tuple = ()     # UncertaintySample per uncertainty set, verified after synthesis
    unit_assumption: dict | None = None  # an assumed output unit and the verdicts that rest on it (spec.load)
    # requirements a proof of infeasibility entails, (scenario, plant, step or None, requirement), and steps to or
    # from an unreachable level, (scenario, plant, step): set by the pipeline from synth.diagnosis before synthesis
    excused: frozenset = frozenset()
    unreachable_steps: frozenset = frozenset()
    computation_delay_samples: int = 0  # samples from measuring y_k to applying u_k: already in every plant's model
    amplitude: object = None    # synth.amplitude.AmplitudeLadder: the amplitude checks (None: off, or nothing to check)

    @property
    def Ts(self) -> float:
        return self.plant.Ts

    @property
    def members(self) -> tuple:
        """Every plant the design must meet the requirements on: named plants, then design members."""
        named = self.plants or (self.plant,)
        return tuple(named) + tuple(self.design_members)

    @property
    def multi_plant(self) -> bool:
        return len(self.members) > 1

    def with_plant(self, plant: Plant) -> "DesignProblem":
        """The same problem on one plant alone (no other members, no uncertainty sets)."""
        return replace(self, plant=plant, plants=(plant,), design_members=(), uncertainty=())

    def plant_ss(self) -> DiscreteSS:
        return tf_to_ss(self.plant.num, self.plant.den)


def unreachable_levels(problem: "DesignProblem", plant: Plant) -> list:
    """Reference levels of ``problem``'s scenarios that no admissible voltage holds in steady state on ``plant``.

    For a plant with a finite DC gain K a level y needs u = y / K in steady state: it is
    reachable iff u_min <= y / K <= u_max (1e-12 of slack for rounding). A plant with a pole
    at z = 1 holds any level (K is infinite). One definition, used by the proofs of
    :mod:`synth.diagnosis` and by the Monte-Carlo reports (:mod:`synth.verify.montecarlo`).

    Returns
    -------
    list of tuple
        (scenario name, level in the output unit, K, lowest and highest reachable level) per unreachable level.
    """
    K = plant.dc_gain
    if not math.isfinite(K):
        return []
    lo, hi = sorted((K * problem.u_min, K * problem.u_max))
    return [(sc.name, ev.value, K, lo, hi) for sc in problem.scenarios for ev in sc.events
            if not (lo - 1e-12 <= ev.value <= hi + 1e-12)]
