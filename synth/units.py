"""Physical quantities written the way engineers write them: ``0.6 mm``, ``100 uN``, ``2.5 s``.

A small closed table of the units this domain uses; every quantity is converted to
the unit its field is defined in (s, V, Hz, deg, %, or the plant's output unit).
"""
from __future__ import annotations

import math
import re

__all__ = ["UNITS", "parse_quantity", "dimension_of", "UnitError"]


class UnitError(ValueError):
    """A quantity that cannot be read or has the wrong dimension."""


# unit -> (dimension, factor to the SI-like base of that dimension)
UNITS: dict[str, tuple[str, float]] = {
    "m": ("length", 1.0), "mm": ("length", 1e-3), "um": ("length", 1e-6), "µm": ("length", 1e-6),
    "nm": ("length", 1e-9),
    "N": ("force", 1.0), "mN": ("force", 1e-3), "uN": ("force", 1e-6), "µN": ("force", 1e-6),
    "V": ("voltage", 1.0), "mV": ("voltage", 1e-3),
    "s": ("time", 1.0), "ms": ("time", 1e-3), "min": ("time", 60.0),
    "Hz": ("frequency", 1.0), "kHz": ("frequency", 1e3), "rad/s": ("frequency", 1.0 / (2 * math.pi)),
    "deg": ("angle", 1.0), "rad": ("angle", 180.0 / math.pi),
    "%": ("ratio", 1.0),
    "dB": ("gain_db", 1.0),
}
for _u in ("m", "mm", "um", "µm", "nm"):
    UNITS[f"{_u}/s"] = ("length/time", UNITS[_u][1])
for _u in ("N", "mN", "uN", "µN"):
    UNITS[f"{_u}/s"] = ("force/time", UNITS[_u][1])
UNITS["V/s"] = ("voltage/time", 1.0)

_QTY = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(\S*)\s*$")


def dimension_of(unit: str) -> str:
    """Dimension name of ``unit`` (e.g. ``'length'`` for ``'mm'``)."""
    try:
        return UNITS[unit][0]
    except KeyError:
        raise UnitError(f"unknown unit {unit!r}") from None


def parse_quantity(value, unit: str) -> float:
    """Convert a number or a ``'<number> <unit>'`` string to ``unit``.

    Parameters
    ----------
    value : float, int or str
        A bare number is taken to be in ``unit`` already.
    unit : str
        Target unit, a key of :data:`UNITS`.

    Returns
    -------
    float
        The value in ``unit``.

    Raises
    ------
    UnitError
        Unreadable text, unknown unit, or a unit of another dimension.
    """
    if isinstance(value, bool):
        raise UnitError(f"expected a quantity in {unit}, found a boolean")
    if isinstance(value, (int, float)):
        x = float(value)
        if not math.isfinite(x):
            raise UnitError("expected a finite number")
        return x
    if not isinstance(value, str):
        raise UnitError(f"expected a quantity such as '1.5 {unit}', found {type(value).__name__}")
    m = _QTY.match(value)
    if not m:
        raise UnitError(f"expected a quantity such as '1.5 {unit}', found {value!r}")
    number, u = float(m.group(1)), m.group(2)
    if not math.isfinite(number):
        raise UnitError("expected a finite number")
    if not u:
        return number
    if u not in UNITS:
        known = ", ".join(k for k, (d, _) in UNITS.items() if d == UNITS.get(unit, ("?",))[0])
        raise UnitError(f"unknown unit {u!r} in {value!r}" + (f"; expected one of {known}" if known else ""))
    if unit not in UNITS:
        raise UnitError(f"a quantity in {unit!r} cannot carry the unit {u!r}")
    dim_from, f_from = UNITS[u]
    dim_to, f_to = UNITS[unit]
    if dim_from != dim_to:
        raise UnitError(f"{value!r} is a {dim_from}; a {dim_to} in {unit} is expected here")
    return number * f_from / f_to
