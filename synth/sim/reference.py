"""Reference profiles: steps at given times, ramps, and piecewise sequences of both."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["ReferenceEvent", "reference_signal", "step_windows", "StepWindow"]


@dataclass(frozen=True)
class ReferenceEvent:
    """At ``at_s`` the reference moves to ``value``: at once (a step) or linearly over ``ramp_s`` seconds."""

    at_s: float
    value: float
    ramp_s: float = 0.0


@dataclass(frozen=True)
class StepWindow:
    """A step inside a profile: from ``start`` to ``value`` at sample ``k0``, judged until sample ``k1`` (exclusive)."""

    index: int
    k0: int
    k1: int
    start: float
    value: float

    @property
    def size(self) -> float:
        return self.value - self.start


def reference_signal(events, t: np.ndarray, initial: float = 0.0) -> np.ndarray:
    """Sample a piecewise profile at times ``t`` (s).

    A step at ``at_s`` takes effect at the first sample with t >= at_s; a ramp
    starts from the level reached at ``at_s`` and reaches ``value`` at ``at_s + ramp_s``.
    """
    r = np.full(t.shape, float(initial))
    level = float(initial)
    eps = 1e-9
    for ev in sorted(events, key=lambda e: e.at_s):
        if ev.ramp_s > 0:
            frac = np.clip((t - ev.at_s) / ev.ramp_s, 0.0, 1.0)
            mask = t >= ev.at_s - eps
            r[mask] = level + (ev.value - level) * frac[mask]
        else:
            r[t >= ev.at_s - eps] = ev.value
        level = ev.value
    return r


def step_windows(events, t: np.ndarray, initial: float = 0.0) -> list[StepWindow]:
    """The steps of a profile with the sample range over which each is judged.

    A step is judged from its sample to the sample before the next event (or the
    end of the run); ramps are not steps.
    """
    evs = sorted(events, key=lambda e: e.at_s)
    out = []
    level = float(initial)
    eps = 1e-9
    for i, ev in enumerate(evs):
        k0 = int(np.searchsorted(t, ev.at_s - eps))
        k1 = int(np.searchsorted(t, evs[i + 1].at_s - eps)) if i + 1 < len(evs) else len(t)
        if ev.ramp_s == 0 and ev.value != level:
            out.append(StepWindow(len(out), k0, k1, level, ev.value))
        level = ev.value
    return out
