"""Step-response metrics by the dissertation's STEPSPECS definitions (Appendix B, line 1283).

Rise time: 10 % to 90 % of the final value, each crossing located by linear
interpolation between the sample before and the first sample at or past the level.
Settling time: the last sample outside the band +/- ``band_pct`` % of the final value,
interpolated to the band edge between it and the next sample. Overshoot:
``max(0, (max(y) - yss) / yss) * 100``. A negative step is mirrored first.

Where STEPSPECS would raise ("Not Enough Data"), these functions return ``inf``
(the response has not risen, or has not settled, inside the data) so that a
requirement check fails with a number instead of an exception.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["StepMetrics", "step_metrics"]


@dataclass(frozen=True)
class StepMetrics:
    """Metrics of one step response; times in s from the step, overshoot in %."""

    overshoot_pct: float
    rise_time_s: float
    settling_time_s: float
    peak_time_s: float
    peak: float
    final_value: float
    steady_state_error_pct: float
    undershoot_pct: float

    def to_dict(self) -> dict:
        return {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in self.__dict__.items()}


def step_metrics(t, y, yss: float | None = None, band_pct: float = 2.0, target: float | None = None) -> StepMetrics:
    """STEPSPECS metrics of a step response.

    Parameters
    ----------
    t : array_like
        Times, s. The step is at t = 0; samples before it (t < 0, at the old level) may be included.
    y : array_like
        Response, measured from the level before the step.
    yss : float, optional
        Final value the metrics refer to; ``y[-1]`` when omitted (as in STEPSPECS).
    band_pct : float
        Settling band, % of ``yss`` (STEPSPECS default 2 %).
    target : float, optional
        Commanded step size; the steady-state error is ``(target - y[-1]) / target`` in %.
        Defaults to ``yss``.

    Returns
    -------
    StepMetrics
    """
    t = np.asarray(t, float).ravel()
    y = np.asarray(y, float).ravel()
    if t.shape != y.shape or t.size < 2:
        raise ValueError("t and y must be vectors of the same length (at least 2)")
    if yss is None:
        yss = float(y[-1])
    if yss == 0:
        raise ValueError("the final value yss must be nonzero")
    tgt = yss if target is None else target
    sse = float((tgt - y[-1]) / tgt * 100.0) if tgt != 0 else float("nan")
    final = float(y[-1])
    sign = 1.0
    if yss < 0:
        sign = -1.0
        y = -y
        yss = -yss
    # rise time
    tr = math.inf
    i1 = np.flatnonzero(y >= yss / 10)
    i2 = np.flatnonzero(y >= 9 * yss / 10)
    if i1.size and i2.size and i1[0] > 0:
        a, b = i1[0], i2[0]
        t1 = t[a - 1] + (yss / 10 - y[a - 1]) / (y[a] - y[a - 1]) * (t[a] - t[a - 1])
        t2 = t[b - 1] + (9 * yss / 10 - y[b - 1]) / (y[b] - y[b - 1]) * (t[b] - t[b - 1])
        tr = float(t2 - t1)
    # settling time
    out = np.flatnonzero(np.abs(y - yss) > abs(yss * band_pct / 100))
    if out.size == 0:
        ts = 0.0 if t[0] <= 0 else float(t[0])
    elif out[-1] == y.size - 1:
        ts = math.inf
    else:
        k = out[-1]
        if y[k] > yss:
            alpha = (y[k] - (1 + band_pct / 100) * yss) / (y[k] - y[k + 1])
        else:
            alpha = ((1 - band_pct / 100) * yss - y[k]) / (y[k + 1] - y[k])
        ts = float(t[k] + alpha * (t[k + 1] - t[k]))
    t_step = 0.0 if t[0] <= 0 else float(t[0])
    ts = max(ts - t_step, 0.0) if math.isfinite(ts) else ts
    kp = int(np.argmax(y))
    os_ = float(max(0.0, (y[kp] - yss) / yss) * 100)
    us = float(max(0.0, -np.min(y)) / yss * 100)
    return StepMetrics(overshoot_pct=os_, rise_time_s=tr, settling_time_s=ts, peak_time_s=float(t[kp] - t_step),
                       peak=sign * float(y[kp]), final_value=final,
                       steady_state_error_pct=sse, undershoot_pct=us)
