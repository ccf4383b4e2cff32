"""Schema of a spec file: plant, controller family, actuator, requirements, scenarios, objective.

Quantities carry units (``2.5 s``, ``20 %``, ``60 deg``, ``3 V``); values of the
plant's output (positions, forces) are checked against the plant's unit once the
plant is known (:mod:`synth.spec.load`).
"""
from __future__ import annotations

from typing import Annotated, Literal, Union

from pydantic import Field, field_validator, model_validator

from ..quantities import Decibels, Degrees, Hertz, OutputQuantity, Percent, Seconds, Volts
from ..strict import StrictModel

__all__ = ["Spec", "AmplitudeChecks", "Actuator", "Requirements", "Scenario", "ReferenceEvent", "ReferenceController",
           "UncertaintySet", "family_union"]


MAX_DURATION_S = 600.0
MAX_SAMPLES_TOTAL = 2_000_000


class Actuator(StrictModel):
    """Voltage limits of the actuator, V (true saturation in the loop)."""

    min: Volts
    max: Volts

    @model_validator(mode="after")
    def _order(self):
        if not self.min < self.max:
            raise ValueError(f"actuator limits in the wrong order: min {self.min:g} V must be below max {self.max:g} V")
        return self


class UnmodelledDynamicsWeight(StrictModel):
    """The relative size of what the model lacks: |W| = in_band up to the top f_b of the plant's identified band,
    beyond from ``from`` x f_b on, log-linear in between (robust stability: max |W T| < 1)."""

    in_band: Percent = Field(description="|W| in the identified band, e.g. '20 %'")
    beyond: Percent = Field(description="|W| from `from` times the top of the band on, e.g. '200 %'")
    from_: float = Field(alias="from", description="where `beyond` is reached, a multiple (> 1) of the top of the "
                         "identified band, e.g. 2")

    @field_validator("in_band", "beyond")
    @classmethod
    def _level(cls, v):
        if not v > 0:
            raise ValueError("a weight level must be positive")
        return v

    @field_validator("from_")
    @classmethod
    def _from(cls, v):
        if not v > 1:
            raise ValueError("from must exceed 1 (a multiple of the top of the identified band)")
        return v

    @model_validator(mode="after")
    def _rising(self):
        if self.beyond < self.in_band:
            raise ValueError(f"beyond ({self.beyond:g} %) is below in_band ({self.in_band:g} %): what a model lacks "
                             "grows above the band it was identified in")
        return self


class Requirements(StrictModel):
    """Requirements; step metrics by STEPSPECS, margins over every crossover."""

    overshoot_max: Percent | None = None
    undershoot_max: Percent | None = Field(default=None, description="largest move the wrong way first, % of the step")
    rise_time_max: Seconds | None = None
    settling_time_max: Seconds | None = None
    settling_band: Percent = 5.0
    zero_steady_state_error: bool = False
    phase_margin_min: Degrees | None = None
    gain_margin_min: Decibels | None = None
    peak_sensitivity_max: float | None = Field(default=None, gt=1, description="largest |1/(1+L)| (Ms), "
                                               "dimensionless; e.g. 2 (at least 1/Ms from -1 at every frequency)")
    crossover_max: Hertz | None = Field(default=None, description="highest frequency at which |L| >= 1, Hz (e.g. "
                                        "the top of the identified band)")
    tracking_error_max: OutputQuantity | None = None
    commanded_voltage_max: Volts | None = Field(
        default=None, description="largest |commanded| (pre-saturation) voltage of any scenario, V")
    saturated_time_max: Seconds | None = Field(
        default=None, description="longest total time a scenario may spend with the voltage at a limit, s")
    input_noise_rms_max: Volts | None = Field(
        default=None, description="largest rms voltage the sensor noise (noise_std) causes at the controller's "
                                  "output, V (scenarios with noise_std)")
    peak_error_max: OutputQuantity | None = Field(
        default=None, description="largest |r - y| after a load event (scenarios with load events)")
    iae_max: float | str | None = Field(
        default=None, description="largest integral of |r - y| dt after a load event, output unit x s")
    recovery_time_max: Seconds | None = Field(
        default=None, description="longest time after a load event until |r - y| stays within recovery_band, s")
    recovery_band: OutputQuantity | None = Field(
        default=None, description="the band |r - y| must stay within to count as recovered (output unit)")
    complementary_peak_max: float | None = Field(default=None, gt=0, description="largest |L/(1+L)| (Mt), "
                                                 "dimensionless; e.g. 1.3")
    disk_margin_min: Degrees | None = Field(default=None, description="smallest balanced disk margin, as its phase "
                                            "2 atan(alpha/2), deg; e.g. '30 deg'")
    noise_gain_max: float | None = Field(default=None, gt=0, description="largest |C/(1+L)|, V per unit of the "
                                         "plant's output (a plain number); e.g. 50")
    unmodelled_dynamics: UnmodelledDynamicsWeight | None = Field(
        default=None, description="robust stability against multiplicative unmodelled dynamics: max |W T| < 1")

    @field_validator("overshoot_max", "undershoot_max", "rise_time_max", "settling_time_max", "phase_margin_min",
                     "gain_margin_min", "commanded_voltage_max", "crossover_max", "input_noise_rms_max",
                     "recovery_time_max", "disk_margin_min")
    @classmethod
    def _positive(cls, v):
        if v is not None and v <= 0:
            raise ValueError("must be positive")
        return v

    @field_validator("saturated_time_max")
    @classmethod
    def _nonneg(cls, v):
        if v is not None and v < 0:
            raise ValueError("must not be negative")
        return v

    @field_validator("settling_band")
    @classmethod
    def _band(cls, v):
        if not 0 < v < 100:
            raise ValueError("settling band must be between 0 and 100 %")
        return v

    @field_validator("phase_margin_min", "disk_margin_min")
    @classmethod
    def _pm(cls, v):
        if v is not None and v >= 180:
            raise ValueError("a phase margin is below 180 deg")
        return v


class ScenarioRequirements(StrictModel):
    """Per-scenario additions or overrides of the time-domain requirements."""

    overshoot_max: Percent | None = None
    undershoot_max: Percent | None = None
    rise_time_max: Seconds | None = None
    settling_time_max: Seconds | None = None
    tracking_error_max: OutputQuantity | None = None
    commanded_voltage_max: Volts | None = None
    saturated_time_max: Seconds | None = None
    input_noise_rms_max: Volts | None = None
    peak_error_max: OutputQuantity | None = None
    iae_max: float | str | None = None
    recovery_time_max: Seconds | None = None
    recovery_band: OutputQuantity | None = None
    step_metrics: bool = True

    @field_validator("overshoot_max", "undershoot_max", "rise_time_max", "settling_time_max", "commanded_voltage_max",
                     "input_noise_rms_max", "recovery_time_max")
    @classmethod
    def _positive(cls, v):
        if v is not None and v <= 0:
            raise ValueError("must be positive")
        return v


class ReferenceEvent(StrictModel):
    """At ``at`` the reference moves to ``value``: a step, or a ramp lasting ``ramp``."""

    at: Seconds
    value: OutputQuantity
    ramp: Seconds = 0.0

    @field_validator("at", "ramp")
    @classmethod
    def _nonneg(cls, v):
        if v < 0:
            raise ValueError("must not be negative")
        return v


class LoadEvent(StrictModel):
    """At ``at`` the load at the plant's input becomes ``value`` (V, added to the applied voltage)."""

    at: Seconds
    value: Volts

    @field_validator("at")
    @classmethod
    def _nonneg(cls, v):
        if v < 0:
            raise ValueError("must not be negative")
        return v


class Scenario(StrictModel):
    """One closed-loop run that verification simulates and checks."""

    name: str = Field(pattern=r"^[A-Za-z0-9][A-Za-z0-9._+-]*$", max_length=80)
    duration: Seconds
    reference: list[ReferenceEvent] = Field(min_length=1, max_length=1000)
    disturbance: list[ReferenceEvent] = Field(default_factory=list, max_length=1000)
    noise_std: OutputQuantity | None = None
    noise_seed: int = Field(default=0, ge=0, le=2**32 - 1)
    load: list[LoadEvent] = Field(default_factory=list, max_length=1000,
                                  description="voltage steps at the plant's input (V), after the saturation")
    requirements: ScenarioRequirements | None = None

    @field_validator("duration")
    @classmethod
    def _dur(cls, v):
        if not 0 < v <= MAX_DURATION_S:
            raise ValueError(f"duration must be positive and at most {MAX_DURATION_S:g} s")
        return v

    @model_validator(mode="after")
    def _times(self):
        for ev in self.reference:
            if ev.at + ev.ramp > self.duration:
                raise ValueError(f"reference event at {ev.at:g} s (ramp {ev.ramp:g} s) ends after the scenario's "
                                 f"duration {self.duration:g} s")
        ats = [ev.at for ev in self.reference]
        if ats != sorted(ats):
            raise ValueError("reference events must be in time order")
        for ev in self.load:
            if ev.at > self.duration:
                raise ValueError(f"load event at {ev.at:g} s is after the end of the scenario ({self.duration:g} s)")
        lats = [ev.at for ev in self.load]
        if lats != sorted(lats):
            raise ValueError("load events must be in time order")
        return self


class PIDGains(StrictModel):
    """A PID in the dissertation's forms: (6-1) ``zoh`` or (5-1) ``tustin``; gains in V per output unit (and s)."""

    form: Literal["zoh", "tustin"] = "zoh"
    Kc: float = 1.0
    Kp: float
    Ki: float
    Kd: float = 0.0
    T: Seconds = 0.01
    Ka: float = 0.0


class LQRGains(StrictModel):
    """A published LQR by its weights: Q = q I on [x; z], R = r, observer poles divided by observer_factor."""

    q: float = Field(gt=0)
    r: float = Field(default=1.0, gt=0)
    observer_factor: float = Field(default=10.0, gt=1)


class ReferenceController(StrictModel):
    """A published controller to simulate beside the design: C(z) = num/den at the plant's Ts, or a PID."""

    name: str
    source: str
    num: list[float] | None = Field(default=None, min_length=1, max_length=50)
    den: list[float] | None = Field(default=None, min_length=1, max_length=50)
    pid: PIDGains | None = None
    lqr: LQRGains | None = None
    note: str | None = None

    @model_validator(mode="after")
    def _one_form(self):
        has_tf = self.num is not None or self.den is not None
        if int(has_tf) + int(self.pid is not None) + int(self.lqr is not None) != 1:
            raise ValueError("give exactly one of: num and den, pid, lqr")
        if has_tf and (self.num is None or self.den is None):
            raise ValueError("num and den go together")
        if has_tf and (self.den[0] == 0 or len(self.num) > len(self.den)):
            raise ValueError("num/den must be a proper transfer function with a nonzero leading denominator coefficient")
        return self


class UncertaintySet(StrictModel):
    """A sampled set of plants around a model: Monte-Carlo verification, optionally part of synthesis.

    ``perturb``: ``gain`` (DC gain times a factor uniform in 1 +/- ``amount``), ``pole_radius``
    (every pole's radius times such a factor, DC gain kept), ``time_constant`` (every pole's
    continuous-time time constant times such a factor, complex pairs by their natural frequency,
    DC gain kept: what "the strip is 20 % slower" means), ``rounding`` (every printed
    number of the form the plant file uses — a pole/zero table's poles, zeros and gain, else the
    coefficients — uniform within half a unit of its ``digits``-th significant digit: the set of
    models the printed numbers cannot tell apart; ``form: zpk`` or ``tf`` rounds that printed form
    instead of the one the plant uses), ``interval`` (members of the plant's
    coefficient boxes, discretised as the plant file says). ``of`` names the perturbed plant
    (default: the spec's nominal plant). ``design_corners`` adds the set's two extremes to
    synthesis (for ``gain`` and ``pole_radius``). ``design_samples`` further members join the named
    plants in synthesis; ``design_pool`` more from the same stream are screened after each
    design, and those it fails join synthesis for another solve (cutting planes: the set's
    hard members found where the corners do not bound it); all are drawn from a stream of the seed of their own, so the
    ``samples`` members that verification counts (and reports with the fraction passing and
    its one-sided Clopper-Pearson lower bound at ``confidence``) are independent of them. With
    ``min_pass_fraction`` that lower bound becomes a requirement. Fractions are written with
    ``%`` (``confidence: 95 %``, ``min_pass_fraction: 90 %``).
    """

    name: str | None = Field(default=None, pattern=r"^[A-Za-z0-9][A-Za-z0-9._+-]*$", max_length=80)
    perturb: Literal["gain", "pole_radius", "time_constant", "rounding", "interval"]
    amount: Percent | None = None
    digits: int | None = Field(default=None, ge=1, le=12)
    form: Literal["tf", "zpk"] | None = Field(default=None, description="rounding: the printed form whose digits are "
                                              "rounded (default: the form the plant file uses)")
    of: str | None = None
    samples: int = Field(default=200, ge=1, le=100_000)
    seed: int = Field(default=0, ge=0, le=2**32 - 1)
    design_samples: int = Field(default=0, ge=0, le=50)
    design_corners: bool = Field(default=False, description="gain, pole_radius, time_constant: the two extreme members "
                                 "(factor 1 - amount and 1 + amount) join synthesis too")
    design_pool: int = Field(default=0, ge=0, le=500, description="further members of the design stream, after the "
                             "design_samples: after each design the pool members it fails join synthesis (worst "
                             "first, a few per round) and the spec is solved again, a bounded number of rounds")
    confidence: Percent = 95.0
    min_pass_fraction: Percent | None = None

    @model_validator(mode="after")
    def _parameters(self):
        if self.perturb in ("gain", "pole_radius", "time_constant"):
            if self.amount is None or not 0 < self.amount < 100:
                raise ValueError(f"perturb: {self.perturb} needs amount between 0 and 100 %")
        elif self.amount is not None:
            raise ValueError(f"perturb: {self.perturb} takes no amount")
        if self.perturb == "rounding" and self.digits is None:
            raise ValueError("perturb: rounding needs digits (significant digits of the published coefficients)")
        if self.perturb != "rounding" and self.digits is not None:
            raise ValueError(f"perturb: {self.perturb} takes no digits")
        if self.perturb != "rounding" and self.form is not None:
            raise ValueError(f"perturb: {self.perturb} takes no form (form: names the printed form a rounding set "
                             "rounds)")
        if self.design_corners and self.perturb not in ("gain", "pole_radius", "time_constant"):
            raise ValueError("design_corners applies to perturb: gain, pole_radius or time_constant (a set with two "
                             "extremes)")
        if not 0 < self.confidence < 100:
            raise ValueError("confidence must be between 0 and 100 %")
        if self.min_pass_fraction is not None and not 0 < self.min_pass_fraction <= 100:
            raise ValueError("min_pass_fraction must be in (0, 100] %")
        return self

    @property
    def label(self) -> str:
        if self.name:
            return self.name
        if self.perturb in ("gain", "pole_radius", "time_constant"):
            what = f"{self.perturb}+-{self.amount:g}pct"
        elif self.perturb == "rounding":
            what = f"rounding-{self.digits}digits"
        else:
            what = "interval"
        return f"{self.of + '-' if self.of else ''}{what}"


class AmplitudeChecks(StrictModel):
    """Step requirements at every amplitude (:mod:`synth.amplitude`): on by default; off only with a reason.

    ``multiples``: the rungs of the ladder as multiples of the design's linear range (each above 1).
    """

    check: bool = True
    reason: str | None = Field(default=None, min_length=10, max_length=500)
    multiples: list[float] = Field(default=[1.2, 2.0, 4.0], min_length=1, max_length=6)

    @model_validator(mode="after")
    def _why(self):
        if not self.check and not self.reason:
            raise ValueError("amplitude checks are turned off only with a reason: write why the requirements need "
                             "not hold at other step sizes (reason: ...)")
        if any(not (1 < m <= 100) for m in self.multiples):
            raise ValueError("each multiple of the linear range must be above 1 (and at most 100)")
        if sorted(set(self.multiples)) != list(self.multiples):
            raise ValueError("multiples must be distinct and ascending")
        return self


Objective = Literal["fastest_settling", "itae", "iae", "ise", "effort", "load_iae"]


def family_union():
    """Discriminated union of every registered family's configuration model."""
    from ..families import REGISTRY
    models = tuple(f.config_model for f in REGISTRY.values())
    if len(models) == 1:
        return models[0]
    return Annotated[Union[models], Field(discriminator="family")]


class Spec(StrictModel):
    """A spec: what a loop must do, and the controller family that should do it.

    ``plant`` is the nominal model (the one a model-based controller carries inside:
    LQR observer, MPC prediction). ``plants`` lists every model the one controller must
    meet the requirements on (synthesis takes the worst case over them; verification
    reports each); the nominal plant defaults to the first of them and is always included.
    """

    description: str | None = None
    plant: str | None = None
    plants: list[str] | None = Field(default=None, min_length=1, max_length=20)
    uncertainty: list[UncertaintySet] = Field(default_factory=list, max_length=10)
    controller: family_union()  # type: ignore[valid-type]
    actuator: Actuator
    requirements: Requirements
    scenarios: list[Scenario] = Field(min_length=1, max_length=100)
    objective: Objective = "fastest_settling"
    amplitude_checks: AmplitudeChecks = AmplitudeChecks()
    computation_delay: int | str | None = Field(
        default=None, description="samples between measuring y_k and applying the controller's output: '1 sample', "
                                  "'2 samples', or a multiple of Ts such as '0.01 s' (the plant gets that much more "
                                  "input dead time)")
    compare_with: ReferenceController | None = None
    nominal: str | None = Field(
        default=None, pattern=r"^[A-Za-z0-9][A-Za-z0-9._-]*$", max_length=120,
        description="the spec (its file name without .yaml, in this spec's folder) of the nominal design of the same "
                    "plant: the certificate states the worst settling time this design gives up against its lock "
                    "(the price of robustness)")
    expect_infeasible: list[Literal["steady_state_reachability", "settling_time_physical_limit"]] = Field(
        default_factory=list, max_length=2,
        description="proofs of infeasibility this spec expects: steady_state_reachability (a reference level no "
                    "admissible voltage holds) or settling_time_physical_limit (the LP proves no input settles in "
                    "time); only the requirements a proof entails are excused, every other one must hold")

    @model_validator(mode="after")
    def _plants(self):
        if self.plant is None and not self.plants:
            raise ValueError("name the plant (plant: NAME) or the plants the controller must work on (plants: [...])")
        if self.plants and len(set(self.plants)) != len(self.plants):
            raise ValueError("plants must not repeat a name")
        labels = [u.label for u in self.uncertainty]
        if len(set(labels)) != len(labels):
            raise ValueError("uncertainty sets need distinct names (give each a name:)")
        return self

    @model_validator(mode="after")
    def _limits(self):
        names = [s.name for s in self.scenarios]
        dup = {n for n in names if names.count(n) > 1}
        if dup:
            raise ValueError(f"scenario names must be unique; repeated: {', '.join(sorted(dup))}")
        return self
