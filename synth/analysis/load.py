"""Load disturbances: the windows after each load event and the error metrics judged on them.

A load event steps the voltage added at the plant's input (after the saturation, README "One
sample of the closed loop"). Each event is judged from its sample k0 (the first with
t >= at - 1e-9) to the sample of the scenario's next event of any kind (reference, disturbance
or load; exclusive) or the end of the run, on the error e = r - y of the noise-free output:

* ``peak_error``: max |e| over the window (output unit);
* ``iae``: sum |e| * Ts over the window (output unit x s; the rectangle rule of the ``iae`` objective);
* ``recovery_time``: t_j - t_k0, j the first sample of the window from which |e| <= band holds to
  the window's end (0 when |e| never leaves the band; inf when it is outside the band at the
  window's last sample: not recovered).

The verifier and the batch evaluator call :func:`load_metrics` on their trajectories, so the
engine scores what verification checks.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["LoadWindow", "load_windows", "load_metrics"]


@dataclass(frozen=True)
class LoadWindow:
    """A load event: its index, sample range [k0, k1), time (s) and value (V)."""

    index: int
    k0: int
    k1: int
    at_s: float
    value: float


def load_windows(load_events, other_times, t: np.ndarray) -> tuple:
    """The window of every load event (see the module docstring).

    Parameters
    ----------
    load_events : sequence of (float, float)
        (at s, value V) in time order.
    other_times : sequence of float
        Times (s) of the scenario's reference and disturbance events.
    t : ndarray
        Sample times, s.

    Returns
    -------
    tuple of LoadWindow
    """
    eps = 1e-9
    times = sorted([float(a) for a, _ in load_events] + [float(a) for a in other_times])
    out = []
    for i, (at, value) in enumerate(load_events):
        k0 = int(np.searchsorted(t, at - eps))
        later = [a for a in times if a > at + eps]
        k1 = int(np.searchsorted(t, later[0] - eps)) if later else len(t)
        out.append(LoadWindow(i, k0, max(k1, min(k0 + 1, len(t))), float(at), float(value)))
    return tuple(out)


def load_metrics(t: np.ndarray, r: np.ndarray, y: np.ndarray, windows, Ts: float, band: float | None = None) -> dict:
    """Peak error, IAE and recovery time of every window, for every row of ``y``.

    Parameters
    ----------
    t : ndarray (N,)
        Sample times, s.
    r : ndarray (N,) or (1, N)
        Reference, output unit.
    y : ndarray (N,) or (K, N)
        Noise-free outputs, output unit.
    windows : sequence of LoadWindow
        Sample ranges into ``t`` (clipped to N).
    Ts : float
        Sample time, s.
    band : float, optional
        Recovery band, output unit (without it no recovery time).

    Returns
    -------
    dict
        ``peak_error``, ``iae``, ``recovery_time_s``: arrays (K, W); a row that is not finite in a
        window gets inf there.
    """
    y = np.atleast_2d(np.asarray(y, float))
    r = np.atleast_2d(np.asarray(r, float))
    K, N = y.shape
    W = len(windows)
    peak = np.zeros((K, W))
    iae = np.zeros((K, W))
    rec = np.zeros((K, W))
    for j, w in enumerate(windows):
        k0, k1 = min(w.k0, N), min(w.k1, N)
        if k1 <= k0:
            continue
        e = np.abs(r[:, k0:k1] - y[:, k0:k1])
        bad = ~np.all(np.isfinite(e), axis=1)
        peak[:, j] = np.where(bad, np.inf, np.max(np.where(np.isfinite(e), e, 0.0), axis=1))
        iae[:, j] = np.where(bad, np.inf, np.sum(np.where(np.isfinite(e), e, 0.0), axis=1) * Ts)
        if band is not None:
            out = ~(e <= band)  # NaN counts as outside
            any_out = np.any(out, axis=1)
            last = (k1 - k0 - 1) - np.argmax(out[:, ::-1], axis=1)  # the last sample outside the band
            rec_j = np.where(last + 1 < k1 - k0, t[np.minimum(k0 + last + 1, k1 - 1)] - t[k0], np.inf)
            rec[:, j] = np.where(any_out, rec_j, 0.0)
    return {"peak_error": peak, "iae": iae, "recovery_time_s": rec}
