"""One test per committed MPC certificate: the independent checker must agree with every number in it.

The MPC half of test_certificates.py (see there), in a file of its own: ``make test`` runs the
suite in two processes a file at a time, and these checks (the QP law replayed on every
scenario) are the longest. synth's per-scenario CSVs of every MPC lock (what the checker replays
through its own law) come from one ``synth verify --out`` of all of them, as ``mpc_trajectories``
would write them one by one.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from .checker import DIFFS, ROOT, check_certificate
from .test_certificates import MPC_CERTS


def synth_csvs(certs: list, out: Path, *options: str) -> Path:
    """synth's per-scenario CSVs of the locks ``certs``, from one ``synth verify SPECS --out OUT [options]``."""
    specs = [json.loads(p.read_text(encoding="utf-8"))["spec"] for p in certs]
    exe = Path(sys.executable).parent / "synth"
    cmd = ([str(exe)] if exe.exists() else [sys.executable, "-m", "synth.cli"]) + ["verify", *specs, "--out", str(out),
                                                                                  *options]
    env = {k: v for k, v in os.environ.items() if k != "SYNTH_PLANTS"}
    p = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=900, env=env, check=False)
    assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-2000:]
    return out


@pytest.fixture(scope="module")
def trajectories(tmp_path_factory) -> Path:
    return synth_csvs(MPC_CERTS, tmp_path_factory.mktemp("mpc-csv"))


def test_there_are_mpc_certificates():
    assert MPC_CERTS


def check_replayed(cert: Path, csvs: Path) -> None:
    """The checker on the MPC lock ``cert``, replaying synth's CSVs of its spec from ``csvs`` (:func:`synth_csvs`)."""
    traj = csvs / Path(json.loads(cert.read_text(encoding="utf-8"))["spec"]).stem
    assert any(traj.glob("*.csv")), traj
    report = check_certificate(cert, trajectory_dir=traj)
    assert report.ok
    for note in report.notes:
        print(f"{cert.name}: note: {note}")
    assert DIFFS  # every check records what it compared


@pytest.mark.parametrize("cert", MPC_CERTS, ids=[p.stem for p in MPC_CERTS])
def test_certificate(cert, trajectories):
    check_replayed(cert, trajectories)
