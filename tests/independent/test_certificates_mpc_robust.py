"""One test per committed -robust MPC certificate: the independent checker must agree with every number in it.

The -robust MPC part of test_certificates_robust.py, in a file of its own so that ``make test``'s two processes,
which take the suite a file at a time, share the work. An MPC's replay (its QP law on synth's trajectories of the
design members' scenarios) needs synth's CSVs: ``synth verify --recorded-members --out`` writes them after
verifying the design and its design members again, without the Monte-Carlo of its members (each saturated sample
a QP; ``make compile`` re-runs that Monte-Carlo). The checker derives the members' loops and every recorded count
and bound itself either way.
"""
from __future__ import annotations

from pathlib import Path

import pytest

from .test_certificates import MPC_ROBUST_CERTS
from .test_certificates_mpc import check_replayed, synth_csvs


def test_there_is_a_robust_mpc_certificate():
    assert MPC_ROBUST_CERTS


@pytest.fixture(scope="module")
def mpc_trajectories(tmp_path_factory) -> Path:
    return synth_csvs(MPC_ROBUST_CERTS, tmp_path_factory.mktemp("mpc-robust-csv"), "--recorded-members")


@pytest.mark.parametrize("cert", MPC_ROBUST_CERTS, ids=[p.stem for p in MPC_ROBUST_CERTS])
def test_mpc_certificate(cert, mpc_trajectories):
    check_replayed(cert, mpc_trajectories)
