"""Schema of a gripper sequence file: fingers, their committed controllers, the phases and their requirements.

A sequence runs several fingers together through approach (position control), touch
(force control from the moment of contact), grasp (a larger force), hold and release
(position control again), the pick-hold-release operation of Figs. 6-10 and 6-14. It
designs nothing: every controller is the committed certificate of a spec, of any family
(PID, LQR, MPC), per finger and per loop.
"""
from __future__ import annotations

from typing import Literal

from pydantic import Field, field_validator, model_validator

from .schema import Actuator
from ..quantities import OutputQuantity, Percent, Seconds, Volts
from ..strict import StrictModel

__all__ = ["SequenceSpec", "FingerEntry", "FingerPlants", "Phases", "SequenceRequirements", "StepRequirements",
           "PositionSequenceSpec", "PositionFinger", "PositionPhases", "PositionSequenceRequirements",
           "PositionStepRequirements"]


class FingerPlants(StrictModel):
    """The finger's two identified models, by plant name: every controller it runs must be designed for them."""

    position: str = Field(min_length=1, max_length=120)
    force: str = Field(min_length=1, max_length=120)


class FingerEntry(StrictModel):
    """One finger: its plants, the specs whose committed controllers it runs (any family), where the object is.

    ``position_spec`` runs the approach and the retract, ``force_spec`` touch, grasp, hold and
    unloading; each names a spec whose committed certificate (``controllers/<stem>.json``) passes
    and whose plants include the finger's plant of that loop.
    """

    name: str = Field(pattern=r"^[A-Za-z0-9][A-Za-z0-9._+-]*$", max_length=40)
    plants: FingerPlants
    position_spec: str
    force_spec: str
    object_at: OutputQuantity  # tip position of the object's surface (position unit)


class Phases(StrictModel):
    """Timing and references of the operation (all fingers share the supervisor's clock)."""

    approach_at: Seconds
    approach_to: OutputQuantity  # position reference, beyond the object's surface so the tip reaches it
    approach_ramp: Seconds = 0.0   # the approach reference ramps 0 -> approach_to over this long (0: a step)
    touch_force: OutputQuantity  # force reference from the moment of contact
    grasp_at: Seconds
    grasp_force: OutputQuantity
    release_at: Seconds            # the force reference goes to zero (unloading)
    unload_force: OutputQuantity = "10 uN"  # at or below it, position control takes over and retracts
    release_to: OutputQuantity = "0 mm"
    duration: Seconds

    @model_validator(mode="after")
    def _order(self):
        if not 0 <= self.approach_at < self.grasp_at < self.release_at < self.duration:
            raise ValueError("phases must satisfy 0 <= approach_at < grasp_at < release_at < duration")
        if not 0 <= self.approach_ramp < self.grasp_at - self.approach_at:
            raise ValueError("approach_ramp must be at least 0 s and end before grasp_at")
        if self.duration > 600:
            raise ValueError("duration must be at most 600 s")
        return self


class StepRequirements(StrictModel):
    """STEPSPECS requirements of the steps of one phase."""

    overshoot_max: Percent | None = None
    rise_time_max: Seconds | None = None
    settling_time_max: Seconds | None = None
    settling_band: Percent = 5.0


class SequenceRequirements(StrictModel):
    """What every finger must do in every phase."""

    contact_within: Seconds                      # approach: contact no later than this after approach_at
    touch: StepRequirements = StepRequirements()   # force step 0 -> touch_force at contact
    grasp: StepRequirements = StepRequirements()   # force step touch_force -> grasp_force at grasp_at
    hold_error_max: OutputQuantity | None = None  # |F - grasp_force| from grasp settling to release_at
    unload_within: Seconds | None = None       # release: force at or below unload_force this long after release_at
    release: StepRequirements = StepRequirements()  # position step object_at -> release_to from the retract
    switch_jump_max: Volts = 0.05                # |u(k) - u(k-1)| at each controller switch (bumpless)

    @field_validator("switch_jump_max")
    @classmethod
    def _pos(cls, v):
        if v < 0:
            raise ValueError("must not be negative")
        return v


class SequenceSpec(StrictModel):
    """A gripper sequence: fingers run together through approach, touch, grasp, hold and release."""

    kind: Literal["gripper-sequence"]
    description: str | None = None
    fingers: list[FingerEntry] = Field(min_length=1, max_length=10)
    actuator: Actuator
    phases: Phases
    requirements: SequenceRequirements

    @model_validator(mode="after")
    def _names(self):
        _unique_names(self.fingers)
        return self


def _unique_names(fingers) -> None:
    names = [f.name for f in fingers]
    if len(set(names)) != len(names):
        raise ValueError("finger names must be unique")


# ---------------------------------------------------------------------------------------------------
# Position-only pick-hold-drop (Fig. 6-14): kind: position-sequence
# ---------------------------------------------------------------------------------------------------
class PositionStepRequirements(StepRequirements):
    """STEPSPECS requirements of one position step, and the move the wrong way first."""

    undershoot_max: Percent | None = None


class PositionFinger(StrictModel):
    """One finger: the spec whose committed position controller (and nominal plant) it runs."""

    name: str = Field(pattern=r"^[A-Za-z0-9][A-Za-z0-9._+-]*$", max_length=40)
    position_spec: str


class PositionPhases(StrictModel):
    """Timing and step sizes; every step is the position a finger's model holds at a steady voltage.

    Before ``grasp_at`` the reference is zero (the initial regulation); from ``grasp_at`` it is
    DC gain x ``grasp_hold_voltage``, from ``release_at`` DC gain x ``release_hold_voltage``.
    """

    grasp_at: Seconds
    grasp_hold_voltage: Volts
    release_at: Seconds
    release_hold_voltage: Volts = 0.0
    duration: Seconds

    @model_validator(mode="after")
    def _order(self):
        if not 0 < self.grasp_at < self.release_at < self.duration:
            raise ValueError("phases must satisfy 0 < grasp_at < release_at < duration")
        if self.duration > 600:
            raise ValueError("duration must be at most 600 s")
        if self.grasp_hold_voltage == 0 or self.grasp_hold_voltage == self.release_hold_voltage:
            raise ValueError("grasp_hold_voltage must differ from zero and from release_hold_voltage (a step)")
        return self


class PositionSequenceRequirements(StrictModel):
    """What every finger must do in every phase; error limits in % of the grasp step."""

    initial_error_max: Percent | None = None  # max |y| before grasp_at
    grasp: PositionStepRequirements = PositionStepRequirements()    # step 0 -> grasp level at grasp_at
    hold_error_max: Percent | None = None     # max |y - grasp level| from the grasp step's settling to release_at
    release: PositionStepRequirements = PositionStepRequirements()  # step grasp level -> release level


class PositionSequenceSpec(StrictModel):
    """A position-only pick-hold-drop: each finger's committed position controller, no contact model."""

    kind: Literal["position-sequence"]
    description: str | None = None
    assumptions: list[str] = Field(default_factory=list)  # stated in the file, copied into the certificate
    fingers: list[PositionFinger] = Field(min_length=1, max_length=10)
    actuator: Actuator
    phases: PositionPhases
    requirements: PositionSequenceRequirements

    @model_validator(mode="after")
    def _check(self):
        _unique_names(self.fingers)
        for v in (self.phases.grasp_hold_voltage, self.phases.release_hold_voltage):
            if not self.actuator.min < v < self.actuator.max:
                raise ValueError(f"a hold voltage of {v:g} V is not strictly inside the actuator limits")
        return self
