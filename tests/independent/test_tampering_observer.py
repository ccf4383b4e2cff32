"""Tampering with ``controller.observer_noise`` of the LQR and MPC locks (the checker's :func:`_check_observer_noise`).

One LQR lock is checked whole (:func:`check_certificate`, under 2 s); an MPC lock's whole check replays its QP law
on synth's trajectories (minutes) and a -robust lock's re-derives its 300 members, so elsewhere the section's check
runs on its own, with the plant and the law rebuilt as the checker's ``_run`` rebuilds them.
"""
from __future__ import annotations

import copy
from pathlib import Path
from types import SimpleNamespace

import pytest

from .checker import (ROOT, CheckReport, MPCLaw, _check_observer_noise, _Ctx, build_plant,
                      controller_from_cert, rig)
from .test_tampering import _cert, _fails, _write

LQR_KALMAN = "ipmc1-force-lqr"           # Kalman observer, balanced basis
LQR_POLES = "ipmc1-position-robust"      # pole-placement observer, one sample of computation delay
MPC = "ipmc1-force-mpc"                  # current-form filter on [x; d]
LQR_WHOLE = "ipmc2-force-lqr"            # pole-placement observer, the quickest whole check of the three such locks
LOCKS = (LQR_KALMAN, LQR_POLES, MPC)


def _msg(cert: dict, key: str) -> str:
    return f"[controller {cert['controller']['type']} observer_noise] observer_noise.{key}"


def _section_failures(cert: dict, name: str, law=None) -> list:
    """The observer-noise check alone on ``cert`` (a lock's contents, edited), its failures."""
    c = cert["controller"]
    pm = rig.with_computation_delay(build_plant(ROOT / "plants" / Path(cert["plants"][0]["file"]).name),
                                    ROOT / cert["spec"])
    report = CheckReport(f"{name}.json")
    if law is None and c["type"] == "mpc":
        law = MPCLaw(c["law"], pm.Ts)
    ctrl = controller_from_cert(c["state_space"]) if "state_space" in c else None
    _check_observer_noise(_Ctx(Path(f"{name}.json"), cert, report), c, ctrl, pm, pm.Ts, law)
    return report.failures


@pytest.mark.parametrize("name", LOCKS)
def test_untampered_observer_noise_passes(name):
    cert = _cert(name)
    assert "observer_noise" in cert["controller"]
    assert _section_failures(cert, name) == []
    # the poles are a multiset: their order in the certificate does not matter
    cert["controller"]["observer_noise"]["observer_poles_hz"].reverse()
    assert _section_failures(cert, name) == []


@pytest.mark.parametrize("name, gain", [(LQR_KALMAN, "estimate_gain_nyquist"), (LQR_POLES, "estimate_gain_dc"),
                                        (MPC, "estimate_gain_nyquist")])
def test_changed_observer_bandwidth_and_estimate_gain(name, gain):
    cert = _cert(name)
    rec = cert["controller"]["observer_noise"]
    rec["bandwidth_hz"] *= 1.001
    rec[gain] *= 1.001
    msg = "\n".join(_section_failures(cert, name))
    assert f"{_msg(cert, 'bandwidth_hz')}: checker" in msg and f"{_msg(cert, gain)}: checker" in msg, msg
    assert "fastest_time_constant_s" not in msg and "observer_poles_hz" not in msg, msg


def test_changed_observer_bandwidth_whole_lqr_check(tmp_path):
    """The same edits found by the whole check of an LQR lock."""
    cert = _cert(LQR_WHOLE)
    rec = cert["controller"]["observer_noise"]
    rec["bandwidth_hz"] *= 1.001
    rec["estimate_gain_dc"] *= 1.001
    msg = _fails(_write(tmp_path, LQR_WHOLE, cert))
    assert f"{_msg(cert, 'bandwidth_hz')}: checker" in msg and f"{_msg(cert, 'estimate_gain_dc')}: checker" in msg, msg


def test_changed_observer_pole_time_constant_and_feedback_gain():
    cert = _cert(MPC)
    rec = cert["controller"]["observer_noise"]
    rec["observer_poles_hz"][0] *= 0.99
    rec["fastest_time_constant_s"] *= 1.001
    rec["feedback_gain_nyquist_V_per_unit"] *= 1.001
    msg = "\n".join(_section_failures(cert, MPC))
    for key in ("observer_poles_hz (sorted)", "fastest_time_constant_s", "feedback_gain_nyquist_V_per_unit"):
        assert f"{_msg(cert, key)}: checker" in msg, msg


def test_observer_noise_missing_key_and_pole():
    cert = _cert(LQR_KALMAN)
    rec = cert["controller"]["observer_noise"]
    del rec["estimate_gain_dc"]
    rec["observer_poles_hz"].pop()
    rec["extra_figure"] = 1.0
    msg = "\n".join(_section_failures(cert, LQR_KALMAN))
    assert "observer_noise lacks ['estimate_gain_dc']" in msg, msg
    assert "keys the checker does not know (cannot verify them): ['extra_figure']" in msg, msg
    assert "observer_poles_hz: number of observer poles: checker 4 vs certificate 3" in msg, msg


def test_deadbeat_observer_pole():
    """The MPC's filter on a plant with one sample of input delay (the delay state, which the filter does not move,
    is an observer pole at z = 0): synth's figures (in-process) agree with the checker's; a certificate value
    for that pole is accepted when at least OBSERVER_DEADBEAT_POLE's frequency (rounding sets it), not when slower."""
    import numpy as np

    from synth.families.mpc import observer_noise
    cert = _cert(MPC)
    c = cert["controller"]
    law = MPCLaw(c["law"], c["Ts"])
    n = law.n
    A = np.zeros((n + 1, n + 1))
    A[:n, :n], A[:n, n] = law.A, law.B
    C = np.concatenate([law.C, [0.0]])
    M = np.concatenate([law.M[:n], [0.0], law.M[n:]])
    fake = SimpleNamespace(n=n + 1, A=A, C=C, M=M)
    Aa = np.zeros((n + 2, n + 2))
    Aa[:n + 1, :n + 1], Aa[-1, -1] = A, 1.0
    rec = observer_noise(Aa, np.concatenate([C, [1.0]]), M, c["Ts"], c["num"], c["den"])
    c["observer_noise"] = rec
    assert _section_failures(cert, MPC, law=fake) == []
    assert float("inf") in rec["observer_poles_hz"] and rec["bandwidth_hz"] == float("inf")
    # the pole as an eigensolver may leave it, 1e-16: |ln p| / (2 pi Ts) = 1466 Hz
    hz = float(-np.log(1e-16) / (2 * np.pi * c["Ts"]))
    rounded = copy.deepcopy(cert)
    r = rounded["controller"]["observer_noise"]
    r["observer_poles_hz"] = [hz if v == float("inf") else v for v in r["observer_poles_hz"]]
    r["bandwidth_hz"], r["fastest_time_constant_s"] = hz, 1.0 / (2 * np.pi * hz)
    assert _section_failures(rounded, MPC, law=fake) == []
    slow = copy.deepcopy(rounded)
    s = slow["controller"]["observer_noise"]
    s["observer_poles_hz"] = [100.0 if v == hz else v for v in s["observer_poles_hz"]]
    s["bandwidth_hz"], s["fastest_time_constant_s"] = 100.0, 1.0 / (2 * np.pi * 100.0)
    msg = "\n".join(_section_failures(slow, MPC, law=fake))
    assert f"{_msg(slow, 'observer_poles_hz (sorted)')}: checker" in msg, msg
    assert f"{_msg(slow, 'bandwidth_hz')}: checker" in msg, msg


def test_old_lock_without_the_section_is_not_checked():
    cert = _cert("ipmc1-position-mpc")
    assert "observer_noise" not in cert["controller"]
    assert _section_failures(cert, "ipmc1-position-mpc") == []
    stripped = copy.deepcopy(_cert(LQR_KALMAN))
    del stripped["controller"]["observer_noise"]
    assert _section_failures(stripped, LQR_KALMAN) == []
