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
