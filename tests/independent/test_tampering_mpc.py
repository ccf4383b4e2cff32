"""The checker must reject a tampered MPC certificate's QP law, spec-consistent edits included, for the right reason.

The MPC part of test_tampering.py (see there), in a file of its own so that ``make test``'s two processes, which
take the suite a file at a time, share the work: each check replays synth's trajectories through the checker's QP
law.
"""
from __future__ import annotations

import copy
import hashlib
import json
from pathlib import Path

import pytest

from .checker import ROOT, mpc_trajectories
from .test_tampering import _cert, _fails, _write

MPC = "ipmc1-position-mpc"


def _mpc_with_law():
    """The MPC lock without its amplitude checks, for a spec copy that turns them off (:func:`_mpc_fails`): the law's
    fields are what these tests tamper with, and the rungs' QP replays would only make each check slower."""
    cert = _cert(MPC)
    if "law" not in cert["controller"]:
        pytest.fail(f"controllers/{MPC}.json lacks law (controller['law']): there is no QP law whose rho could be "
                    "tampered with; this test runs once the law is in the certificate")
    ver = cert["verification"]
    ver["scenarios"] = [s for s in ver["scenarios"] if "amplitude" not in s["metrics"]]
    text = _mpc_spec_text()
    cert["spec_sha256"] = hashlib.sha256(text.encode()).hexdigest()
    return cert


def _mpc_spec_text() -> str:
    return (ROOT / "specs" / f"{MPC}.yaml").read_text() + (
        "amplitude_checks: {check: false, reason: \"a copy for tampering with the QP law's fields\"}\n")


@pytest.fixture(scope="module")
def mpc_traj(tmp_path_factory) -> Path:
    """synth's per-scenario CSVs of the untampered MPC lock (its copy without amplitude checks), written once by
    ``synth verify --out`` for every test below: the checker replays synth's measurements through its own law,
    so a tampered law disagrees with them whichever run wrote them."""
    d = tmp_path_factory.mktemp("mpc-traj")
    spec = d / "spec" / f"{MPC}.yaml"
    spec.parent.mkdir()
    spec.write_bytes(_mpc_spec_text().encode())
    (d / "ctl").mkdir()
    (d / "ctl" / f"{MPC}.json").write_text(json.dumps(_mpc_with_law()), encoding="utf-8")
    return mpc_trajectories(str(spec), d / "traj", controllers=d / "ctl")


def _mpc_fails(tmp_path: Path, cert: dict, traj: Path, qp_budget: int | None = None) -> str:
    """The checker's findings on a tampered MPC certificate, against the spec copy without amplitude checks.

    ``qp_budget``: the checker's ``mpc_qp_budget``; 0 for an edit of the law's record (not of the law the runs
    replay), where each QP sample is checked by the KKT-certified active set alone (a third of the time)."""
    spec = tmp_path / "spec" / f"{MPC}.yaml"
    spec.parent.mkdir(exist_ok=True)
    spec.write_bytes(_mpc_spec_text().encode())
    kw = {} if qp_budget is None else {"mpc_qp_budget": qp_budget}
    return _fails(_write(tmp_path, MPC, cert), spec_path=spec, trajectory_dir=traj, **kw)


def test_changed_mpc_rho_in_law(tmp_path, mpc_traj):
    cert = _mpc_with_law()
    law = cert["controller"]["law"]
    law["rho"] = law["rho"] * 10.0
    msg = _mpc_fails(tmp_path, cert, mpc_traj, qp_budget=0)
    assert "law.rho vs controller.rho" in msg, msg
    assert "unconstrained linear equivalent" in msg, msg


def test_changed_mpc_rho_consistently(tmp_path, mpc_traj):
    """rho changed in the law and the controller's parameters alike: the QP replay and the metrics catch it."""
    cert = _mpc_with_law()
    base = copy.deepcopy(cert)
    cert["controller"]["law"]["rho"] = cert["controller"]["law"]["rho"] * 10.0
    cert["controller"]["rho"] = cert["controller"]["law"]["rho"]
    msg = _mpc_fails(tmp_path, cert, mpc_traj)
    assert "law.rho vs controller.rho" not in msg, msg
    assert "MPC u[" in msg or "unconstrained linear equivalent" in msg, msg
    assert base["controller"]["rho"] != cert["controller"]["rho"]


def test_mpc_law_that_is_not_the_embedded_one(tmp_path, mpc_traj):
    """The law of a lock written before the embedded law (polishing, adaptive rho, no embedded form) is rejected."""
    cert = _mpc_with_law()
    law = cert["controller"]["law"]
    del law["embedded"]
    law["solver"].update(polishing=True, adaptive_rho=True, adaptive_rho_interval=25)
    cert["controller"]["osqp_settings"] = dict(law["solver"])
    msg = _mpc_fails(tmp_path, cert, mpc_traj, qp_budget=0)
    for needle in ("law.embedded.form is None", "law.solver.polishing is True", "law.solver.adaptive_rho is True",
                   "law.embedded.snap_V is None", "law.embedded.rho is missing"):
        assert needle in msg, msg


def _set_osqp_rho(cert: dict, rho) -> None:
    """OSQP's rho changed consistently: law.solver, controller.osqp_settings and law.embedded.rho.value."""
    c = cert["controller"]
    c["law"]["solver"]["rho"] = rho
    c["osqp_settings"]["rho"] = rho
    c["law"]["embedded"]["rho"]["value"] = rho


def test_mpc_osqp_rho_is_the_one_its_record_chooses(tmp_path, mpc_traj):
    """Any positive rho is a law, but the certified one must be the choice its own record's rule makes."""
    cert = _mpc_with_law()
    rec = cert["controller"]["law"]["embedded"]["rho"]
    assert rec["value"] == cert["controller"]["law"]["solver"]["rho"] and rec["candidates"], rec
    # the runner-up (fewest worst iterations after the chosen one): the checker's replay at it stays cheap
    other = min((e for e in rec["candidates"] if e["rho"] != rec["value"] and "qp_iterations_max" in e),
                key=lambda e: (e["qp_iterations_max"], e.get("qp_iterations_total", 0)))["rho"]
    _set_osqp_rho(cert, other)
    msg = _mpc_fails(tmp_path, cert, mpc_traj, qp_budget=0)
    assert "law.solver.rho vs the rho its record's rule chooses" in msg, msg


def test_mpc_osqp_rho_must_be_positive(tmp_path, mpc_traj):
    cert = _mpc_with_law()
    _set_osqp_rho(cert, -cert["controller"]["law"]["solver"]["rho"])
    msg = _mpc_fails(tmp_path, cert, mpc_traj, qp_budget=0)
    assert "law.solver.rho is -" in msg and "must be a positive number" in msg, msg


def test_mpc_osqp_rho_record_must_match_the_scenarios(tmp_path, mpc_traj):
    """The chosen rho's worst iterations in the record are the scenarios' metrics.qp_iterations_max."""
    cert = _mpc_with_law()
    rec = cert["controller"]["law"]["embedded"]["rho"]
    chosen = next(e for e in rec["candidates"] if e["rho"] == rec["value"])
    chosen["qp_iterations_max"] -= 25
    msg = _mpc_fails(tmp_path, cert, mpc_traj, qp_budget=0)
    assert "the chosen rho's qp_iterations_max vs the scenarios'" in msg, msg
