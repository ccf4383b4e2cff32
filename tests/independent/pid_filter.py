"""The PID's measurement filter F(s) = 1/(T_f s + 1)^2, rebuilt from its definition (no synth import).

A certificate of a filtered PID (``T_f`` in its controller entry) claims u = Kc (Kp (b r - y_f) +
Ki I(r - y_f) + Kd D(c r - y_f)) with y_f = F(z) y_m and the reference unfiltered, F discretised as
the PID's form (README, spec ``controller.measurement_filter``):

* ``zoh``: the step-invariant (zero-order-hold) equivalent. Derived here from the sampled step
  response of F, s(t) = 1 - (1 + t/T_f) exp(-t/T_f): with a = exp(-Ts/T_f), h = Ts/T_f,
  Z{s(k Ts)} = z/(z-1) - z/(z-a) - h a z/(z-a)^2 and F(z) = (1 - 1/z) Z{s(k Ts)}, i.e.
  F(z) = 1 - (z-1)/(z-a) - h a (z-1)/(z-a)^2;
* ``tustin``: s = (2/Ts)(z-1)/(z+1) substituted into 1/(T_f s + 1)^2.

The checker then compares the feedback path Kc (Kp + Ki I + Kd D) F with the realisation, the
reference path (unfiltered) as before, and the modes: a PID mode lambda takes r and y_m in the
ratio weight / F(lambda) (its left eigenvector sees y_m through the filter), a filter mode (pole
a, resp. (2 T_f - Ts)/(2 T_f + Ts)) does not take r at all.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["filter_response", "filter_feedthrough", "filter_pole", "check_filter_spec", "mode_weight",
           "check_filter_poles", "check_filter_noise"]

LD = np.longdouble


def filter_response(form: str, Ts: float, Tf: float, z) -> np.ndarray:
    """F(z) of the measurement filter (dimensionless), extended precision, from the definitions above."""
    z = np.asarray(z)
    if form == "tustin":  # 1/(T_f s + 1)^2 at s = (2/Ts)(z-1)/(z+1), times (z+1)^2/(z+1)^2: finite at z = -1
        return (z + 1) ** 2 / (LD(Tf) * (LD(2) / LD(Ts)) * (z - 1) + (z + 1)) ** 2
    a = np.exp(-LD(Ts) / LD(Tf))
    h = LD(Ts) / LD(Tf)
    return 1 - (z - 1) / (z - a) - h * a * (z - 1) / (z - a) ** 2


def filter_feedthrough(form: str, Ts: float, Tf: float) -> float:
    """lim F(z), z -> infinity: the share of this sample's y_m in y_f (0 for zoh: one sample of delay)."""
    if form == "tustin":
        return float((Ts / (2 * Tf + Ts)) ** 2)  # 1/(T_f (2/Ts) + 1)^2: s -> 2/Ts at z -> inf
    return 0.0  # 1 - 1 - 0 of the zoh formula


def filter_pole(form: str, Ts: float, Tf: float) -> float:
    """The filter's double pole, z."""
    return (2 * Tf - Ts) / (2 * Tf + Ts) if form == "tustin" else math.exp(-Ts / Tf)


def check_filter_spec(cx, where: str, spec_mf, T_f, Ts: float, quantity) -> None:
    """The certificate's T_f against the spec's ``measurement_filter`` (absent/false: no filter at all).

    ``true``: T_f searched, within [Ts, +inf) (the engine's box starts at one sample); a
    ``{time_constant}``: that time exactly; never below Ts/10.
    """
    if spec_mf in (None, False):
        if T_f is not None:
            cx.problem(where, f"T_f = {T_f!r} s although the spec has no measurement_filter")
        return
    if T_f is None:
        cx.problem(where, f"the spec asks for measurement_filter {spec_mf!r}, the certificate has no T_f")
        return
    T_f = float(T_f)
    if isinstance(spec_mf, dict):
        cx.close(where, "T_f (spec measurement_filter.time_constant)", quantity(spec_mf["time_constant"], "s"), T_f,
                 rtol=1e-12, atol=0)
    elif not T_f >= Ts * (1 - 1e-12):
        cx.fail(where, "T_f within the searched box [Ts, ...] s", Ts, T_f)
    if not (math.isfinite(T_f) and T_f >= Ts / 10):
        cx.fail(where, "T_f >= Ts/10", Ts / 10, T_f)


def mode_weight(form: str, Ts: float, Tf: float, lam: complex, weight: float):
    """Expected -w Br / w By of a mode of the filtered PID: ``weight`` / F(lambda) for a PID mode, 0 for a filter mode.

    Returns (expected ratio, True when it is a filter mode). A filter mode is an eigenvalue within
    1e-6 of the double pole (a double pole is computed only to about sqrt(eps)).
    """
    pf = filter_pole(form, Ts, Tf)
    if abs(complex(lam) - pf) <= 1e-6 * max(1.0, abs(pf)):
        return 0.0, True
    F = complex(filter_response(form, Ts, Tf, np.array([complex(lam)], dtype=np.clongdouble))[0])
    r = weight / F
    return (r.real if abs(r.imag) <= 1e-15 * abs(r) else r), False


def check_filter_poles(cx, where: str, ev, want: list, form: str, Ts: float, Tf: float) -> None:
    """Eigenvalues ``ev`` of the clamped controller A - aw C: ``want`` (the PID's, to 1e-9) and the filter's double pole.

    The two eigenvalues nearest the double pole must average to it within 1e-9 (their mean is
    well conditioned) and each lie within 1e-6 of it (a defective pair splits by about sqrt(eps)).
    """
    from scipy.optimize import linear_sum_assignment
    ev = np.asarray(ev, complex)
    pf = filter_pole(form, Ts, Tf)
    if ev.size != len(want) + 2:
        cx.fail(where, "eigenvalues of A - anti_windup C: count (PID and filter)", len(want) + 2, ev.size)
        return
    order = np.argsort(np.abs(ev - pf))
    pair, rest = ev[order[:2]], ev[order[2:]]
    mean_off = float(abs(pair.mean() - pf))
    split = float(np.max(np.abs(pair - pf)))
    if mean_off > 1e-9 or split > 1e-6:
        cx.fail(where, "measurement filter poles of A - anti_windup C (mean, spread from the double pole)",
                [complex(v) for v in pair], pf, "mean within 1e-9, each within 1e-6")
    if rest.size:
        Dm = np.abs(rest[:, None] - np.asarray(want, complex)[None, :])
        ii, jj = linear_sum_assignment(Dm)
        dd = float(np.max(Dm[ii, jj]))
        if dd > 1e-9:
            cx.fail(where, "eigenvalues of A - anti_windup C (clamped controller) vs {1 - Ts Ka Kc Ki, filter pole}",
                    [complex(v) for v in rest], want, "tol 1e-9")


def check_filter_noise(cx, where: str, c: dict, form: str, Ts: float, Tf: float, C_pid_nyquist: complex) -> None:
    """``measurement_filter_noise`` of the entry: |F(-1)|, |C(-1)| and |C F(-1)| (V per output unit), and the
    filter's -3 dB frequency 1/(2 pi T_f) sqrt(sqrt(2) - 1), Hz, recomputed (1e-9 relative)."""
    rec = c.get("measurement_filter_noise")
    if not isinstance(rec, dict):
        cx.problem(where, "a filtered PID without measurement_filter_noise")
        return
    fn = abs(complex(filter_response(form, Ts, Tf, np.array([-1.0 + 0j], dtype=np.clongdouble))[0]))
    cn = abs(complex(C_pid_nyquist))
    for k, v in (("filter_gain_nyquist", fn), ("unfiltered_feedback_gain_nyquist_V_per_unit", cn),
                 ("feedback_gain_nyquist_V_per_unit", cn * fn),
                 ("filter_bandwidth_hz", math.sqrt(math.sqrt(2) - 1) / (2 * math.pi * Tf))):
        cx.close(where, f"measurement_filter_noise.{k}", v, rec.get(k), rtol=1e-9, atol=1e-12)
