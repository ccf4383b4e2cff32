"""Shared fixtures: tests run from the repository root so the plant library resolves."""
from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(autouse=True)
def _repo_cwd(monkeypatch):
    monkeypatch.chdir(ROOT)
    monkeypatch.delenv("SYNTH_PLANTS", raising=False)


@pytest.fixture
def root() -> Path:
    return ROOT


# Results of one computation made in two processes (a pool, a Dask worker) or by two code paths (batch and
# single run) agree to this, relative, or to NUMBERS_ABS_TOL absolute: never compared as text or bits.
NUMBERS_REL_TOL = 1e-9
NUMBERS_ABS_TOL = 1e-12


def _same_numbers(a, b, where: str = "") -> None:
    """Assert two JSON-like trees are equal, numbers within NUMBERS_REL_TOL / NUMBERS_ABS_TOL (strings, keys exact)."""
    import math

    import numpy as np
    if isinstance(a, dict) and isinstance(b, dict):
        assert set(a) == set(b), f"{where}: keys {sorted(set(a) ^ set(b))} differ"
        for k in a:
            _same_numbers(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, (list, tuple, np.ndarray)) and isinstance(b, (list, tuple, np.ndarray)):
        assert len(a) == len(b), f"{where}: lengths {len(a)} != {len(b)}"
        for i, (x, y) in enumerate(zip(a, b)):
            _same_numbers(x, y, f"{where}[{i}]")
    elif isinstance(a, (int, float, np.number)) and isinstance(b, (int, float, np.number)) \
            and not isinstance(a, bool) and not isinstance(b, bool):
        if math.isfinite(a) and math.isfinite(b):
            assert math.isclose(a, b, rel_tol=NUMBERS_REL_TOL, abs_tol=NUMBERS_ABS_TOL), f"{where}: {a!r} != {b!r}"
        else:
            assert (math.isnan(a) and math.isnan(b)) or a == b, f"{where}: {a!r} != {b!r}"
    else:
        assert a == b, f"{where}: {a!r} != {b!r}"


@pytest.fixture
def same_numbers():
    """``same_numbers(a, b)``: two results of one computation agree (see NUMBERS_REL_TOL)."""
    return _same_numbers


def _csv_numbers(path):
    import numpy as np
    text = Path(path).read_text().splitlines()
    return text[0], np.loadtxt(text[1:], delimiter=",", ndmin=2)


@pytest.fixture
def same_csv():
    """``same_csv(a, b)``: two CSV files have one header and the same numbers (see NUMBERS_REL_TOL)."""
    def check(a, b):
        ha, xa = _csv_numbers(a)
        hb, xb = _csv_numbers(b)
        assert ha == hb
        _same_numbers(xa.tolist(), xb.tolist(), str(a))
    return check
