"""Schema of a plant file (the library in ``plants/``, shipped as ``synth/plants/``, or a user's file): the model as published, and which form is used."""
from __future__ import annotations

import math
from typing import Literal

from pydantic import Field, field_validator, model_validator

from ..strict import StrictModel

__all__ = ["PlantFile", "FORM_NAMES"]

FORM_NAMES = ("tf", "zpk", "armax", "ct_tf", "ct_interval_tf")


def _finite(xs):
    for x in xs:
        if not math.isfinite(x):
            raise ValueError("coefficients must be finite numbers")
    return xs


def _complex(s) -> complex:
    if isinstance(s, bool):
        raise ValueError("expected a number or a complex number such as '0.9+0.1j'")
    if isinstance(s, (int, float)):
        return complex(s)
    try:
        return complex(str(s).replace(" ", "").replace("i", "j"))
    except ValueError:
        raise ValueError(f"expected a complex number such as '0.9+0.1j', found {s!r}") from None


class TfForm(StrictModel):
    """Discrete transfer function, coefficients in descending powers of z."""

    num: list[float] = Field(min_length=1)
    den: list[float] = Field(min_length=1)
    source: str

    _fin = field_validator("num", "den")(_finite)

    @field_validator("den")
    @classmethod
    def _den_nonzero(cls, v):
        if v[0] == 0:
            raise ValueError("the leading denominator coefficient must be nonzero")
        return v


class ZpkForm(StrictModel):
    """Discrete zeros, poles and gain (as in the dissertation's pole/zero tables)."""

    zeros: list[str | float]
    poles: list[str | float] = Field(min_length=1)
    gain: float
    source: str

    @field_validator("zeros", "poles")
    @classmethod
    def _parse(cls, v):
        for s in v:
            _complex(s)
        return v

    def zeros_c(self) -> list[complex]:
        return [_complex(s) for s in self.zeros]

    def poles_c(self) -> list[complex]:
        return [_complex(s) for s in self.poles]


class ArmaxForm(StrictModel):
    """ARMAX polynomials A(q), B(q), C(q) in powers of the delay operator q^-1."""

    A: list[float] = Field(min_length=1)
    B: list[float] = Field(min_length=1)
    C: list[float] = Field(default_factory=lambda: [1.0])
    nk: int = Field(ge=0, le=100)
    source: str


class CtTfForm(StrictModel):
    """Continuous transfer function, coefficients in descending powers of s."""

    num: list[float] = Field(min_length=1)
    den: list[float] = Field(min_length=1)
    source: str

    _fin = field_validator("num", "den")(_finite)


class CtIntervalForm(StrictModel):
    """Continuous transfer function whose coefficients lie in [low, high] intervals."""

    num: list[tuple[float, float]] = Field(min_length=1)
    den: list[tuple[float, float]] = Field(min_length=1)
    source: str

    @field_validator("num", "den")
    @classmethod
    def _ordered(cls, v):
        for lo, hi in v:
            if not (math.isfinite(lo) and math.isfinite(hi)):
                raise ValueError("interval bounds must be finite")
            if lo > hi:
                raise ValueError(f"interval [{lo}, {hi}] has its bounds in the wrong order")
        return v


class Published(StrictModel):
    tf: TfForm | None = None
    zpk: ZpkForm | None = None
    armax: ArmaxForm | None = None
    ct_tf: CtTfForm | None = None
    ct_interval_tf: CtIntervalForm | None = None


class InputDelay(StrictModel):
    """Dead time at the plant input: ``value`` in samples (``20 samples``, or an integer) or in seconds (``0.08 s``)."""

    value: str | int
    round: bool = Field(default=False, description="round a delay in seconds to the nearest whole sample")


class PlantFile(StrictModel):
    """A plant file: one identified model, its provenance and the form the tool uses.

    ``open_loop`` declares what the model is: ``stable`` (the default; a pole on or outside
    the unit circle is then an error, as it usually means a misprinted coefficient),
    ``integrating`` (poles at z = 1 allowed, none outside) or ``unstable`` (poles outside the
    unit circle allowed). ``input_delay`` adds whole samples of dead time, z^-N, to every form.
    ``output_unit_assumed`` marks an output unit the source does not state.
    """

    name: str = Field(pattern=r"^[a-z0-9][a-z0-9._-]*$")
    description: str
    quantity: Literal["position", "force"]
    input_unit: Literal["V"]
    output_unit: str
    output_unit_assumed: bool = Field(
        default=False, description="true when the source does not state the output unit and output_unit is an "
                                   "assumption (say why in notes); certificates then name every verdict that depends on it")
    sample_time: float
    identified_band_hz: tuple[float, float] | None = None
    open_loop: Literal["stable", "integrating", "unstable"] = "stable"
    input_delay: str | int | InputDelay | None = None
    published: Published
    use: Literal["tf", "zpk", "armax", "ct_tf", "ct_interval_tf"]
    use_reason: str
    discretization: Literal["zoh", "tustin", "foh"] | None = None
    provenance: str
    notes: list[str] = Field(default_factory=list)

    @field_validator("sample_time")
    @classmethod
    def _ts(cls, v):
        if not math.isfinite(v) or v <= 0:
            raise ValueError("sample time must be a positive number of seconds")
        if v > 3600:
            raise ValueError("sample time over an hour is not plausible for this tool")
        return v

    @field_validator("identified_band_hz")
    @classmethod
    def _band(cls, v):
        if v is None:
            return v
        lo, hi = v
        if not (math.isfinite(lo) and math.isfinite(hi)) or lo < 0 or hi <= lo:
            raise ValueError("identified band must be [low, high] in Hz with 0 <= low < high")
        return v

    @model_validator(mode="after")
    def _form_present(self):
        form = getattr(self.published, self.use)
        if form is None:
            raise ValueError(f"'use: {self.use}' names a form that is not under 'published'")
        if self.use.startswith("ct_") and self.discretization is None:
            raise ValueError(f"'use: {self.use}' is a continuous model: give 'discretization' (zoh, tustin or foh)")
        nyq = 0.5 / self.sample_time
        if self.identified_band_hz is not None and self.identified_band_hz[1] > nyq:
            raise ValueError(f"identified band reaches {self.identified_band_hz[1]} Hz, above the Nyquist frequency {nyq:g} Hz")
        return self
