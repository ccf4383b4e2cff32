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
    # every plant the certificate names: library plants from the library (and equal to the recorded
    # model), sampled design members from their recorded coefficients
    models = {}
    for row in cert["plants"]:
        if row["role"] == "design_sample":
            models[row["name"]] = (np.asarray(row["num"]), np.asarray(row["den"]), None)
        else:
            p = load_plant(row["name"])
            assert np.allclose(p.num, row["num"]) and np.allclose(p.den, row["den"])
            models[row["name"]] = (p.num, p.den, p)
    for sc in cert["verification"]["scenarios"]:
        num0, den, _ = models[sc["plant"]]
        num = np.concatenate([np.zeros(len(den) - len(num0)), num0])
        data = np.loadtxt(out / spec.stem / sc["csv"], delimiter=",", skiprows=1)
        y = lfilter(num, den, data[:, 3])
        assert np.max(np.abs(y - data[:, 2])) <= 1e-7 * max(1.0, np.max(np.abs(data[:, 2]))) + 1e-12
        assert data[:, 3].min() >= cert["actuator"]["min_V"] - 1e-12
        assert data[:, 3].max() <= cert["actuator"]["max_V"] + 1e-12
    if cert.get("expect_infeasible"):
        assert any(d.get("largest_reachable") is not None for d in cert["diagnosis"])
    c = cert["controller"]
    for name, (num, den, _) in models.items():
        m = loop_margins(np.polymul(c["num"], num), np.polymul(c["den"], den), cert["controller"]["Ts"])
        assert m.crossovers and min(abs(x.phase_margin_deg) for x in m.crossovers) >= 60.0, name


def test_shared_specs_name_every_finger(compiled):
    results, _ = compiled
    for stem, fingers in (("ipmc-position-shared-pid", "position"), ("ipmc-position-shared-lqr", "position"),
                          ("ipmc-force-shared-pid", "force")):
        cert = results[stem][3]
        assert {p["name"] for p in cert["plants"]} == {f"ipmc{i}-{fingers}" for i in (1, 2, 3)}
        assert {s["plant"] for s in cert["verification"]["scenarios"]} == {f"ipmc{i}-{fingers}" for i in (1, 2, 3)}
        assert cert["passed"]


def test_uncertainty_reports_carry_fraction_bound_and_worst_member(compiled):
    results, _ = compiled
    for stem in ("ipmc1-position-pid", "ipmc1-position-pid-robust"):
        for u in results[stem][3]["verification"]["uncertainty"]:
            assert u["samples"] == len(u["members"]) and 0 <= u["fraction_lower_bound"] <= u["fraction"] <= 1
            assert u["passed_members"] == sum(m["passed"] for m in u["members"])
            assert u["worst_member"]["member"] in {m["member"] for m in u["members"]}
    rob = results["ipmc1-position-pid-robust"][3]["verification"]["uncertainty"][0]
    assert rob["requirement"]["passed"] and rob["fraction_lower_bound"] >= 0.9


@pytest.mark.parametrize("spec", SPECS, ids=[s.stem for s in SPECS])
def test_committed_certificate_still_verifies(spec):
    ok, msgs = verify_locked(spec.relative_to(ROOT), ROOT / "controllers")
    assert ok, msgs
