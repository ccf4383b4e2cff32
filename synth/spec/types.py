"""Quantity types for schema fields: a number, or a string with a unit, converted on validation."""
from __future__ import annotations

import math
from typing import Annotated, Union

from pydantic import BeforeValidator

from ..units import UnitError, parse_quantity

__all__ = ["Seconds", "Volts", "Percent", "Degrees", "Decibels", "Hertz", "OutputQuantity"]


def _q(unit: str):
    def conv(v):
        try:
            return parse_quantity(v, unit)
        except UnitError as exc:
            raise ValueError(str(exc)) from None
    return BeforeValidator(conv)


def _output_qty(v):
    if isinstance(v, bool) or not isinstance(v, (int, float, str)):
        raise ValueError("expected a quantity of the plant's output, such as '0.6 mm' or '100 uN'")
    if isinstance(v, (int, float)) and not math.isfinite(v):
        raise ValueError("expected a finite number")
    return v


Seconds = Annotated[float, _q("s")]
Volts = Annotated[float, _q("V")]
Percent = Annotated[float, _q("%")]
Degrees = Annotated[float, _q("deg")]
Decibels = Annotated[float, _q("dB")]
Hertz = Annotated[float, _q("Hz")]
OutputQuantity = Annotated[Union[float, str], BeforeValidator(_output_qty)]

