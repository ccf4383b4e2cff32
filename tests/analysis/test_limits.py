"""The physical limit on settling: exact on a plant whose fastest settling is known in closed form."""
import numpy as np
import pytest

from synth.analysis.limits import limit_key, settling_time_lower_bound
from synth.sim.closedloop import DiscreteSS

A, B, TS = 0.95, 0.05, 0.01           # y(k+1) = 0.95 y(k) + 0.05 u(k): DC gain 1
PLANT = DiscreteSS(np.array([[A]]), np.array([B]), np.array([1.0]), 0.0)


def _fastest_entry(target, umax, band):
    """First sample at which full voltage brings y into the band (from rest); the band can be held from there."""
    y, k = 0.0, 0
    while y < (1 - band) * target:
        y = A * y + B * umax
        k += 1
    assert y <= (1 + band) * target  # no jump over the band at these numbers
    return k


@pytest.mark.parametrize("target", [0.5, 0.8, 0.95])
def test_bound_is_exact_to_one_sample(target):
    K = _fastest_entry(target, 1.0, 0.05)
    res = settling_time_lower_bound(PLANT, TS, 0.0, target, -1.0, 1.0, 5.0, t_upper=2.0)
    # settling by sample K is possible (bang-bang, then hold), by K - 1 it is proven impossible
    assert res["proven_impossible_samples"] == K - 1
    assert res["lower_bound_s"] == pytest.approx((K - 1) * TS)
    assert not res["settling_impossible"] and res["lp_unknown"] == 0


def test_a_settling_requirement_below_the_limit_is_proven_impossible():
    K = _fastest_entry(0.8, 1.0, 0.05)
    res = settling_time_lower_bound(PLANT, TS, 0.0, 0.8, -1.0, 1.0, 5.0, t_upper=(K - 3) * TS)
    assert res["settling_impossible"] and res["lower_bound_s"] == pytest.approx((K - 3) * TS)


def test_the_key_changes_with_everything_the_bound_depends_on():
    k = limit_key(PLANT, TS, 0.0, 0.8, -1.0, 1.0, 5.0, 2.0)
    assert k == limit_key(PLANT, TS, 0.0, 0.8, -1.0, 1.0, 5.0, 2.0)
    other = DiscreteSS(np.array([[A]]), np.array([B * (1 + 1e-15)]), np.array([1.0]), 0.0)
    for k2 in (limit_key(other, TS, 0.0, 0.8, -1.0, 1.0, 5.0, 2.0), limit_key(PLANT, TS, 0.0, 0.8, -1.0, 1.0, 2.0, 2.0),
               limit_key(PLANT, TS, 0.0, 0.8, -1.0, 0.9, 5.0, 2.0), limit_key(PLANT, TS, 0.0, 0.8, -1.0, 1.0, 5.0, 3.0)):
        assert k2 != k


def _delayed(N, num=(B,), den=(1.0, -A)):
    """tf_to_ss of num / (den z^N): the delay-line form (what plant_ss gives) and the shift-register states."""
    from synth.sim.closedloop import tf_to_ss
    d = np.concatenate([np.asarray(den, float), np.zeros(N)])
    return tf_to_ss(num, d), tf_to_ss(num, d, input_delay=0)


@pytest.mark.parametrize("N", [3, 5])
@pytest.mark.parametrize("start,target,band,t_up", [(0.0, 0.8, 5.0, 2.0), (0.0, 0.5, 2.0, 1.0), (0.3, -0.6, 2.0, 2.0),
                                                    (0.0, 0.8, 5.0, 0.2)])
def test_dead_time_shifts_the_undelayed_bound_exactly(N, start, target, band, t_up):
    """The shifted bound (LP on the undelayed plant, plus N) is the LP's on the delayed realisation, in samples."""
    shifted_plant, states = _delayed(N)
    s = settling_time_lower_bound(shifted_plant, TS, start, target, -1.0, 1.0, band, t_upper=t_up)
    d = settling_time_lower_bound(states, TS, start, target, -1.0, 1.0, band, t_upper=t_up)
    assert s["input_delay_samples"] == N and "input_delay_samples" not in d
    assert s["proven_impossible_samples"] == d["proven_impossible_samples"]
    assert s["lower_bound_s"] == d["lower_bound_s"] and s["settling_impossible"] == d["settling_impossible"]
    assert s["lp_unknown"] == d["lp_unknown"] == 0
    u = settling_time_lower_bound(PLANT, TS, start, target, -1.0, 1.0, band, t_upper=t_up - N * TS)
    assert s["proven_impossible_samples"] == N + u["proven_impossible_samples"]  # the undelayed plant's limit, shifted


def test_dead_time_longer_than_the_search_needs_no_lp():
    """Every K <= N is impossible (y_k = start until the first input arrives): no LP is solved."""
    shifted_plant, _ = _delayed(30)
    s = settling_time_lower_bound(shifted_plant, TS, 0.0, 0.8, -1.0, 1.0, 5.0, t_upper=0.2)
    assert s["settling_impossible"] and s["proven_impossible_samples"] == 20 and s["lp_solves"] == 0
    assert s["lower_bound_s"] == 20 * TS


def test_dead_time_with_feedthrough_keeps_one_sample_in_the_lp():
    """An undelayed model with feedthrough: its output moves at once, so the shift is N - 1 (and still exact)."""
    num, den = (0.3, 0.05 - 0.3 * A), (1.0, -A)   # 0.3 + 0.05 / (z - A): feedthrough, DC gain 0.3 + 1
    shifted_plant, states = _delayed(4, num, den)
    assert float(shifted_plant.delay_form[0].D) != 0
    for target in (0.5, 1.0):
        s = settling_time_lower_bound(shifted_plant, TS, 0.0, target, -1.0, 1.0, 5.0, t_upper=1.0)
        d = settling_time_lower_bound(states, TS, 0.0, target, -1.0, 1.0, 5.0, t_upper=1.0)
        assert s["input_delay_samples"] == 3 and s["proven_impossible_samples"] == d["proven_impossible_samples"]


def test_the_key_of_a_delayed_plant_names_the_delay_and_an_undelayed_key_is_unchanged():
    import hashlib
    from synth.analysis.limits import LIMIT_VERSION, LP_SETTINGS
    # the key as every earlier version computed it, for a plant without dead time (the locks' cached bounds)
    h = hashlib.sha256()
    for arr in (PLANT.A, PLANT.B, PLANT.C, np.atleast_1d(PLANT.D)):
        h.update(np.ascontiguousarray(np.asarray(arr, float)).tobytes())
    h.update(repr((TS, 0.0, 0.8, -1.0, 1.0, 5.0, 2.0, LIMIT_VERSION, sorted(LP_SETTINGS.items()))).encode())
    assert limit_key(PLANT, TS, 0.0, 0.8, -1.0, 1.0, 5.0, 2.0) == h.hexdigest()
    keys = {limit_key(_delayed(N)[0], TS, 0.0, 0.8, -1.0, 1.0, 5.0, 2.0) for N in (1, 2, 3)}
    assert len(keys) == 3 and h.hexdigest() not in keys
    # the delay-line form and the shift-register states of one model are solved differently: their keys differ too
    assert limit_key(_delayed(3)[1], TS, 0.0, 0.8, -1.0, 1.0, 5.0, 2.0) not in keys
