"""The robust reference (benchmarks/robust_reference.py) searches the problem the committed lock was solved on.

Its ratio only measures the engine's gap if the reference's design problem is the lock's: the same
plants (nominal, corners, and the pool members that joined synthesis, in that order, with the same
coefficients) as the certificate records, and the engine budget changed and nothing else. The
searches themselves are far too long for the suite (``make bench``).
"""
from __future__ import annotations

import functools
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.append(str(ROOT / "benchmarks"))

import robust_reference as rr  # noqa: E402  (benchmarks/ is not a package)


@functools.lru_cache(maxsize=None)
def _design_problem(stem):
    return rr.design_problem(stem)


# a position PID, an LQR, a force loop: the ways the six robust specs differ (none of their committed designs needed
# a pool round; the rebuild with joined members is tests/test_synthesis.py's); each costs a spec load (about 0.1 s)
@pytest.mark.parametrize("stem", ["ipmc2-position-robust", "ipmc1-position-robust", "ipmc3-force-robust"])
def test_design_problem_is_the_locks(stem):
    problem, cert = _design_problem(stem)
    locked = cert["plants"]
    assert [m.name for m in problem.members] == [p["name"] for p in locked]
    for m, p in zip(problem.members, locked):
        assert np.allclose(m.num, p["num"], rtol=1e-12, atol=0) and np.allclose(m.den, p["den"], rtol=1e-12, atol=0)
    assert len(problem.members) == cert["solver"]["members"]  # what the engine searched on, by its own count
    joined = [n for u in cert["verification"]["uncertainty"] for n in u["design_pool"]["joined_synthesis"]]
    assert [m.name for m in problem.design_members[len(problem.design_members) - len(joined):]] == joined


def test_budget_changes_the_engine_only():
    problem, _ = _design_problem("ipmc3-force-robust")
    p2 = rr._with_budget(problem, 7, {"population": 96, "generations": 120, "local_evaluations": 1600,
                                      "local_starts": 6, "restarts": None})
    e0, e = problem.controller.engine, p2.controller.engine
    assert (e.seed, e.population, e.generations, e.local_evaluations, e.local_starts) == (7, 96, 120, 1600, 6)
    assert e.restarts == e0.restarts and e.strategy == e0.strategy and e.screen_s == e0.screen_s
    assert e.loop_first is False  # exact merits in the global phase: a search other than the engine's
    assert p2.controller.model_dump(exclude={"engine"}) == problem.controller.model_dump(exclude={"engine"})
    assert p2.members == problem.members and p2.excused == problem.excused
