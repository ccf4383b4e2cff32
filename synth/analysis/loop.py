"""Analysis of the unity negative-feedback loop L = C G of a discrete plant and controller."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .margins import LoopMargins, loop_margins
from .peaks import LoopPeaks, UnmodelledDynamics, loop_peaks
from .stepinfo import StepMetrics, step_metrics

__all__ = ["LoopAnalysis", "analyze_loop", "closed_loop_poles"]


@dataclass(frozen=True)
class LoopAnalysis:
    """Everything the analysis of one loop yields.

    Attributes
    ----------
    closed_loop_poles : ndarray of complex
        Roots of den_C den_G + num_C num_G.
    stable : bool
        All closed-loop poles strictly inside the unit circle.
    margins : LoopMargins
        Margins over all crossovers.
    step : StepMetrics or None
        Unsaturated unit-step response metrics (5 % band); None when unstable.
    step_duration_s : float
        Length of the simulated step, s.
    peaks : LoopPeaks or None
        Mt, the balanced disk margin, the noise gain (and max |W T| when a weight was given).
    """

    closed_loop_poles: np.ndarray
    stable: bool
    margins: LoopMargins
    step: StepMetrics | None
    step_duration_s: float
    steady_state: float | None
    peaks: LoopPeaks | None = None

    def to_dict(self) -> dict:
        m = self.margins
        d = {
            "closed_loop_poles": [[float(p.real), float(p.imag)] for p in self.closed_loop_poles],
            "stable": self.stable,
            "phase_margin_deg": m.phase_margin_deg,
            "gain_crossover_hz": m.gain_crossover_hz,
            "crossovers": [c.to_dict() for c in m.crossovers],
            "gain_margin_db": m.gain_margin_db,
            "phase_crossover_hz": m.phase_crossover_hz,
            "phase_crossovers": [c.to_dict() for c in m.phase_crossovers],
            "peak_sensitivity": m.peak_sensitivity,
            "peak_sensitivity_hz": m.peak_sensitivity_hz,
            "sensitivity_disk_gain_range": list(m.sensitivity_disk_gain_range),
            "sensitivity_disk_phase_margin_deg": m.sensitivity_disk_phase_margin_deg,
        }
        if self.peaks is not None:
            d.update(self.peaks.to_dict())
        if self.step is not None:
            s = self.step
            d["step"] = {"overshoot_pct": s.overshoot_pct, "rise_time_s": _fin(s.rise_time_s),
                         "settling_time_s": _fin(s.settling_time_s), "peak_time_s": s.peak_time_s,
                         "steady_state": self.steady_state, "duration_s": self.step_duration_s}
        else:
            d["step"] = None
        return d


def _fin(x):
    return x if math.isfinite(x) else None


def _step_response(b, a, N: int) -> np.ndarray:
    """Unit-step response of b(z)/a(z) (equal lengths, a[0] != 0) over N samples, by the simulator's kernel."""
    from ..sim.closedloop import DiscreteSS, simulate, tf_to_ss
    G = tf_to_ss(b, a)
    if G.n == 0:
        return np.full(N, float(G.D))
    # an open-loop run: the plant driven by u = r = 1 (a two-input "controller" that passes the reference on)
    drive = DiscreteSS(np.zeros((1, 1)), np.zeros((1, 2)), np.zeros(1), np.array([1.0, 0.0]))
    return simulate(G, drive, np.arange(N), np.ones(N)).y


def closed_loop_poles(num_L, den_L) -> np.ndarray:
    """Poles of L/(1+L): roots of den_L + num_L (aligned to descending powers)."""
    n = max(len(num_L), len(den_L))
    a = np.zeros(n)
    a[n - len(den_L):] += den_L
    a[n - len(num_L):] += num_L
    a = np.trim_zeros(a, "f")
    return np.roots(a) if a.size > 1 else np.array([], complex)


def analyze_loop(plant_num, plant_den, ctrl_num, ctrl_den, Ts: float, band_hz=(0.0, math.inf),
                 settling_band_pct: float = 5.0, unmodelled: UnmodelledDynamics | None = None) -> LoopAnalysis:
    """Analyse the unity negative-feedback loop of plant G and controller C.

    Parameters
    ----------
    plant_num, plant_den : array_like
        Plant G(z), descending powers of z.
    ctrl_num, ctrl_den : array_like
        Controller C(z), descending powers of z (``[1], [1]`` for L = G).
    Ts : float
        Sample time, s.
    band_hz : tuple of float
        Identified band of the plant, Hz (crossovers outside it are flagged).
    settling_band_pct : float
        Settling band for the step metrics, % of the final value.
    unmodelled : UnmodelledDynamics, optional
        The weight of ``unmodelled_dynamics`` (with the top of ``band_hz``): ``peaks`` then holds max |W T|.

    Returns
    -------
    LoopAnalysis
    """
    numL = np.polymul(np.asarray(ctrl_num, float), np.asarray(plant_num, float))
    denL = np.polymul(np.asarray(ctrl_den, float), np.asarray(plant_den, float))
    if len(np.trim_zeros(numL, "f")) > len(np.trim_zeros(denL, "f")):
        raise ValueError("the loop C G is improper (more zeros than poles): it cannot be realised")
    poles = closed_loop_poles(numL, denL)
    stable = bool(poles.size == 0 or np.max(np.abs(poles)) < 1.0)
    # L evaluated as C times G (the expanded numL/denL lose digits near z = 1: analysis.margins.factors)
    margins = loop_margins((np.asarray(ctrl_num, float), np.asarray(plant_num, float)),
                           (np.asarray(ctrl_den, float), np.asarray(plant_den, float)), Ts, band_hz)
    peaks = loop_peaks(plant_num, plant_den, ctrl_num, ctrl_den, Ts, unmodelled,
                       band_hz[1] if band_hz is not None else None)
    step = None
    steady = None
    dur = 0.0
    if stable:
        # closed loop T = numL / (denL + numL); simulate long enough for its slowest pole
        n = max(len(numL), len(denL))
        a = np.zeros(n)
        a[n - len(denL):] += denL
        b = np.zeros(n)
        b[n - len(numL):] += numL
        rmax = float(np.max(np.abs(poles))) if poles.size else 0.0
        tau = -Ts / math.log(rmax) if 0 < rmax < 1 else Ts
        dur = float(min(max(20.0, 12 * tau), 2000.0))
        N = int(round(dur / Ts)) + 1
        a_full = a + b
        y = _step_response(b, a_full, N)
        t = np.arange(N) * Ts
        steady = float(np.sum(b) / np.sum(a_full)) if np.sum(a_full) != 0 else None
        if steady not in (None, 0.0):
            step = step_metrics(t, y, yss=steady, band_pct=settling_band_pct, target=1.0)
    return LoopAnalysis(poles, stable, margins, step, dur, steady, peaks)
