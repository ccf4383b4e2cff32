"""An identified plant as the tool designs against it: a discrete transfer function and what is known about it.

A plant file (:mod:`synth.plant.library` reads it) may hold several published forms of one
model (a transfer function, a pole/zero table, ARMAX polynomials, a continuous model);
:func:`form_to_discrete` turns each into a discrete transfer function (num, den) at the
plant's sample time. Plain numpy: python-control is imported only to discretise a
continuous form.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import PlantError

__all__ = ["Plant", "Finding", "DiscreteTF", "form_to_discrete", "c2d"]


@dataclass(frozen=True)
class DiscreteTF:
    """G(z) = num(z) / den(z), descending powers of z, sample time Ts (s)."""

    num: np.ndarray
    den: np.ndarray
    Ts: float

    def poles(self) -> np.ndarray:
        return np.roots(self.den)

    def zeros(self) -> np.ndarray:
        n = np.trim_zeros(np.asarray(self.num, float), "f")
        return np.roots(n) if n.size > 1 else np.zeros(0, complex)

    def dcgain(self) -> float:
        """G(1) (+/-inf for a pole at z = 1, also when discretisation left it a rounding error away).

        A pole at z = 1 is found among the roots: the mean of the roots within 1e-3 of 1 lies within
        1e-9 of it (the mean of an m-fold root is well conditioned even where np.roots spreads the
        root itself by eps**(1/m)). A small den(1) alone is no pole there: 1/(s + 1)^8 at Ts = 0.1 s
        has den(1) = 6.7e-9 and a gain of 1. Factors (z - 1) common to num and den are divided out.
        """
        num, den = np.asarray(self.num, float), np.asarray(self.den, float)
        while len(num) > 1 and len(den) > 1 and abs(np.polyval(num, 1.0)) <= 1e-12 * np.sum(np.abs(num)) \
                and abs(np.polyval(den, 1.0)) <= 1e-12 * np.sum(np.abs(den)):
            num, den = np.polydiv(num, [1.0, -1.0])[0], np.polydiv(den, [1.0, -1.0])[0]
        n = np.float64(np.polyval(num, 1.0))
        d = np.float64(np.polyval(den, 1.0))
        if n != 0 and len(den) > 1:
            r = np.roots(den)
            near = r[np.abs(r - 1.0) < 1e-3]
            if d == 0 or (near.size and abs(np.mean(near) - 1.0) < 1e-9):
                return math.copysign(math.inf, float(n))
        with np.errstate(all="ignore"):
            return float(n / d)

    def __call__(self, z):
        with np.errstate(all="ignore"):
            return np.polyval(self.num, z) / np.polyval(self.den, z)


@dataclass(frozen=True)
class Finding:
    """One result of a consistency check on a plant's published forms."""

    check: str
    severity: str  # "info", "warning" or "error"
    message: str
    value: float | None = None

    def to_dict(self) -> dict:
        return {"check": self.check, "severity": self.severity, "message": self.message, "value": self.value}


@dataclass(frozen=True)
class Plant:
    """An identified plant ready for design: the discrete model and what is known about it.

    Attributes
    ----------
    name : str
        Library name, e.g. ``ipmc1-position``.
    tf : DiscreteTF
        Discrete model from voltage (V) to output (``output_unit``) at sample time ``Ts``.
    Ts : float
        Sample time, s.
    band_hz : tuple of float or None
        Frequency band in which the model was identified, Hz (None: not stated).
    open_loop : {"stable", "integrating", "unstable"}
        What the plant file declares the open loop to be.
    input_delay_samples : int
        Dead time at the input included in ``tf`` (z^-N), samples; ``undelayed_tf`` is the
        model without it.
    output_unit_assumed : bool
        The source does not state the output unit; ``output_unit`` is an assumption.
    zpk : tuple or None
        The published pole/zero table as printed, ``(zeros, poles, gain)`` (complex tuples and a
        float), when the plant file ``use:``s its ``zpk`` form: rounding acts on these digits.
    zpk_table : tuple or None
        The published pole/zero table as printed, whichever form the file uses (a rounding set
        with ``form: zpk`` draws from it).
    forms : dict
        Every published form as a discrete transfer function, keyed by form name.
    checks : list of Finding
        Consistency findings across the published forms.
    """

    name: str
    description: str
    quantity: str
    input_unit: str
    output_unit: str
    Ts: float
    band_hz: tuple[float, float] | None
    form_used: str
    use_reason: str
    provenance: str
    notes: tuple[str, ...]
    source: dict
    path: str
    sha256: str
    tf: DiscreteTF
    forms: dict = field(default_factory=dict)
    checks: tuple = ()
    interval: tuple | None = None  # (num boxes, den boxes, method, delay samples) of a continuous interval model
    open_loop: str = "stable"
    input_delay_samples: int = 0
    output_unit_assumed: bool = False
    zpk: tuple | None = None  # (zeros, poles, gain) as printed, when ``use: zpk``
    zpk_table: tuple | None = None  # the same table whenever the file prints one

    @property
    def num(self) -> np.ndarray:
        return np.asarray(self.tf.num, dtype=float)

    @property
    def den(self) -> np.ndarray:
        return np.asarray(self.tf.den, dtype=float)

    @property
    def dc_gain(self) -> float:
        """G(1), output unit per V."""
        return self.tf.dcgain()

    @property
    def undelayed_tf(self) -> DiscreteTF:
        """The model without its input dead time: ``tf`` times z^N, N = ``input_delay_samples``.

        The plant file's ``input_delay`` appends N zeros to the denominator of the published
        form (:func:`synth.plant.library.delayed`); this removes exactly those, so the result is
        the published form's transfer function (the simulators run its realisation behind a
        delay line of N samples: :mod:`synth.sim.closedloop`).
        """
        N = self.input_delay_samples
        if not N:
            return self.tf
        den = self.den
        if den.size <= N or np.any(den[-N:] != 0):
            raise ValueError(f"plant {self.name!r}: its denominator does not end in the {N} zeros of its input delay")
        return DiscreteTF(self.num, den[:-N], self.Ts)

    def poles(self) -> np.ndarray:
        return self.tf.poles()

    def zeros(self) -> np.ndarray:
        return self.tf.zeros()

    @property
    def has_feedthrough(self) -> bool:
        return len(np.trim_zeros(self.num, "f")) == len(self.den)


def c2d(num, den, Ts: float, method: str) -> DiscreteTF:
    """A continuous num(s)/den(s) discretised at Ts (s) by ``method`` (python-control's sample_system)."""
    import control as ct  # only continuous plant files need it (importing it costs about a second)
    G = ct.sample_system(ct.tf(num, den), Ts, method=method)
    return DiscreteTF(np.asarray(G.num[0][0], float), np.asarray(G.den[0][0], float), Ts)


def _tf(num, den, Ts) -> DiscreteTF:
    num = np.trim_zeros(np.atleast_1d(np.asarray(num, float)), "f")
    den = np.trim_zeros(np.atleast_1d(np.asarray(den, float)), "f")
    return DiscreteTF(num if num.size else np.zeros(1), den, Ts)


def form_to_discrete(name: str, form, Ts: float, method: str | None) -> DiscreteTF:
    """Discrete transfer function of one published form at sample time ``Ts`` (s)."""
    if name == "tf":
        return _tf(form.num, form.den, Ts)
    if name == "zpk":
        num = form.gain * np.real(np.poly(form.zeros_c())) if form.zeros else np.array([form.gain])
        den = np.real(np.poly(form.poles_c()))
        return _tf(num, den, Ts)
    if name == "armax":
        A, B, nk = list(form.A), list(form.B), form.nk
        n = max(len(A) - 1, len(B) - 1 + nk)
        num = [0.0] * nk + B + [0.0] * (n - nk - (len(B) - 1))
        den = A + [0.0] * (n - (len(A) - 1))
        return _tf(num, den, Ts)
    if name == "ct_tf":
        return c2d(np.trim_zeros(np.asarray(form.num, float), "f"), form.den, Ts, method or "zoh")
    if name == "ct_interval_tf":
        num = [0.5 * (lo + hi) for lo, hi in form.num]
        den = [0.5 * (lo + hi) for lo, hi in form.den]
        return c2d(num, den, Ts, method or "zoh")
    raise PlantError(f"unknown model form {name!r}")


