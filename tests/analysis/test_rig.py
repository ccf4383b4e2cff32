"""What a rig needs: the sensor-noise voltage (H2 norm), load metrics, and the computation delay in every model."""
import math
from pathlib import Path

import numpy as np

from synth.analysis.load import LoadWindow, load_metrics
from synth.analysis.noise import noise_to_input_h2
from synth.families.pid import pid_realization
from synth.plant.library import load_plant
from synth.search.evaluate import BatchEvaluator, ControllerBatch
from synth.sim.closedloop import simulate, tf_to_ss
from synth.spec.load import load_problem
from synth.verify.verifier import verify

DATA = Path(__file__).resolve().parents[1] / "data"


def test_noise_h2_is_the_impulse_response_energy():
    """||C S||_2 from the Lyapunov equation = the sum of the squared u_cmd response to a unit noise impulse."""
    p = load_plant("tests/data/plants/lag-dead-time.yaml")
    G = tf_to_ss(p.num, p.den)
    ctrl, aw = pid_realization(1.0, 1.2, 1.0, 0.02, 2.0, p.Ts, 0.05, "zoh", 1.0, 0.0)
    t = np.arange(4000) * p.Ts
    w = np.zeros(t.size)
    w[0] = 1.0
    tr = simulate(G, ctrl, t, np.zeros(t.size), noise=w, anti_windup=aw)  # no limits: the linear loop
    assert abs(tr.u_cmd[-1]) < 1e-12
    assert math.isclose(noise_to_input_h2(G, ctrl), math.sqrt(np.sum(tr.u_cmd ** 2)), rel_tol=1e-9)


def test_load_metrics_by_definition():
    t = np.arange(10) * 0.1
    r = np.ones(10)
    y = np.array([1, 1, 0.5, 0.8, 0.95, 1.2, 0.99, 1.0, 1.0, 0.7])
    w = (LoadWindow(0, 2, 9, 0.2, 1.0), LoadWindow(1, 9, 10, 0.9, 0.0), LoadWindow(2, 0, 2, 0.0, 0.0))
    m = load_metrics(t, r, y, w, 0.1, band=0.05)
    assert np.allclose(m["peak_error"][0], [0.5, 0.3, 0.0])
    assert np.allclose(m["iae"][0], [0.1 * (0.5 + 0.2 + 0.05 + 0.2 + 0.01), 0.03, 0.0])
    # window 0: last sample outside the band is k = 5 (|e| = 0.2), recovered from k = 6: 0.6 - 0.2 s
    assert np.allclose(m["recovery_time_s"][0], [0.4, math.inf, 0.0])


def test_rig_spec_engine_scores_what_verification_checks():
    """computation_delay: 1 sample is z^-1 on the plant; the engine's rig values are the verifier's."""
    pr = load_problem(DATA / "rig-pid.yaml")
    assert pr.computation_delay_samples == 1 and pr.plant.input_delay_samples == 1 and pr.plant.den[-1] == 0
    assert tf_to_ss(pr.plant.num, pr.plant.den).delay_form[1] == 1
    sc = pr.scenarios[0]
    assert sc.load_events == ((6.0, -0.5),) and sc.load[sc.t >= 6.0 - 1e-9].min() == -0.5
    assert sc.windows[0].k1 == sc.load_windows[0].k0  # the step is judged up to the load event
    ctrl, aw = pid_realization(1.0, 2.0, 2.0, 0.0, 1.0, pr.Ts, 0.05, "zoh", 1.0, 0.0)
    from synth.families.base import Design
    design = Design(family="pid", parameters={}, controller=ctrl, anti_windup=aw, num=np.array([1.0]),
                    den=np.array([1.0]))
    ver = verify(pr, design)
    mine = {r.name: r.value for r in ver.scenarios[0].requirements}
    res = BatchEvaluator(pr).evaluate(ControllerBatch.of(ctrl, aw), table=True)
    theirs = {c.name: res.values[0, k] for k, c in enumerate(res.columns) if c.scenario is not None}
    for name in ("input_noise_rms", "peak_error", "iae", "recovery_time"):
        assert math.isclose(mine[name], theirs[name], rel_tol=1e-12, abs_tol=1e-15), name


def test_the_mpc_predicts_with_the_computation_delay(tmp_path):
    """The MPC's prediction model is the delayed plant: C (zI - A)^-1 B = G(z) z^-2 for 2 samples of delay."""
    (tmp_path / "plants").mkdir()
    (tmp_path / "plants" / "lag.yaml").write_text((DATA / "plants" / "lag.yaml").read_text())
    spec = tmp_path / "rig-mpc.yaml"
    spec.write_text("plant: plants/lag.yaml\ncontroller: {family: mpc, horizon: 20, weights: {q: 1, rho: 1e-3, "
                    "sigma: 1e-3}}\nactuator: {min: -10 V, max: 10 V}\ncomputation_delay: 0.1 s\n"
                    "requirements: {overshoot_max: 20 %}\n"
                    "scenarios:\n  - {name: s, duration: 2 s, reference: [{at: 0.1 s, value: 1 mm}]}\n")
    pr = load_problem(spec)
    assert pr.computation_delay_samples == 2
    from synth.families.mpc import mpc_design
    d = mpc_design(pr, pr.controller, 20, 1.0, 1e-3, 1e-3)
    A, B, C = d.runner.A, d.runner.B, d.runner.C
    assert A.shape == (3, 3)
    p = load_plant(tmp_path / "plants" / "lag.yaml")
    for z in (0.3 + 0.4j, -0.7, 1.5j):
        model = (C @ np.linalg.solve(z * np.eye(3) - A, B)).item()
        assert np.isclose(model, np.polyval(p.num, z) / np.polyval(p.den, z) * z ** -2, rtol=1e-12)
