"""One test per committed MPC certificate: the independent checker must agree with every number in it.

The MPC half of test_certificates.py (see there), in a file of its own: ``make test`` runs the
suite in two processes a file at a time, and these checks (the QP law replayed on every
scenario) are the longest.
"""
from __future__ import annotations

import pytest

from .checker import DIFFS, check_certificate
from .test_certificates import MPC_CERTS


def test_there_are_mpc_certificates():
    assert MPC_CERTS


@pytest.mark.parametrize("cert", MPC_CERTS, ids=[p.stem for p in MPC_CERTS])
def test_certificate(cert):
    report = check_certificate(cert)
    assert report.ok
    for note in report.notes:
        print(f"{cert.name}: note: {note}")
    assert DIFFS  # every check records what it compared
