"""The checker's cross-check of its crossovers against python-control's stability margins."""
import json
import math

import numpy as np

from .checker import ROOT, CheckReport, _Ctx, _margins_cross_check, _pm_deg, loop_margins, polyresp


def _loop():
    d = json.loads((ROOT / "tests" / "data" / "off-circle-crossover-loop.json").read_text())
    return np.polymul(d["num_C"], d["num_G"]), np.polymul(d["den_C"], d["den_G"]), d["Ts"]


def _check(numL, denL, Ts, mg):
    cx = _Ctx("loop.json", {}, CheckReport("loop.json"))
    _margins_cross_check(cx, "loop", numL, denL, Ts, mg)
    return cx.report


def test_an_off_circle_root_of_python_control_is_read_again_on_the_unit_circle():
    """python-control's 'poly' method keeps a root of |L|^2 = 1 at |z| = 0.895 as the 2.26 Hz crossover and gives the
    PM of L there (-1.7 deg); on the unit circle, where the checker and its 'frd' method evaluate L, it is 71.9 deg."""
    numL, denL, Ts = _loop()
    mg = loop_margins(numL, denL, Ts)
    (x,) = mg["crossovers"]  # one gain crossover: evaluated directly on the circle
    L = complex(polyresp(numL, denL, np.exp(2j * math.pi * np.array([x["hz"]]) * Ts))[0])
    assert abs(abs(L) - 1.0) < 1e-9 and math.isclose(x["hz"], 2.26887, rel_tol=1e-5)
    assert math.isclose(abs(_pm_deg(L)), 71.8718, abs_tol=1e-3)
    rep = _check(numL, denL, Ts, mg)
    assert rep.failures == [], rep.failures
    # the root python-control's 'poly' method finds is that of an ill-conditioned polynomial: where it lands (here at
    # |z| = 0.895) can move with the LAPACK build, so the cases expected are those its PM on this machine gives
    import warnings
    import control
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        _, pm, _, _, wgc, _ = control.stability_margins(control.tf(numL, denL, Ts), returnall=True)
    off = 0
    for w, p_ in zip(np.atleast_1d(wgc), np.atleast_1d(pm)):
        Lw = complex(polyresp(numL, denL, np.exp(1j * float(w) * Ts)[None])[0])
        off += abs(abs(Lw) - 1.0) <= 2e-2 and abs(_pm_deg(Lw) - float(p_)) > 5.0
    st = rep.stats["python_control"]
    assert st.get("off_circle", 0) == off and st["max_pm_deg"] < 5.0
    assert (off == 0) or any("off-circle root" in n and "frd method gives 71.87" in n for n in rep.notes), rep.notes


def test_a_phase_that_disagrees_on_the_circle_too_still_fails(monkeypatch):
    """The frd re-reading excuses only python-control's evaluation point: a loop whose phase at the crossover is not the
    one python-control finds (here the checker's L turned by 40 deg: the same |L|, another angle) is a failure."""
    from . import checker
    numL, denL, Ts = _loop()
    mg = loop_margins(numL, denL, Ts)
    turn = np.exp(1j * math.radians(40.0))
    monkeypatch.setattr(checker, "polyresp", lambda n, d, z: polyresp(n, d, z) * turn)
    rep = _check(numL, denL, Ts, mg)
    assert any("python-control PM at" in f and "vs python-control" in f for f in rep.failures), rep.failures
