"""Spec compliance: every spec in specs/ compiles and verifies, and every committed certificate still holds.

This is the CI guard of the lock files in controllers/: a change to the code, a spec or a
plant that breaks a checked-in controller fails here.
"""
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pytest
from scipy.signal import lfilter

from synth.analysis.margins import loop_margins
from synth.pipeline import compile_spec, verify_locked
from synth.plant.model import load_plant

ROOT = Path(__file__).resolve().parents[1]
SPECS = sorted((ROOT / "specs").glob("*.yaml"))


def _compile(args):
    spec, out = args
    import os
    os.chdir(ROOT)
    res = compile_spec(str(Path(spec).relative_to(ROOT)), out, None, report=False, physical_limit=False)
    return res.spec, res.passed, res.expected_infeasible_ok, res.certificate, res.messages


@pytest.fixture(scope="module")
def compiled(tmp_path_factory):
    out = tmp_path_factory.mktemp("compliance")
    with ProcessPoolExecutor(max_workers=2) as pool:
        results = list(pool.map(_compile, [(s, out) for s in SPECS]))
    return {Path(r[0]).stem: r for r in results}, out


def test_there_are_specs():
    assert len(SPECS) >= 8


@pytest.mark.parametrize("spec", SPECS, ids=[s.stem for s in SPECS])
def test_spec_compiles_and_verifies(compiled, spec):
    results, _ = compiled
    _, passed, infeasible_ok, cert, msgs = results[spec.stem]
    if cert.get("expect_infeasible"):
        assert infeasible_ok, msgs
        names = {d["requirement"] for d in cert["diagnosis"]}
        assert set(cert["expect_infeasible"]) <= names
    else:
        assert passed, msgs


@pytest.mark.parametrize("spec", SPECS, ids=[s.stem for s in SPECS])
def test_trajectories_and_margins_recomputed_independently(compiled, spec):
    results, out = compiled
    cert = results[spec.stem][3]
    plant = load_plant(cert["plant"])
    num = np.concatenate([np.zeros(len(plant.den) - len(plant.num)), plant.num])
    for sc in cert["verification"]["scenarios"]:
        data = np.loadtxt(out / spec.stem / sc["csv"], delimiter=",", skiprows=1)
        y = lfilter(num, plant.den, data[:, 3])
        assert np.max(np.abs(y - data[:, 2])) <= 1e-7 * max(1.0, np.max(np.abs(data[:, 2]))) + 1e-12
        assert data[:, 3].min() >= cert["actuator"]["min_V"] - 1e-12
        assert data[:, 3].max() <= cert["actuator"]["max_V"] + 1e-12
    if cert.get("expect_infeasible"):
        assert any(d.get("largest_reachable") is not None for d in cert["diagnosis"])
    c = cert["controller"]
    m = loop_margins(np.polymul(c["num"], plant.num), np.polymul(c["den"], plant.den), plant.Ts)
    assert m.crossovers and min(abs(x.phase_margin_deg) for x in m.crossovers) >= 60.0


@pytest.mark.parametrize("spec", SPECS, ids=[s.stem for s in SPECS])
def test_committed_certificate_still_verifies(spec):
    ok, msgs = verify_locked(spec.relative_to(ROOT), ROOT / "controllers")
    assert ok, msgs
