"""The -robust specs' committed locks still verify (the re-verification of test_spec_compliance.py, in a file of its
own: each re-runs three 100-member Monte-Carlo sets, and the suite's two processes take it a file at a time)."""
from pathlib import Path

import pytest

from synth.pipeline import verify_locked

ROOT = Path(__file__).resolve().parents[1]
ROBUST_SPECS = sorted((ROOT / "specs").glob("*-robust.yaml"))


def test_there_are_six_robust_finger_specs():
    assert {s.stem for s in ROBUST_SPECS} >= {f"ipmc{i}-{q}-robust" for i in (1, 2, 3) for q in ("position", "force")}


@pytest.mark.parametrize("spec", ROBUST_SPECS, ids=[s.stem for s in ROBUST_SPECS])
def test_committed_robust_certificate_still_verifies(spec):
    ok, msgs = verify_locked(spec.relative_to(ROOT), ROOT / "controllers")
    assert ok, msgs
