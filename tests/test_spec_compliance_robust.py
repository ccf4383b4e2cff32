"""The -robust specs' committed locks still verify (the re-verification of test_spec_compliance.py, in a file of its
own: each re-runs three Monte-Carlo sets of members, and the suite's two processes take it a file at a time).

An MPC lock's members are checked by their recorded summaries (drawn again from the seed, every count, bound and
worst member derived again; :func:`synth.verify.montecarlo.recorded_uncertainty`): their Monte-Carlo solves a QP at
each saturated sample, and ``make compile`` runs it (a compile re-verifies every lock it keeps, members simulated).
The design and its design members are verified again here either way.
"""
import json
from pathlib import Path

import pytest

from synth.pipeline import verify_locked

ROOT = Path(__file__).resolve().parents[1]
ROBUST_SPECS = sorted((ROOT / "specs").glob("*-robust.yaml"))


def _members(spec: Path) -> str:
    lock = json.loads((ROOT / "controllers" / f"{spec.stem}.json").read_text(encoding="utf-8"))
    return "recorded" if lock["controller"].get("type") == "mpc" else "simulated"


def test_there_are_six_robust_finger_specs():
    assert {s.stem for s in ROBUST_SPECS} >= {f"ipmc{i}-{q}-robust" for i in (1, 2, 3) for q in ("position", "force")}


@pytest.mark.parametrize("spec", ROBUST_SPECS, ids=[s.stem for s in ROBUST_SPECS])
def test_committed_robust_certificate_still_verifies(spec):
    ok, msgs = verify_locked(spec.relative_to(ROOT), ROOT / "controllers", _members(spec))
    assert ok, msgs
