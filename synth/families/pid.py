"""PID family: the dissertation's discrete PID forms, tuned by a CasADi NLP.

Forms (error e to voltage u, sample time Ts, derivative filter T):

* ``zoh`` -- eq. (6-1): C(z) = Kc (Kp + Ki Ts/(z-1) + Kd (z-1)/(T (z - a))), a = exp(-Ts/T);
* ``tustin`` -- eq. (5-1) as printed: C(z) = Kc (Kp + Ki Ts/(z-1) + Kd (2/Ts)(z-1)/(z+1)).
  (The printed coefficients put the integrator in forward-Euler form and only the
  derivative in Tustin form; with Table 5-1's gains they reproduce (5-2), so the tool
  implements (5-1) exactly as printed.)

Both share one realisation with the integrator as a separate state, which is what
back-calculation anti-windup needs: the integrator input is e + Ka (u - u_cmd), Ka in
(output unit)/V as in Table 5-1.

Measurement filter (``measurement_filter: true`` or ``{time_constant: 20 ms}``; off by default):
y_f = F(z) y_m with F(s) = 1/(T_f s + 1)^2 in the form's discretisation (:func:`measurement_filter`:
ZOH equivalent for ``zoh``, bilinear for ``tustin``); the PID acts on r and y_f, the reference
unfiltered. Its two states follow the PID's (:func:`with_measurement_filter`), without
back-calculation; C(z) of the certificate is the filtered feedback path C F, so every margin is
of the loop C F G. T_f is searched in :func:`measurement_filter_box` or fixed.

Synthesis (``method: engine``, the default): the synthesis engine of
:mod:`synth.search.engine` over the gains, the filter time, the anti-windup and the setpoint
weights. ``method: nlp``: the gains are the variables of the CasADi NLP of
:mod:`synth.backends.casadi_nlp` (starts from a SIMC PI rule scaled to the phase margin),
refined by the synthesis stage's verify-and-tighten loop. ``method: classical`` is the
dissertation's procedure: tune for the time-domain requirements only, then scale Kc until
the phase margin equals the requirement.
"""
from __future__ import annotations

import math
import time
from dataclasses import replace
from typing import Literal

import numpy as np
from pydantic import Field, field_validator, model_validator

from ..analysis.margins import loop_margins
from ..analysis.loop import closed_loop_poles
from ..errors import SpecError
from ..problem import DesignProblem
from ..sim.closedloop import DiscreteSS
from ..quantities import Seconds
from ..search.evaluate import INFEASIBLE_BASE, ControllerBatch
from ..strict import StrictModel
from .scales import dominant_time_constant as _dominant_time_constant, plant_scales as _scales
from .base import (INVARIANT, SAT_FACTOR_MAX, Design, EngineOptions, Tightening, default_bound, engine_report,
                   run_engine, user_bound, warm_points)

__all__ = ["PIDConfig", "MeasurementFilter", "pid_tf", "pid_realization", "synthesize", "reference_design",
           "scale_to_phase_margin", "pid_batch", "pid_space", "synthesize_engine", "saturated_mode_factor",
           "measurement_filter", "measurement_filter_tf", "with_measurement_filter", "measurement_filter_box"]


class GainBounds(StrictModel):
    """Bounds on the effective gains Kc*Kp (V/unit), Kc*Ki (V/(unit s)), Kc*Kd (V s/unit)."""

    Kp: tuple[float, float] | None = None
    Ki: tuple[float, float] | None = None
    Kd: tuple[float, float] | None = None

    @model_validator(mode="after")
    def _order(self):
        for k in ("Kp", "Ki", "Kd"):
            b = getattr(self, k)
            if b is not None and not (math.isfinite(b[0]) and math.isfinite(b[1]) and b[0] < b[1]):
                raise ValueError(f"bounds of {k} must be [low, high] with low < high")
        return self


class TunedKa(StrictModel):
    """Anti-windup gain chosen by the optimiser within [min, max]."""

    min: float = Field(ge=0)
    max: float = Field(gt=0)

    @model_validator(mode="after")
    def _order(self):
        if not self.min < self.max:
            raise ValueError("anti_windup bounds in the wrong order")
        return self


class FilterRange(StrictModel):
    """Derivative-filter time constant T searched by the engine within [min, max]."""

    min: Seconds
    max: Seconds

    @model_validator(mode="after")
    def _order(self):
        if not 0 < self.min < self.max <= 10:
            raise ValueError("derivative_filter range must satisfy 0 < min < max <= 10 s")
        return self


class SetpointWeights(StrictModel):
    """Two-degree-of-freedom PID: u = Kp (b r - y) + Ki I(r - y) + Kd D(c r - y); a number is fixed, [low, high] searched.

    b = c = 1 is the error-driven PID of (6-1)/(5-1); c = 0 differentiates the measurement only (no
    derivative kick at a step of the reference); b < 1 softens the proportional kick. The loop's
    feedback path, and so every margin, does not depend on b and c.
    """

    b: float | tuple[float, float] = 1.0
    c: float | tuple[float, float] = 1.0

    @model_validator(mode="after")
    def _ranges(self):
        for k in ("b", "c"):
            v = getattr(self, k)
            lo, hi = v if isinstance(v, tuple) else (v, v)
            if not (0 <= lo <= hi <= 2):
                raise ValueError(f"setpoint weight {k} must lie in [0, 2] (a number, or [low, high] to search)")
        return self


class MeasurementFilter(StrictModel):
    """``measurement_filter: {time_constant: 20 ms}``: F(s) = 1/(T_f s + 1)^2 on y_m with T_f fixed (s)."""

    time_constant: Seconds = Field(description="T_f of F(s) = 1/(T_f s + 1)^2, s; at least Ts/10")

    @field_validator("time_constant")
    @classmethod
    def _positive(cls, v):
        if not (math.isfinite(v) and 0 < v <= 10):
            raise ValueError("measurement_filter time_constant must be in (0, 10] s")
        return v


class PIDConfig(StrictModel):
    """The ``controller:`` block of a PID spec.

    ``derivative_filter``: a time (fixed) or ``{min, max}`` (searched; by default from min(1 ms, Ts/4)
    to max(1 s, the plant's time scale), moved out when a design lands on a bound: :func:`pid_space`).
    ``anti_windup``: ``auto`` (default: the saturated-mode factor 1 - Ts Ka Kc Ki is searched
    in [0, 0.98]), a fixed Ka, or ``{min, max}`` (Ka searched); in every case the engine keeps
    the factor in [0, 1), so the integrator rests on the limit instead of over-correcting.
    ``measurement_filter``: ``false`` (default), ``true`` (F(s) = 1/(T_f s + 1)^2 on the measured
    output, T_f searched in :func:`measurement_filter_box`) or ``{time_constant: 20 ms}`` (fixed).
    """

    family: Literal["pid"]
    form: Literal["zoh", "tustin"] = "zoh"
    derivative_filter: Seconds | FilterRange = FilterRange(min=0.001, max=1.0)
    derivative: bool = True
    anti_windup: float | TunedKa | Literal["auto"] = "auto"
    gains: GainBounds = GainBounds()
    setpoint_weights: SetpointWeights = SetpointWeights()
    measurement_filter: bool | MeasurementFilter = Field(
        default=False, description="F(s) = 1/(T_f s + 1)^2 on the measured output: true (T_f searched in [Ts, "
        "max(tau, 10 Ts)]) or {time_constant} (fixed); false: none")
    method: Literal["engine", "nlp", "classical"] = "engine"
    engine: EngineOptions = EngineOptions()
    starts: int = Field(default=3, ge=1, le=10)
    max_refinements: int = Field(default=3, ge=0, le=10)
    settling_rounds: int = Field(default=2, ge=0, le=20)

    @model_validator(mode="after")
    def _checks(self):
        if isinstance(self.derivative_filter, float) and not 0 < self.derivative_filter <= 10:
            raise ValueError("derivative_filter must be in (0, 10] s")
        if isinstance(self.anti_windup, float) and self.anti_windup < 0:
            raise ValueError("anti_windup gain Ka must not be negative")
        if self.form == "tustin" and self.derivative and self.measurement_filter is not False:
            # the bilinear filter's double zero at z = -1 cancels the (5-1) derivative's pole there: the loop would
            # keep a mode on the unit circle that no feedback moves
            raise ValueError("form tustin with a measurement_filter needs derivative: false (the filter's zeros at "
                             "z = -1 cancel the derivative's pole there, leaving a closed-loop pole on the unit "
                             "circle); use form zoh for a filtered PID with a derivative")
        if self.method != "engine":
            sw = self.setpoint_weights
            if isinstance(sw.b, tuple) or isinstance(sw.c, tuple) or sw.b != 1.0 or sw.c != 1.0:
                raise ValueError(f"method {self.method} designs the error-driven PID: setpoint weights need the engine")
            if not isinstance(self.derivative_filter, float):
                raise ValueError(f"method {self.method} needs a fixed derivative_filter (a time, not a range)")
            if self.anti_windup == "auto":
                raise ValueError(f"method {self.method} needs anti_windup as a number or {{min, max}}, not auto")
            if self.measurement_filter is not False:
                raise ValueError(f"method {self.method} designs the PID without a measurement filter: the filter "
                                 "needs the engine")
        return self


def _filter(form: str, Ts: float, T: float) -> tuple[float, float]:
    """(a, g) of the derivative filter g (z-1)/(z-a)."""
    if form == "tustin":
        return -1.0, 2.0 / Ts
    return math.exp(-Ts / T), 1.0 / T


def pid_tf(Kc, Kp, Ki, Kd, Ts, T=0.01, form="zoh"):
    """C(z) = num/den of the PID, descending powers of z.

    Parameters
    ----------
    Kc : float
        Loop-gain scale (dimensionless).
    Kp, Ki, Kd : float
        Proportional (V/unit), integral (V/(unit s)) and derivative (V s/unit) gains.
    Ts, T : float
        Sample time and derivative filter time constant, s.
    form : {'zoh', 'tustin'}
        Eq. (6-1) or eq. (5-1).
    """
    a, g = _filter(form, Ts, T)
    zm1 = np.array([1.0, -1.0])
    if Kd == 0:
        return Kc * np.array([Kp, Ki * Ts - Kp]), zm1.copy()
    zma = np.array([1.0, -a])
    num = Kp * np.polymul(zm1, zma)
    num = np.polyadd(num, Ki * Ts * zma)
    num = np.polyadd(num, Kd * g * np.polymul(zm1, zm1))
    return Kc * num, np.polymul(zm1, zma)


def pid_realization(Kc, Kp, Ki, Kd, Ka, Ts, T=0.01, form="zoh", b=1.0, c=1.0):
    """State-space PID (states: integrator, derivative filter) and its anti-windup vector.

    With setpoint weights b = c = 1 the controller is error-driven (input r - y_m); otherwise
    it is the two-degree-of-freedom form u = Kc (Kp (b r - y) + Ki I(r - y) + Kd D(c r - y)),
    a two-input controller (inputs r, y_m). With Kd = 0 the derivative-filter state is left
    out, so no uncontrollable mode (the Tustin filter's pole at z = -1) is carried along.
    """
    a, g = _filter(form, Ts, T)
    two = not (b == 1.0 and c == 1.0)
    if Kd == 0:
        if not two:
            return (DiscreteSS(A=np.array([[1.0]]), B=np.array([Ts]), C=np.array([Kc * Ki]), D=float(Kc * Kp)),
                    np.array([Ts * Ka]))
        return (DiscreteSS(A=np.array([[1.0]]), B=np.array([[Ts, -Ts]]), C=np.array([Kc * Ki]),
                           D=np.array([Kc * Kp * b, -Kc * Kp])), np.array([Ts * Ka]))
    A = np.array([[1.0, 0.0], [0.0, a]])
    C = np.array([Kc * Ki, Kc * Kd * g * (a - 1)])
    if not two:
        return DiscreteSS(A=A, B=np.array([Ts, 1.0]), C=C, D=float(Kc * (Kp + Kd * g))), np.array([Ts * Ka, 0.0])
    B2 = np.array([[Ts, -Ts], [c, -1.0]])
    D2 = np.array([Kc * (Kp * b + Kd * g * c), -Kc * (Kp + Kd * g)])
    return DiscreteSS(A=A, B=B2, C=C, D=D2), np.array([Ts * Ka, 0.0])


# ---------------------------------------------------------------------------------------------------------------
# Measurement filter F(s) = 1/(T_f s + 1)^2 on y_m (``measurement_filter``)
# ---------------------------------------------------------------------------------------------------------------
def measurement_filter(form: str, Ts: float, Tf: float) -> DiscreteSS:
    """The PID's measurement filter F(s) = 1/(T_f s + 1)^2, discretised as the PID's form: y_m -> y_f.

    ``zoh`` (the form of (6-1), whose derivative filter is the ZOH equivalent of s/(T s + 1)): the
    exact zero-order-hold equivalent of F, states the two first-order stages of the cascade
    T_f x1' = y - x1, T_f x2' = x1 - x2 (x2 = y_f), with a = exp(-Ts/T_f), h = Ts/T_f::

        A = a [[1, 0], [h, 1]],  B = [1 - a, 1 - a - h a],  C = [0, 1],  D = 0

    (F(z) = ((1 - a - h a) z + a^2 - a + h a) / (z - a)^2: one sample of delay, as every ZOH
    equivalent of a strictly proper filter). ``tustin`` ((5-1), whose derivative is the bilinear
    map): the bilinear map of each stage, alpha = (2 T_f - Ts)/(2 T_f + Ts), beta = Ts/(2 T_f + Ts),
    stage x' = alpha x + (1 - alpha) v, output (1 - beta) x + beta v, so F(z) = (beta (z + 1)/(z - alpha))^2
    (a double zero at Nyquist). In both, each state is a stage's output and sits at y at rest (DC gain 1).

    Parameters
    ----------
    form : {'zoh', 'tustin'}
    Ts, Tf : float
        Sample time and filter time constant, s.

    Returns
    -------
    DiscreteSS
        Two states, input y_m and output y_f in the plant's output unit.
    """
    if form == "tustin":
        al, be = (2 * Tf - Ts) / (2 * Tf + Ts), Ts / (2 * Tf + Ts)
        A = np.array([[al, 0.0], [(1 - be) * (1 - al), al]])
        return DiscreteSS(A=A, B=np.array([1 - al, be * (1 - al)]), C=np.array([be * (1 - be), 1 - be]), D=be * be)
    a, h = math.exp(-Ts / Tf), Ts / Tf
    return DiscreteSS(A=np.array([[a, 0.0], [h * a, a]]), B=np.array([1 - a, 1 - a - h * a]), C=np.array([0.0, 1.0]),
                      D=0.0)


def measurement_filter_tf(form: str, Ts: float, Tf: float) -> tuple[np.ndarray, np.ndarray]:
    """F(z) = num/den of :func:`measurement_filter`, descending powers of z (dimensionless, F(1) = 1)."""
    if form == "tustin":
        al, be = (2 * Tf - Ts) / (2 * Tf + Ts), Ts / (2 * Tf + Ts)
        return be * be * np.array([1.0, 2.0, 1.0]), np.array([1.0, -2 * al, al * al])
    a, h = math.exp(-Ts / Tf), Ts / Tf
    return np.array([1 - a - h * a, a * a - a + h * a]), np.array([1.0, -2 * a, a * a])


def with_measurement_filter(ss: DiscreteSS, aw, filt: DiscreteSS) -> tuple[DiscreteSS, np.ndarray]:
    """The controller ``ss`` fed y_f = F y_m instead of y_m; the reference goes straight in.

    States [controller; filter] (the filter's states last), a two-input realisation (r, y_m)::

        A = [[Ap, Bpy Cf], [0, Af]],  Br = [Bpr; 0],  By = [Bpy Df; Bf],  C = [Cp, Dpy Cf],
        Dr = Dpr,  Dy = Dpy Df

    The back-calculation vector gets zeros on the filter states: the filter measures, it does not
    wind up, so while the voltage is clamped its poles stay where they are.

    Parameters
    ----------
    ss : DiscreteSS
        The PID, error-driven or two-input (r, y), V per output unit.
    aw : array_like
        Its back-calculation vector.
    filt : DiscreteSS
        The filter y_m -> y_f (:func:`measurement_filter`).

    Returns
    -------
    (DiscreteSS, ndarray)
        The filtered two-input controller and its back-calculation vector.
    """
    from ..sim.closedloop import two_input
    B2, D2 = two_input(ss)
    m, nf = ss.n, filt.n
    Af, Bf, Cf = (np.asarray(v, float) for v in (filt.A, filt.B, filt.C))
    Cf = Cf.reshape(nf)
    Df = float(filt.D)
    A = np.zeros((m + nf, m + nf))
    A[:m, :m] = np.asarray(ss.A, float).reshape(m, m)
    A[:m, m:] = np.outer(B2[:, 1], Cf)
    A[m:, m:] = Af.reshape(nf, nf)
    B = np.zeros((m + nf, 2))
    B[:m, 0] = B2[:, 0]
    B[:m, 1] = B2[:, 1] * Df
    B[m:, 1] = Bf.reshape(nf)
    C = np.concatenate([np.asarray(ss.C, float).reshape(m), D2[1] * Cf])
    D = np.array([D2[0], D2[1] * Df])
    # + 0.0: a product with a zero coefficient is -0.0 for a negative factor; the certificate shows 0
    return (DiscreteSS(A=A + 0.0, B=B + 0.0, C=C + 0.0, D=D + 0.0),
            np.concatenate([np.asarray(aw, float).reshape(m), np.zeros(nf)]))


def measurement_filter_box(problem: DesignProblem) -> tuple[float, float]:
    """(lower, upper) of the T_f the engine searches with ``measurement_filter: true``, s.

    From one sample time Ts (a faster filter does nothing a sampled loop can see) to the plant's
    slowest time constant tau of :func:`_scales` (a filter slower than the plant slows the loop
    below what the plant allows), and at least a decade: [Ts, max(tau, 10 Ts)]. Searched on a
    log scale, as the derivative filter.
    """
    _, tau = _scales(problem)
    return problem.Ts, max(tau, 10.0 * problem.Ts)


def _filter_time(cfg) -> float | None:
    """The spec's fixed T_f (s), or None (no filter, or a searched one)."""
    mf = cfg.measurement_filter
    return float(mf.time_constant) if isinstance(mf, MeasurementFilter) else None


def _design(problem, Kc, Kp, Ki, Kd, Ka, cfg_form, T, solver, method, b=1.0, c=1.0, Tf=None) -> Design:
    Ts = problem.Ts
    _, g = _filter(cfg_form, Ts, T)
    if abs(Kd * g) <= 1e-9 * max(abs(Kp), abs(Ki) * Ts, 1e-300):
        Kd = 0.0  # numerically zero: drop the derivative state rather than keep a near-cancelled mode
    ss, aw = pid_realization(Kc, Kp, Ki, Kd, Ka, Ts, T, cfg_form, b, c)
    num, den = pid_tf(Kc, Kp, Ki, Kd, Ts, T, cfg_form)
    if Tf is not None:  # the loop, and so every margin, is C F G: num/den is the filtered feedback path
        ss, aw = with_measurement_filter(ss, aw, measurement_filter(cfg_form, Ts, Tf))
        fnum, fden = measurement_filter_tf(cfg_form, Ts, Tf)
        c_nyq = float(abs(np.polyval(num, -1.0) / np.polyval(den, -1.0)))
        num, den = np.polymul(num, fnum), np.polymul(den, fden)
        f_nyq = float(abs(np.polyval(fnum, -1.0) / np.polyval(fden, -1.0)))
    params = {"form": cfg_form, "Kc": float(Kc), "Kp": float(Kp), "Ki": float(Ki), "Kd": float(Kd),
              "T": float(T), "Ka": float(Ka), "b": float(b), "c": float(c),
              "setpoint_weights": "u = Kc (Kp (b r - y) + Ki I(r - y) + Kd D(c r - y)); num/den: the feedback path",
              "saturated_mode_factor": saturated_mode_factor(Kc, Ki, Ka, Ts),
              "saturated_mode": "integrator factor per sample while the voltage is clamped, 1 - Ts Ka Kc Ki; "
                                "in [0, 1): relaxes onto the limit"}
    if Tf is not None:  # only a filtered PID carries these keys: every unfiltered certificate stays as it was
        disc = ("ZOH equivalent (the form of (6-1))" if cfg_form == "zoh"
                else "bilinear map of each stage (the form of (5-1))")
        params.update({
            "T_f": float(Tf),
            "measurement_filter": f"y_f = F y_m, F(s) = 1/(T_f s + 1)^2, {disc}; the PID acts on r and y_f (the "
                                  "reference is not filtered: it carries no sensor noise, and filtering it would "
                                  "only delay the setpoint response); num/den: C(z) F(z)",
            "state_order": ("integrator, " + ("derivative filter, " if ss.n == 4 else "")
                            + "measurement filter stage 1, measurement filter output y_f"),
            # what sample-to-sample noise on y_m puts on u, with and without the filter (V per output unit)
            "measurement_filter_noise": {"filter_gain_nyquist": f_nyq, "feedback_gain_nyquist_V_per_unit": c_nyq * f_nyq,
                                         "unfiltered_feedback_gain_nyquist_V_per_unit": c_nyq,
                                         # -3 dB of 1/(T_f s + 1)^2: (w T_f)^2 = sqrt(2) - 1
                                         "filter_bandwidth_hz": math.sqrt(math.sqrt(2) - 1) / (2 * math.pi * Tf)}})
    return Design("pid", params, ss, aw, num, den, solver, method)


def _min_pm_ok(problem, num, den, pm_req) -> bool:
    """Stable with every crossover at least ``pm_req`` deg from -1, on every member plant."""
    for plant in problem.members:
        numL = np.polymul(num, plant.num)
        denL = np.polymul(den, plant.den)
        p = closed_loop_poles(numL, denL)
        if p.size and np.max(np.abs(p)) >= 1:
            return False
        m = loop_margins(numL, denL, problem.Ts, plant.band_hz, f_min=1e-4)
        if m.min_abs_phase_margin_deg < pm_req:
            return False
    return True


def scale_to_phase_margin(problem: DesignProblem, num, den, pm_req: float) -> float | None:
    """Largest gain factor Kc (from below) for which Kc C G is stable with every crossover at least ``pm_req`` deg from -1.

    This is the dissertation's last tuning step (margin(mag, phase - 60, w)), done over all crossovers.
    Returns None if no factor in [1e-4, 1e4] works.
    """
    ks = np.logspace(-4, 4, 81)
    oks = [_min_pm_ok(problem, k * np.asarray(num), den, pm_req) for k in ks]
    if not any(oks):
        return None
    i = oks.index(True)
    j = i
    while j + 1 < len(ks) and oks[j + 1]:
        j += 1
    if j + 1 >= len(ks):
        return float(ks[j])
    lo, hi = math.log(ks[j]), math.log(ks[j + 1])
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        if _min_pm_ok(problem, math.exp(mid) * np.asarray(num), den, pm_req):
            lo = mid
        else:
            hi = mid
    return float(math.exp(lo))


def _parametrisation(problem: DesignProblem, cfg: PIDConfig, Ka_fixed: float | None):
    import casadi as cs  # the NLP methods only: importing CasADi is not free
    from ..backends.casadi_nlp import LoopParametrisation
    if problem.plant.open_loop != "stable":
        raise SpecError(f"method {problem.controller.method!r} scales the gains by the plant's DC gain, which "
                        f"{problem.plant.name!r} ({problem.plant.open_loop}) does not have in a useful form: use "
                        "method: engine")
    Ts = problem.Ts
    T = cfg.derivative_filter
    a, g = _filter(cfg.form, Ts, T)
    K = problem.plant.dc_gain
    sgn = 1.0 if K >= 0 else -1.0
    Kabs = max(abs(K), 1e-300)
    tau = _dominant_time_constant(problem)
    sp, si = 1.0 / Kabs, 1.0 / (Kabs * max(tau, Ts))
    sd = T / Kabs
    lb = [-20 * sp if sgn < 0 else 0.0, -200 * si if sgn < 0 else 0.0, -sp * 1.0]
    ub = [20 * sp if sgn > 0 else 0.0, 200 * si if sgn > 0 else 0.0, sp * 1.0]
    gb = cfg.gains
    for i, k in enumerate(("Kp", "Ki", "Kd")):
        b = getattr(gb, k)
        if b is not None:
            lb[i], ub[i] = b
    if not cfg.derivative:
        lb[2] = ub[2] = 0.0
    scale = [sp, si, max(sd, 1e-12)]
    tuned = Ka_fixed is None
    if tuned:
        lb.append(cfg.anti_windup.min)
        ub.append(cfg.anti_windup.max)
        scale.append(max(cfg.anti_windup.max, 1e-9))

    def realization(th):
        Kp, Ki, Kd = th[0], th[1], th[2]
        Ka = th[3] if tuned else Ka_fixed
        Ac = cs.SX(np.array([[1.0, 0.0], [0.0, a]]))
        Bc = cs.SX(np.array([Ts, 1.0]))
        Cc = cs.horzcat(Ki, Kd * g * (a - 1))
        Dc = Kp + Kd * g
        Baw = cs.vertcat(Ts * Ka, 0)
        return Ac, Bc, Cc, Dc, Baw

    def frequency_response(th, z):
        I = Ts / (z - 1)
        D = g * (z - 1) / (z - a)
        re = th[0] + th[1] * cs.DM(I.real) + th[2] * cs.DM(D.real)
        im = th[1] * cs.DM(I.imag) + th[2] * cs.DM(D.imag)
        return re, im

    par = LoopParametrisation(n=len(lb), scale=np.array(scale), lb=np.array(lb, float), ub=np.array(ub, float),
                              realization=realization, frequency_response=frequency_response)
    return par, tau, K


def _starts(problem, cfg, par, tau, K, Ka_fixed):
    """SIMC PI starts at several closed-loop time constants, each scaled to the phase margin."""
    ts_req = problem.requirements.settling_time_max or 5.0
    pm = problem.requirements.phase_margin_min
    out = []
    for tc in (ts_req / 8, ts_req / 4, ts_req / 2, ts_req)[: max(cfg.starts, 1) + 1]:
        Kp, Ki = tau / (K * tc), 1.0 / (K * tc)
        if pm is not None:
            num, den = pid_tf(1.0, Kp, Ki, 0.0, problem.Ts, cfg.derivative_filter, cfg.form)
            k = scale_to_phase_margin(problem, num, den, pm + 5.0)
            if k is None:
                continue
            k = min(k, 1.0)  # scale down to the margin, never up: the NLP does the pushing
            Kp, Ki = Kp * k, Ki * k
        x0 = [Kp, Ki, 0.0] + ([0.5 * (par.lb[3] + par.ub[3])] if Ka_fixed is None else [])
        x0 = list(np.clip(x0, par.lb, par.ub))
        if all(np.allclose(x0, o) for o in out) and out:
            continue
        out.append(x0)
        if len(out) >= cfg.starts:
            break
    if not out:
        out.append(list(np.clip([tau / (K * ts_req), 1 / (K * ts_req), 0.0]
                                + ([par.lb[3]] if Ka_fixed is None else []), par.lb, par.ub)))
    return out


def synthesize(problem: DesignProblem, tightening: Tightening = Tightening(), *, warm: Design | None = None,
               cache: dict | None = None) -> Design:
    """Tune a PID for ``problem``.

    Parameters
    ----------
    problem : DesignProblem
    tightening : Tightening
        Constraint margins from the verify-and-refine loop.
    warm : Design, optional
        A previous design to start from (the NLP's only start; the engine's local phase starts from it and its
        runners-up, the global phase only when they lead to nothing feasible).
    cache : dict, optional
        Keeps the built NLP between calls on the same problem (the refine loop passes one).

    Returns
    -------
    Design
        Parameters Kc, Kp, Ki, Kd (V/unit, V/(unit s), V s/unit), T (s), Ka (unit/V).
    """
    cfg: PIDConfig = problem.controller
    cache = {} if cache is None else cache
    if cfg.method == "engine":
        if "pid-engine" not in cache:
            cache["pid-engine"] = synthesize_engine(problem, cfg, warm)
        return cache["pid-engine"]
    Ka_fixed = None if isinstance(cfg.anti_windup, TunedKa) else float(cfg.anti_windup)
    classical = cfg.method == "classical"
    if "pid" not in cache:
        par, tau, K = _parametrisation(problem, cfg, Ka_fixed)
        from ..backends.casadi_nlp import LoopNLP
        cache["pid"] = (par, tau, K, LoopNLP(problem, par, phase_margin=not classical))
    par, tau, K, nlp = cache["pid"]
    if warm is not None:
        w = [warm.parameters["Kc"] * warm.parameters[k] for k in ("Kp", "Ki", "Kd")]
        if Ka_fixed is None:
            w.append(warm.parameters["Ka"])
        starts = [w]
    else:
        starts = _starts(problem, cfg, par, tau, K, Ka_fixed)
    res = nlp.solve(starts, tightening, settle_target=tightening.settling_target_s)
    th = res.theta
    Kp, Ki, Kd = (float(v) for v in th[:3])
    Ka = float(th[3]) if Ka_fixed is None else Ka_fixed
    Kc = 1.0
    solver = {"backend": "casadi/ipopt", "status": res.status, "success": res.success,
              "iterations": res.iterations, "wall_s": res.wall_s, "objective": res.objective,
              "constraints": res.n_constraints, "starts": res.starts}
    if classical and problem.requirements.phase_margin_min is not None:
        t0 = time.perf_counter()
        num, den = pid_tf(1.0, Kp, Ki, Kd, problem.Ts, cfg.derivative_filter, cfg.form)
        k = scale_to_phase_margin(problem, num, den, problem.requirements.phase_margin_min)
        Kc = k if k is not None else 1.0
        solver["phase_margin_scaling"] = {"Kc": Kc, "found": k is not None}
        solver["wall_s"] += time.perf_counter() - t0
    return _design(problem, Kc, Kp, Ki, Kd, Ka, cfg.form, cfg.derivative_filter, solver,
                   "classical (tune, then scale Kc to the phase margin)" if classical else "nlp")


def saturated_mode_factor(Kc, Ki, Ka, Ts) -> float:
    """1 - Ts Ka Kc Ki: how the back-calculated integrator evolves per sample while the voltage is clamped.

    In [0, 1) the integrator relaxes monotonically onto the limit; negative values
    over-correct every sample (the loop chatters just inside the limit); 1 or more is no
    anti-windup at all (it winds up).
    """
    return float(1.0 - Ts * Ka * Kc * Ki)


class PIDResponse:
    """C(z) = Kp + Ki Ts/(z-1) + Kd g (z-1)/(z-a) of a batch of PIDs, evaluated pointwise (exact).

    ``filt``: (n2, n1, n0, d1, d0) arrays of the measurement filters F(z) = (n2 z^2 + n1 z + n0)/(z^2 + d1 z + d0)
    (:func:`_filter_rows`); the response is then C F, the filtered loop's feedback path.
    """

    def __init__(self, Kp, Ki, Kd, a, g, Ts, filt=None):
        self.Kp, self.Ki, self.Kd, self.a, self.g, self.Ts = Kp, Ki, Kd, a, g, Ts
        self.filt = filt

    def at(self, rows, z):
        r = rows
        c = self.Kp[r] + self.Ki[r] * self.Ts / (z - 1.0) + self.Kd[r] * self.g[r] * (z - 1.0) / (z - self.a[r])
        if self.filt is None:
            return c
        n2, n1, n0, d1, d0 = (v[r] for v in self.filt)
        return c * (((n2 * z + n1) * z + n0) / ((z + d1) * z + d0))

    def grid(self, z):
        """(B, F): every controller at every point of ``z``."""
        zz = z[None, :]
        c = (self.Kp[:, None] + self.Ki[:, None] * (self.Ts / (zz - 1.0))
             + (self.Kd * self.g)[:, None] * (zz - 1.0) / (zz - self.a[:, None]))
        if self.filt is None:
            return c
        n2, n1, n0, d1, d0 = (v[:, None] for v in self.filt)
        return c * (((n2 * zz + n1) * zz + n0) / ((zz + d1) * zz + d0))


def _filter_rows(form: str, Ts: float, Tf: np.ndarray):
    """Per controller: the measurement filter's realisation (Af, Bf, Cf, Df) of :func:`measurement_filter` and
    the coefficients (n2, n1, n0, d1, d0) of F(z) = (n2 z^2 + n1 z + n0)/(z^2 + d1 z + d0), as arrays."""
    B = Tf.size
    Af = np.zeros((B, 2, 2))
    if form == "tustin":
        al, be = (2 * Tf - Ts) / (2 * Tf + Ts), Ts / (2 * Tf + Ts)
        Af[:, 0, 0] = Af[:, 1, 1] = al
        Af[:, 1, 0] = (1 - be) * (1 - al)
        Bf = np.stack([1 - al, be * (1 - al)], axis=1)
        Cf = np.stack([be * (1 - be), 1 - be], axis=1)
        Df = be * be
        coef = (be * be, 2 * be * be, be * be, -2 * al, al * al)
    else:
        a, h = np.exp(-Ts / Tf), Ts / Tf
        Af[:, 0, 0] = Af[:, 1, 1] = a
        Af[:, 1, 0] = h * a
        Bf = np.stack([1 - a, 1 - a - h * a], axis=1)
        Cf = np.stack([np.zeros(B), np.ones(B)], axis=1)
        Df = np.zeros(B)
        coef = (np.zeros(B), 1 - a - h * a, a * a - a + h * a, -2 * a, a * a)
    return Af, Bf, Cf, Df, coef


def pid_batch(Kp, Ki, Kd, T, Ka, Ts, form="zoh", b=1.0, c=1.0, Tf=None):
    """A :class:`~synth.search.evaluate.ControllerBatch` of PIDs (Kc = 1) in the realisation of :func:`pid_realization`.

    ``Tf`` (s, one per PID): each with the measurement filter of :func:`with_measurement_filter`
    (states: integrator, derivative filter, the filter's two stages).
    """
    Kp, Ki, Kd, T, Ka = (np.asarray(v, float) for v in (Kp, Ki, Kd, T, Ka))
    b = np.broadcast_to(np.asarray(b, float), Kp.shape)
    c = np.broadcast_to(np.asarray(c, float), Kp.shape)
    B = Kp.size
    if form == "tustin":
        # (5-1)'s derivative pole is z = -1; a row without a D term keeps the (then unobservable) state at z = 0
        # instead, as the design drops it: at -1 it would be a closed-loop pole on the unit circle
        a = np.where(Kd == 0.0, 0.0, -1.0)
        g = np.full(B, 2.0 / Ts)
    else:
        a = np.exp(-Ts / T)
        g = 1.0 / T
    A = np.zeros((B, 2, 2))
    A[:, 0, 0] = 1.0
    A[:, 1, 1] = a
    Br = np.stack([np.full(B, Ts), c], axis=1)
    By = np.stack([np.full(B, -Ts), np.full(B, -1.0)], axis=1)
    C = np.stack([Ki, Kd * g * (a - 1.0)], axis=1)
    D = Kp + Kd * g
    Baw = np.stack([Ts * Ka, np.zeros(B)], axis=1)
    if Tf is None:
        return ControllerBatch(A, Br, By, C, Kp * b + Kd * g * c, -D, Baw, PIDResponse(Kp, Ki, Kd, a, g, Ts))
    # the batched with_measurement_filter: the PID's y input fed by the filter's output
    Af, Bf, Cf, Df, coef = _filter_rows(form, Ts, np.broadcast_to(np.asarray(Tf, float), Kp.shape).copy())
    A4 = np.zeros((B, 4, 4))
    A4[:, :2, :2] = A
    A4[:, :2, 2:] = By[:, :, None] * Cf[:, None, :]
    A4[:, 2:, 2:] = Af
    Br4 = np.concatenate([Br, np.zeros((B, 2))], axis=1)
    By4 = np.concatenate([By * Df[:, None], Bf], axis=1)
    C4 = np.concatenate([C, -D[:, None] * Cf], axis=1)
    Baw4 = np.concatenate([Baw, np.zeros((B, 2))], axis=1)
    return ControllerBatch(A4, Br4, By4, C4, Kp * b + Kd * g * c, -D * Df, Baw4,
                           PIDResponse(Kp, Ki, Kd, a, g, Ts, coef))


def pid_space(problem: DesignProblem, cfg: PIDConfig):
    """The engine's box for a PID, and the map from its coordinates to gains.

    Coordinates (dimensionless, so one box fits a position loop in mm and a force loop in N):
    ``log10 |Kp| K0``, ``log10 |Ki| K0 tau``, ``asinh(Kd K0 / (1e-3 tau))`` (fine near zero,
    either sign), ``log10 T/s`` and the saturated-mode factor (or Ka). K0 is the plant's DC
    gain (its sign fixes the sign of Kp and Ki), tau its dominant time constant.
    """
    Ts = problem.Ts
    K, tau = _scales(problem)
    K0 = max(abs(K), 1e-300)
    sgn = 1.0 if K >= 0 else -1.0
    kd_unit = 1e-3 * tau / K0
    sw = cfg.setpoint_weights
    bw = sw.b if isinstance(sw.b, tuple) else (sw.b, sw.b)
    cw = sw.c if isinstance(sw.c, tuple) else (sw.c, sw.c)
    # the default filter range fits the plant: from a quarter sample (or 1 ms) to its time scale (or 1 s)
    t_lo, t_hi = min(1e-3, Ts / 4), max(1.0, tau)
    lo = np.array([-3.0, -3.0, -math.asinh(1e3), math.log10(t_lo), 0.0, bw[0], cw[0]])
    hi = np.array([2.0, 3.0, math.asinh(1e3), math.log10(t_hi), SAT_FACTOR_MAX, bw[1], cw[1]])
    names = ["log10 |Kp| K0", "log10 |Ki| K0 tau", "asinh(Kd K0 / (1e-3 tau))", "log10 T/s", "saturated-mode factor",
             "setpoint weight b", "setpoint weight c"]
    # what each bound is: the gains' and the filter's are the family's defaults (moved out, two decades of a gain
    # or one of the filter at a time, when a design lands on them), unless the spec sets them; the saturated-mode
    # factor's [0, 0.98] is an invariant, the setpoint weights' range the spec's
    two_decades = default_bound(2.0)
    kinds = [(two_decades, two_decades), (two_decades, two_decades),
             (default_bound(math.log(100.0)), default_bound(math.log(100.0))),
             (default_bound(1.0), default_bound(1.0)), (INVARIANT, INVARIANT),
             (user_bound(), user_bound()), (user_bound(), user_bound())]
    gb = cfg.gains
    if gb.Kp is not None:
        lo[0], hi[0] = sorted(math.log10(max(abs(v) * K0, 1e-300)) for v in gb.Kp)
        kinds[0] = (user_bound(), user_bound())
    if gb.Ki is not None:
        lo[1], hi[1] = sorted(math.log10(max(abs(v) * K0 * tau, 1e-300)) for v in gb.Ki)
        kinds[1] = (user_bound(), user_bound())
    if gb.Kd is not None:
        lo[2], hi[2] = (math.asinh(v / kd_unit) for v in gb.Kd)
        kinds[2] = (user_bound(), user_bound())
    if not cfg.derivative:
        lo[2] = hi[2] = 0.0
    if isinstance(cfg.derivative_filter, float):
        lo[3] = hi[3] = math.log10(cfg.derivative_filter)
    elif "derivative_filter" in cfg.model_fields_set:
        lo[3], hi[3] = math.log10(cfg.derivative_filter.min), math.log10(cfg.derivative_filter.max)
        kinds[3] = (user_bound(), user_bound())
    if cfg.form == "tustin" or not cfg.derivative:
        hi[3] = lo[3]  # the filter does not enter: (5-1) differentiates by Tustin, or there is no D term
    ka_mode = "factor"
    if isinstance(cfg.anti_windup, float):
        ka_mode = "fixed"
        lo[4] = hi[4] = cfg.anti_windup
        names[4] = "Ka"
    elif isinstance(cfg.anti_windup, TunedKa):
        ka_mode = "range"
        lo[4], hi[4] = cfg.anti_windup.min, cfg.anti_windup.max
        names[4] = "Ka"
        kinds[4] = (user_bound(), user_bound())

    def gains(X):
        X = np.atleast_2d(X)
        Kp = sgn * 10.0 ** X[:, 0] / K0
        Ki = sgn * 10.0 ** X[:, 1] / (K0 * tau)
        Kd = np.sinh(X[:, 2]) * kd_unit
        T = 10.0 ** X[:, 3]
        if ka_mode == "factor":
            Ka = (1.0 - X[:, 4]) / (Ts * Ki)
        else:
            Ka = X[:, 4].copy()
        return Kp, Ki, Kd, T, Ka, X[:, 5].copy(), X[:, 6].copy()

    ts_req = problem.requirements.settling_time_max or 5.0
    starts = []
    if problem.plant.open_loop != "stable":
        # Ziegler-Nichols from the ultimate gain and period (K0 = 1/Ku, Pu = 2 pi tau): Kp = 0.6 Ku,
        # Ti = Pu / 2, Td = Pu / 8, and the PI variant 0.45 Ku, Pu / 1.2; b, c and T in the middle
        for kp, ti, td in ((0.6, 0.5, 0.125), (0.45, 1 / 1.2, 0.0), (0.3, 1.0, 0.0625)):
            x = np.array([math.log10(kp), math.log10(kp / (ti * 2 * math.pi)),
                          math.asinh(kp * td * 2 * math.pi / 1e-3) if cfg.derivative else 0.0,
                          0.5 * (lo[3] + hi[3]), 0.5 * (lo[4] + hi[4]), 0.5 * (lo[5] + hi[5]), 0.5 * (lo[6] + hi[6])])
            starts.append(np.clip(x, lo, hi))
    for tc in (ts_req / 16, ts_req / 8, ts_req / 4, ts_req / 2):
        x = np.array([math.log10(tau / tc), math.log10(tau / tc), 0.0, 0.5 * (lo[3] + hi[3]), 0.5 * (lo[4] + hi[4]),
                      0.5 * (lo[5] + hi[5]), 0.5 * (lo[6] + hi[6])])
        starts.append(np.clip(x, lo, hi))
    if cfg.measurement_filter is not False:
        # one more coordinate, last, so an unfiltered PID's box (and design) is the one it always was
        fixed = _filter_time(cfg)
        flo, fhi = (fixed, fixed) if fixed is not None else measurement_filter_box(problem)
        lo, hi = np.append(lo, math.log10(flo)), np.append(hi, math.log10(fhi))
        names.append("log10 T_f/s")
        # the starts are tuned as unfiltered loops: the fastest filter is the closest to them
        starts = [np.append(x, lo[7]) for x in starts]
        # the filter's range is the family's unless the spec fixes it: its lower end, one sample, an invariant (a
        # faster filter filters nothing the sampling does not), its upper end moved out when a design lands on it
        kinds.append((INVARIANT, default_bound(1.0)) if fixed is None else (INVARIANT, INVARIANT))
    return names, lo, hi, gains, starts, ka_mode, kinds


def filter_times(X) -> np.ndarray | None:
    """T_f (s) of the engine's points X of a filtered PID's box (:func:`pid_space`), or None without the coordinate."""
    X = np.atleast_2d(X)
    return 10.0 ** X[:, 7] if X.shape[1] > 7 else None


def synthesize_engine(problem: DesignProblem, cfg: PIDConfig, warm: Design | None = None) -> Design:
    """``method: engine`` (the default): global then local search of the PID box on the exact requirements.

    Every candidate is scored by :class:`synth.search.evaluate.BatchEvaluator` on every member
    plant and scenario; the saturated-mode factor 1 - Ts Ka Ki is kept in [0, 1) (by the
    coordinates, or as a requirement when Ka is fixed). The best candidate is returned as a
    Design, the runners-up as its ``alternatives``, for the synthesis stage to verify exactly;
    the certificate records the box, the budgets, the seed and the evaluation counts.
    """
    Ts = problem.Ts
    names, lo, hi, gains, starts, ka_mode, kinds = pid_space(problem, cfg)

    def batch_of(X):
        Kp, Ki, Kd, T, Ka, b, c = gains(X)
        extra = np.zeros(len(Kp))
        if ka_mode != "factor":  # a fixed or ranged Ka: the factor 1 - Ts Ka Ki must land in [0, 1)
            lam = 1.0 - Ts * Ka * Ki
            extra = np.where(lam < 0, -lam, np.where(lam >= 1.0, lam - 1.0 + 1e-3, 0.0))
            # Ka = 0 is no back-calculation at all, the user's choice (a loop that never saturates): its factor is
            # 1 by definition, not a fault, and verification holds such a design to nothing about it
            extra = np.where(Ka == 0.0, 0.0, extra)
        return pid_batch(Kp, Ki, Kd, T, Ka, Ts, cfg.form, b, c, filter_times(X)), extra

    parts = []
    if lo[2] < 0 < hi[2]:
        # the D term's two signs are two controllers: with Kd < 0 and a slow filter it is a lag network, with
        # Kd > 0 and a fast one a lead; their basins are far apart, so the best of each half is refined
        a_hi, b_lo = hi.copy(), lo.copy()
        a_hi[2], b_lo[2] = 0.0, 0.0
        parts = [(lo, a_hi), (b_lo, hi)]
    res, settings, box = run_engine(problem, names, lo, hi, batch_of, cfg.engine, starts, parts, kinds,
                                    warm_points(warm, len(names)))
    designs = []
    K0, tau = _scales(problem)
    for merit, x in [(res.merit, res.x)] + [(m, x) for m, x in res.archive_best[1:6] if m < INFEASIBLE_BASE]:
        Kp, Ki, Kd, T, Ka, b, c = (float(v[0]) for v in gains(x[None, :]))
        tf = filter_times(x)
        if tf is not None and _filter_time(cfg) is not None:
            tf = [_filter_time(cfg)]  # the spec's time exactly, not through its log10
        solver = engine_report(res, settings, box, x, merit, problem, K0=K0, tau_s=tau, Ts=Ts,
                               anti_windup=ka_mode, form=cfg.form)
        designs.append(_design(problem, 1.0, Kp, Ki, Kd, Ka, cfg.form, T, solver, "engine", b, c,
                               None if tf is None else float(tf[0])))
    # the synthesis stage verifies them exactly in this order and keeps the first that passes
    return replace(designs[0], alternatives=tuple(designs[1:]))


def reference_design(problem: DesignProblem, ref) -> Design:
    """A published controller (``compare_with``) as a Design the verifier can run."""
    from ..sim.closedloop import tf_to_ss
    if ref.pid is not None:
        p = ref.pid
        return _design(problem, p.Kc, p.Kp, p.Ki, p.Kd, p.Ka, p.form, p.T, {"backend": "published"}, "published")
    ss = tf_to_ss(ref.num, ref.den)
    return Design("published", {"num": list(ref.num), "den": list(ref.den)}, ss, np.zeros(ss.n),
                  np.asarray(ref.num, float), np.asarray(ref.den, float), {"backend": "published"}, "published")
