"""One test per committed -robust certificate: the independent checker must agree with every number in it.

The -robust third of test_certificates.py (see there), in a file of its own so that ``make test``'s two
processes, which take the suite a file at a time, share it: each of these certificates holds three
Monte-Carlo sets of members and the design members, every one of which the checker re-derives.
The -robust MPCs are checked by test_certificates_mpc_robust.py.
"""
from __future__ import annotations

import pytest

from .checker import DIFFS, check_certificate
from .test_certificates import MPC_ROBUST_CERTS, ROBUST_CERTS


def test_there_are_robust_certificates():
    assert len(ROBUST_CERTS) + len(MPC_ROBUST_CERTS) >= 6


@pytest.mark.parametrize("cert", ROBUST_CERTS, ids=[p.stem for p in ROBUST_CERTS])
def test_certificate(cert):
    report = check_certificate(cert)
    assert report.ok
    for note in report.notes:
        print(f"{cert.name}: note: {note}")
    assert DIFFS
