"""One test per committed certificate: the independent checker must agree with every number in it.

The checker (``checker.py`` beside this file) shares no code with ``synth``; the only contact is
running the ``synth`` command line in a subprocess (``synth verify SPEC --controllers DIR --out DIR``,
no re-solve) to obtain an MPC certificate's per-sample trajectories (replay of the QP law).  The largest differences seen per quantity are written to
``diff-summary.txt`` in pytest's base temporary directory at the end of the module.
"""
from __future__ import annotations

import pytest

import json

from .checker import DIFFS, certificate_files, check_certificate, diff_summary


def _is_mpc(path) -> bool:
    return json.loads(path.read_text(encoding="utf-8"))["controller"].get("type") == "mpc"


# the MPC certificates (their QP replays take most of the checker's time) are checked by
# test_certificates_mpc.py, a file of its own so that the two test processes share the work
CERTS = [p for p in certificate_files() if not _is_mpc(p) and not p.stem.endswith("-robust")]
MPC_CERTS = [p for p in certificate_files() if _is_mpc(p) and not p.stem.endswith("-robust")]
# the -robust certificates (three sets of members and their design members each) by test_certificates_robust.py,
# likewise; an MPC among them apart, because its replay needs synth's trajectories
ROBUST_CERTS = [p for p in certificate_files() if p.stem.endswith("-robust") and not _is_mpc(p)]
MPC_ROBUST_CERTS = [p for p in certificate_files() if p.stem.endswith("-robust") and _is_mpc(p)]


@pytest.fixture(scope="module", autouse=True)
def _summary(tmp_path_factory):
    """At the end of the module, write the largest differences seen per quantity."""
    yield
    base = tmp_path_factory.getbasetemp()
    (base / "diff-summary.txt").write_text(diff_summary() + "\n", encoding="utf-8")


def test_there_are_certificates():
    """Every kind is committed, and each certificate is checked by exactly one of the four files."""
    assert CERTS and MPC_CERTS and ROBUST_CERTS and MPC_ROBUST_CERTS, "no certificates of some kind in controllers/"
    assert sorted(CERTS + MPC_CERTS + ROBUST_CERTS + MPC_ROBUST_CERTS) == certificate_files()


@pytest.mark.parametrize("cert", CERTS, ids=[p.stem for p in CERTS])
def test_certificate(cert):
    report = check_certificate(cert)
    assert report.ok
    for note in report.notes:
        print(f"{cert.name}: note: {note}")
    assert DIFFS  # every check records what it compared
