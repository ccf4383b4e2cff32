"""Every requirement the tool knows, declared once.

The spec schema, the verifier, the batch evaluator of the synthesis engine, the proofs of
infeasibility, the conflict diagnosis, reports and JUnit all read this table: a new
requirement is one entry here (and its field in :mod:`synth.spec.schema`).

Each entry says where the requirement is checked (``scope``: per step of a scenario, per
scenario, or on the loop), its spec field, unit, direction (``max``: value <= limit,
``min``: value >= limit), which metric of the verification it reads, and whether a proof
that a reference level is unreachable entails its failure.

Definitions (the README's):

* ``overshoot``: STEPSPECS, max(0, (max e - S) / S) * 100, e the response from the level
  before the step, S the step (a negative step mirrored);
* ``undershoot``: max(0, -min e) / S * 100 (the response moving the wrong way first);
* ``rise_time``: 10 % to 90 % of S, each crossing interpolated between samples;
* ``settling_time``: the last exit from the band of +/- ``settling_band`` % of S,
  interpolated to the band edge;
* ``tracking_error``: max |r - y| from the first reference event to the end of the run;
* ``commanded_voltage``: max |u_cmd|, the controller's output before the saturation;
* ``saturated_time``: samples with the applied voltage at a limit, times Ts;
* ``closed_loop_stable``: the spectral radius of the full closed loop (plant and
  controller states) below 1;
* ``phase_margin``: the smallest |PM| over every gain crossover up to Nyquist;
* ``gain_margin``: the smallest |GM| over every phase crossover;
* ``peak_sensitivity``: Ms = max |1 / (1 + L)| over (0, Nyquist] (the distance of L from -1 is at
  least 1/Ms everywhere, which the phase margin at the crossovers alone does not say);
* ``crossover``: the highest frequency at which |L| >= 1 (the last gain crossover; the Nyquist
  frequency when |L| stays at or above 1 up to it): a loop that crosses over above the band the
  model was identified in relies on dynamics nobody measured;
* ``zero_steady_state_error``: |1 - T(1)| * 100 <= 1e-6 % (the exact DC gain of the loop);
* ``complementary_peak``: Mt = max |T| = max |L / (1 + L)| over (0, Nyquist] (L = C G broken at the plant
  input, C the feedback path);
* ``disk_margin``: the balanced (skew 0) disk margin alpha = 1 / max |(S - T) / 2| over (0, Nyquist],
  as its phase margin 2 atan(alpha / 2) in deg (its gain range, in dB, is
  +/- 20 log10((1 + alpha/2) / (1 - alpha/2)), unbounded above for alpha >= 2);
* ``noise_gain``: max |C S| = max |C / (1 + L)| over (0, Nyquist], V per output unit: the voltage a
  unit of measurement noise makes at the worst frequency;
* ``unmodelled_dynamics``: max |W T| over (0, Nyquist] with the multiplicative weight |W| = ``in_band``
  up to the top f_b of the plant's identified band, ``beyond`` from ``from`` x f_b on, log |W| linear
  in log f between; robust stability for every plant G (1 + Delta W), |Delta| <= 1, needs it < 1 (strict);
* ``input_noise_rms``: the rms voltage the sensor noise causes, noise_std * ||C S||_2 (the H2 norm of
  the linear loop from the measurement noise to the controller's output, :mod:`synth.analysis.noise`);
* ``peak_error``, ``iae``, ``recovery_time``: after each load event (a voltage step at the plant's input)
  until the next event of the scenario or its end: max |r - y|, the integral of |r - y| dt, and the time
  until |r - y| stays within ``recovery_band`` (:mod:`synth.analysis.load`); the worst over the events;
* ``qp_failures``: QP solves of an MPC that did not return "solved".
"""
from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Requirement", "REQUIREMENTS", "BY_NAME", "STEP", "SCENARIO", "LOOP", "SCENARIO_FIELDS", "SSE_TOL_PCT",
           "by_scope", "field_of"]


@dataclass(frozen=True)
class Requirement:
    """One requirement: name, spec field, unit, direction, scope, metric, and its report label."""

    name: str
    field: str | None
    unit: str
    kind: str
    scope: str
    metric: str
    label: str
    unreachable_entails: bool = False  # a proof that a level is unreachable excuses its failure there
    tightening: tuple = (None, 0.0)    # the NLP refine loop: the surrogate margin it widens, and by how much more


STEP, SCENARIO, LOOP = "step", "scenario", "loop"
SSE_TOL_PCT = 1e-6  # zero steady-state error up to rounding: |1 - T(1)| * 100 <= this

REQUIREMENTS = (
    Requirement("overshoot", "overshoot_max", "%", "max", STEP, "overshoot_pct", "overshoot", True, ("overshoot", 0.05)),
    Requirement("undershoot", "undershoot_max", "%", "max", STEP, "undershoot_pct", "undershoot", True),
    Requirement("rise_time", "rise_time_max", "s", "max", STEP, "rise_time_s", "10-90 % rise time", True,
                ("rise_time", 0.03)),
    Requirement("settling_time", "settling_time_max", "s", "max", STEP, "settling_time_s", "settling time", True,
                ("settling_time", 0.03)),
    Requirement("tracking_error", "tracking_error_max", "output", "max", SCENARIO, "tracking_error_max",
                "tracking error", True, ("tracking_error", 0.05)),
    Requirement("commanded_voltage", "commanded_voltage_max", "V", "max", SCENARIO, "u_cmd_peak_V",
                "commanded voltage", True),
    Requirement("saturated_time", "saturated_time_max", "s", "max", SCENARIO, "saturated_time_s",
                "time at a voltage limit", True),
    Requirement("closed_loop_stable", None, "max |pole|", "max", LOOP, "closed_loop_stable", "closed-loop stability",
                tightening=("phase_margin_deg", 0.0)),
    Requirement("phase_margin", "phase_margin_min", "deg", "min", LOOP, "min_abs_phase_margin_deg", "phase margin",
                tightening=("phase_margin_deg", 0.0)),
    Requirement("gain_margin", "gain_margin_min", "dB", "min", LOOP, "gain_margin_db", "gain margin"),
    Requirement("peak_sensitivity", "peak_sensitivity_max", "", "max", LOOP, "peak_sensitivity",
                "peak sensitivity Ms"),
    Requirement("crossover", "crossover_max", "Hz", "max", LOOP, "loop_gain_top_hz",
                "highest frequency with |L| >= 1"),
    Requirement("zero_steady_state_error", "zero_steady_state_error", "%", "max", LOOP, "steady_state_error",
                "zero steady-state error"),
    Requirement("qp_failures", None, "count", "max", SCENARIO, "qp_failures", "QP failures"),
    Requirement("input_noise_rms", "input_noise_rms_max", "V", "max", SCENARIO, "input_noise_rms_V",
                "rms voltage from sensor noise"),
    Requirement("peak_error", "peak_error_max", "output", "max", SCENARIO, "load_peak_error",
                "peak error after a load step"),
    Requirement("iae", "iae_max", "output s", "max", SCENARIO, "load_iae", "IAE after a load step"),
    Requirement("recovery_time", "recovery_time_max", "s", "max", SCENARIO, "load_recovery_time_s",
                "recovery time after a load step"),
    Requirement("complementary_peak", "complementary_peak_max", "", "max", LOOP, "complementary_peak",
                "complementary peak Mt"),
    Requirement("disk_margin", "disk_margin_min", "deg", "min", LOOP, "disk_margin_deg",
                "balanced disk margin (phase)"),
    Requirement("noise_gain", "noise_gain_max", "V/output", "max", LOOP, "noise_gain", "noise gain max |C S|"),
    Requirement("unmodelled_dynamics", "unmodelled_dynamics", "", "max", LOOP, "unmodelled_dynamics_peak",
                "robust stability max |W T| < 1"),
)

BY_NAME = {r.name: r for r in REQUIREMENTS}

# the limits a scenario may override (its own `requirements:` block)
SCENARIO_FIELDS = tuple(r.field for r in REQUIREMENTS if r.scope in (STEP, SCENARIO) and r.field)


def by_scope(scope: str) -> tuple:
    """The requirements checked per ``step``, per ``scenario`` or on the ``loop``."""
    return tuple(r for r in REQUIREMENTS if r.scope == scope)


def field_of(name: str) -> str | None:
    """The spec field of requirement ``name`` (None for built-in checks such as stability)."""
    return BY_NAME[name].field
