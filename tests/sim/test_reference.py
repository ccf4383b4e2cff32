import numpy as np

from synth.sim.reference import ReferenceEvent, reference_signal, step_windows


def test_steps_and_ramp_profile():
    t = np.arange(0, 10.001, 0.5)
    evs = [ReferenceEvent(1.0, 2.0), ReferenceEvent(3.0, 4.0, ramp_s=2.0), ReferenceEvent(8.0, 1.0)]
    r = reference_signal(evs, t)
    assert r[t < 1].max() == 0 and r[(t >= 1) & (t < 3)].min() == 2
    assert r[np.searchsorted(t, 4.0)] == 3.0 and r[np.searchsorted(t, 5.0)] == 4.0
    assert r[-1] == 1.0
    w = step_windows(evs, t)
    assert [(x.start, x.value) for x in w] == [(0.0, 2.0), (4.0, 1.0)]   # the ramp is not a step
    assert w[0].k1 == np.searchsorted(t, 3.0)
