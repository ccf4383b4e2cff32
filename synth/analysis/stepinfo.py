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

import numba
import numpy as np

__all__ = ["StepMetrics", "step_metrics", "window_metrics", "WINDOW_COLUMNS"]

WINDOW_COLUMNS = ("overshoot_pct", "undershoot_pct", "rise_time_s", "settling_time_s")  # window_metrics' out[..., c]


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


@numba.njit(cache=True)
def _core(t, y, yss, band_pct):
    """STEPSPECS on one response: (overshoot %, rise s, settling s, peak time s, peak, undershoot %).

    The one implementation of the step metrics: :func:`step_metrics` and the batch
    evaluator (:func:`window_metrics`) both call it. ``y`` is measured from the level
    before the step; a negative step is mirrored here.
    """
    n = y.shape[0]
    sign = 1.0
    if yss < 0:
        sign = -1.0
        yss = -yss
    # rise time: 10 % and 90 % crossings, each interpolated between the sample before and the first at or past it
    tr = np.inf
    a = -1
    b = -1
    for k in range(n):
        v = sign * y[k]
        if a < 0 and v >= yss / 10:
            a = k
        if b < 0 and v >= 9 * yss / 10:
            b = k
            break
    if a > 0 and b >= 0:
        ya0, ya1 = sign * y[a - 1], sign * y[a]
        yb0, yb1 = sign * y[b - 1], sign * y[b]
        t1 = t[a - 1] + (yss / 10 - ya0) / (ya1 - ya0) * (t[a] - t[a - 1])
        t2 = t[b - 1] + (9 * yss / 10 - yb0) / (yb1 - yb0) * (t[b] - t[b - 1])
        tr = t2 - t1
    # settling: the last sample outside the band, interpolated to the band edge towards the next one
    w = abs(yss * band_pct / 100)
    last = -1
    for k in range(n - 1, -1, -1):
        if abs(sign * y[k] - yss) > w:
            last = k
            break
    t_step = 0.0 if t[0] <= 0 else t[0]
    if last < 0:
        ts = t_step
    elif last == n - 1:
        ts = np.inf
    else:
        yk, yk1 = sign * y[last], sign * y[last + 1]
        if yk > yss:
            alpha = (yk - (1 + band_pct / 100) * yss) / (yk - yk1)
        else:
            alpha = ((1 - band_pct / 100) * yss - yk) / (yk1 - yk)
        ts = t[last] + alpha * (t[last + 1] - t[last])
    if np.isfinite(ts):
        ts = max(ts - t_step, 0.0)
    kp = 0
    ymin = sign * y[0]
    for k in range(n):
        if sign * y[k] > sign * y[kp]:
            kp = k
        if sign * y[k] < ymin:
            ymin = sign * y[k]
    os_ = max(0.0, (sign * y[kp] - yss) / yss) * 100
    us = max(0.0, -ymin) / yss * 100
    return os_, tr, ts, t[kp] - t_step, y[kp], us


@numba.njit(cache=True, parallel=True)
def window_metrics(t, y, k0, k1, start, size, band_pct, out):
    """STEPSPECS of every step window of a batch of runs of one scenario.

    Parameters
    ----------
    t : ndarray (N,)
        Sample times, s.
    y : ndarray (B, N)
        Outputs of B runs.
    k0, k1 : ndarray of int (W,)
        Each window's first sample (the step) and end (exclusive).
    start, size : ndarray (W,)
        Level before each step and the step size (output unit).
    band_pct : float
        Settling band, % of the step size.
    out : ndarray (B, W, 4)
        Filled with overshoot (%), undershoot (%), rise time (s), settling time (s), measured as
        :func:`step_metrics` does in verification: from the sample before the step, times
        relative to the step sample.
    """
    B = y.shape[0]
    for i in numba.prange(B):
        for j in range(k0.shape[0]):
            ka = k0[j] - 1 if k0[j] > 0 else k0[j]
            tt = t[ka:k1[j]] - t[k0[j]]
            yy = y[i, ka:k1[j]] - start[j]
            if tt.shape[0] < 2:
                for c in range(4):
                    out[i, j, c] = np.nan
                continue
            r = _core(tt, yy, size[j], band_pct)
            out[i, j, 0] = r[0]
            out[i, j, 1] = r[5]
            out[i, j, 2] = r[1]
            out[i, j, 3] = r[2]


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
    t = np.ascontiguousarray(np.asarray(t, float).ravel())
    y = np.ascontiguousarray(np.asarray(y, float).ravel())
    if t.shape != y.shape or t.size < 2:
        raise ValueError("t and y must be vectors of the same length (at least 2)")
    if yss is None:
        yss = float(y[-1])
    if yss == 0:
        raise ValueError("the final value yss must be nonzero")
    tgt = yss if target is None else target
    with np.errstate(over="ignore", invalid="ignore"):  # a diverged run's error is inf (or nan), not a warning
        sse = float((tgt - y[-1]) / tgt * 100.0) if tgt != 0 else float("nan")
    os_, tr, ts, tp, peak, us = _core(t, y, float(yss), float(band_pct))
    return StepMetrics(overshoot_pct=float(os_), rise_time_s=float(tr), settling_time_s=float(ts),
                       peak_time_s=float(tp), peak=float(peak), final_value=float(y[-1]),
                       steady_state_error_pct=sse, undershoot_pct=float(us))
