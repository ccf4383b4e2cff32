"""The interface every controller family implements, and the design it returns.

A family is one module with a configuration model (the ``controller:`` block of a
spec, discriminated by ``family``) and a ``synthesize`` function. Families share
the simulator, the metrics and the verifier; they differ only in how they choose
their parameters and how their controller is realised.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Protocol

import numpy as np

from ..problem import DesignProblem
from ..sim.closedloop import StateSpace

__all__ = ["Design", "ControllerFamily", "Tightening"]


@dataclass(frozen=True)
class Tightening:
    """Margins the verify-and-refine loop adds to the optimiser's constraints.

    Fractions shrink a bound (``overshoot`` 0.1 turns 20 % into 18 %); ``phase_margin_deg``
    is added to the required margin; ``settling_target_s`` replaces the settling-time
    bound inside the optimiser when the objective pushes settling down.
    """

    overshoot: float = 0.03
    rise_time: float = 0.03
    settling_time: float = 0.03
    band: float = 0.05
    tracking_error: float = 0.05
    phase_margin_deg: float = 0.5
    settling_target_s: float | None = None
    round: int = 0


@dataclass(frozen=True)
class Design:
    """A controller chosen by a family, in a form the shared verifier can simulate.

    Attributes
    ----------
    family : str
        Family name (registry key).
    parameters : dict
        The family's parameters as the certificate reports them (units in the family's docs).
    controller : StateSpace
        Error-to-voltage controller at the plant's sample time.
    anti_windup : ndarray
        Back-calculation injection vector (added to the controller state update times u - u_cmd).
    num, den : ndarray
        C(z) in descending powers of z, for loop analysis.
    solver : dict
        Backend, status, iterations, wall seconds and anything else worth reporting.
    """

    family: str
    parameters: dict
    controller: StateSpace
    anti_windup: np.ndarray
    num: np.ndarray
    den: np.ndarray
    solver: dict = field(default_factory=dict)
    method: str = ""
    runner: object = None  # a nonlinear law (e.g. MPC) run sample by sample instead of ``controller``


class ControllerFamily(Protocol):
    """What the pipeline needs from a family."""

    name: str
    config_model: type
    synthesize: Callable[[DesignProblem, Tightening], Design]
