"""What a rig needs: the sensor-noise voltage (H2 norm), load metrics, and the computation delay in every model."""
import json
import math
from fractions import Fraction
from pathlib import Path

import numpy as np
import scipy.linalg as sla

import synth.analysis.noise as noise
from synth.analysis.load import LoadWindow, load_metrics
from synth.analysis.noise import h2_norms, noise_to_input_h2
from synth.certificate import design_from_certificate
from synth.families.pid import pid_realization
from synth.plant.library import load_plant
from synth.search.evaluate import BatchEvaluator, ControllerBatch
from synth.sim.closedloop import simulate, tf_to_ss
from synth.spec.load import load_problem
from synth.verify.verifier import verify

DATA = Path(__file__).resolve().parents[1] / "data"
ROOT = Path(__file__).resolve().parents[2]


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


# ------------------------------------------------------------------------------------------------
# h2_norms on a stack: against per-system scipy solves and against exact arithmetic
# ------------------------------------------------------------------------------------------------
def _bilinear_h2(A, B, C, D):
    """Per system: the eigenvalues' Schur test and scipy's bilinear Lyapunov solve (h2_norms before it was batched)."""
    out = np.full(len(A), math.inf)
    for i in range(len(A)):
        if not all(np.all(np.isfinite(x)) for x in (A[i], B[i], C[i], D[i])):
            continue
        if A.shape[1] == 0:
            out[i] = abs(D[i])
        elif np.max(np.abs(np.linalg.eigvals(A[i]))) < 1.0:
            P = sla.solve_discrete_lyapunov(A[i], np.outer(B[i], B[i]), method="bilinear")
            out[i] = math.sqrt(D[i] ** 2 + C[i] @ P @ C[i])
    return out


def _exact_h2(A, b, c, d):
    """sqrt(d^2 + c P c^T) by iterative refinement with the residual R = A P A^T + b b^T - P in exact rational
    arithmetic (P the sum of float64 corrections, each scipy's bilinear solve of the last residual), to a last
    correction below 1e-20 of the value."""
    n = len(b)
    Af = [[Fraction(x) for x in row] for row in A]
    Q = [[Fraction(b[i]) * Fraction(b[j]) for j in range(n)] for i in range(n)]
    cf = [Fraction(x) for x in c]
    P = [[Fraction(0)] * n for _ in range(n)]
    R, value, last = Q, Fraction(0), None
    for _ in range(6):
        X = sla.solve_discrete_lyapunov(A, np.array([[float(x) for x in row] for row in R]), method="bilinear")
        step = [[Fraction(x) for x in row] for row in X]
        P = [[P[i][j] + step[i][j] for j in range(n)] for i in range(n)]
        last = sum(cf[i] * step[i][j] * cf[j] for i in range(n) for j in range(n))
        value += last
        AP = [[sum(Af[i][k] * P[k][j] for k in range(n)) for j in range(n)] for i in range(n)]
        R = [[sum(AP[i][k] * Af[j][k] for k in range(n)) + Q[i][j] - P[i][j] for j in range(n)] for i in range(n)]
        if abs(last) <= 1e-20 * abs(value):
            break
    assert abs(last) <= 1e-20 * abs(value), "the exact reference did not converge"
    return math.sqrt(float(Fraction(d) ** 2 + value))


def _near_unit_circle(n, radii, cond, rng):
    """Poles at the radii, angles 0.001-0.05 rad (a slow real one if n is odd), in a basis of condition ``cond``."""
    L, i, k = np.zeros((n, n)), 0, 0
    while i < n:
        r = radii[k % len(radii)]
        k += 1
        if i + 1 < n:
            th = rng.uniform(0.001, 0.05)
            L[i:i + 2, i:i + 2] = r * np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
            i += 2
        else:
            L[i, i] = r
            i += 1
    V = np.linalg.qr(rng.normal(size=(n, n)))[0] @ np.diag(np.geomspace(1, cond, n)) @ np.linalg.qr(
        rng.normal(size=(n, n)))[0]
    return V @ L @ np.linalg.inv(V)


def _non_normal(n, s, rng):
    """Q T Q^T, T upper triangular: eigenvalues in (-0.85, 0.85), off-diagonal entries of size s (transient growth)."""
    T = np.triu(rng.normal(size=(n, n)) * s, 1) + np.diag(rng.uniform(-0.85, 0.85, n))
    Q = np.linalg.qr(rng.normal(size=(n, n)))[0]
    return Q @ T @ Q.T


def _mixed_stack(n, rng):
    """(A, B, C, D, expected inf) of random stable, near-unit-circle, non-normal, unstable and non-finite systems."""
    rows, inf = [], []

    def add(A, b=None, c=None, d=None, unstable=False):
        rows.append((A, rng.normal(size=n) if b is None else b, rng.normal(size=n) if c is None else c,
                     rng.normal() if d is None else d))
        inf.append(unstable)

    for _ in range(3):                                       # random, spectral radius 0.2-0.95
        M = rng.normal(size=(n, n))
        add(M * rng.uniform(0.2, 0.95) / np.max(np.abs(np.linalg.eigvals(M))))
    add(_near_unit_circle(n, (0.9995, 0.9999, 0.99999), 1.0, rng))
    add(_near_unit_circle(n, (0.99999, 0.9999), 10.0, rng))
    add(_non_normal(n, 1.0, rng))
    add(_non_normal(n, 3.0 / math.sqrt(n), rng))
    add(rng.normal(size=(n, n)) * 0.2, b=np.zeros(n))         # no input: |D|
    M = rng.normal(size=(n, n))
    add(M * 1.02 / np.max(np.abs(np.linalg.eigvals(M))), unstable=True)
    T = np.triu(rng.normal(size=(n, n)), 1) + np.diag(np.r_[rng.uniform(-0.5, 0.5, n - 1), 1.0])
    add(T, unstable=True)                                    # a pole at z = 1 exactly (an open integrator)
    for hidden in (1.05, 1.0):                               # unstable or marginal, seen by neither b nor c
        A = np.zeros((n, n))
        A[:n - 1, :n - 1] = rng.normal(size=(n - 1, n - 1)) * 0.3 / math.sqrt(n)
        A[n - 1, n - 1] = hidden
        add(A, b=np.r_[rng.normal(size=n - 1), 0.0], c=np.r_[rng.normal(size=n - 1), 0.0], unstable=True)
    A = rng.normal(size=(n, n)) * 0.1
    add(np.where(np.eye(n) > 0, np.nan, A), unstable=True)   # not finite: A, B, C, D in turn
    add(A, b=np.full(n, np.inf), unstable=True)
    add(A, c=np.r_[np.nan, np.ones(n - 1)], unstable=True)
    add(A, d=np.nan, unstable=True)
    A, B, C, D = (np.array([r[k] for r in rows]) for k in range(4))
    return A, B, C, D, np.array(inf)


def test_h2_norms_of_a_mixed_stack_are_the_per_system_bilinear_solves():
    rng = np.random.default_rng(20240611)
    for n in (2, 5, 9, 16):
        A, B, C, D, inf = _mixed_stack(n, rng)
        mine, ref = h2_norms(A, B[:, :, None], C[:, None, :], D), _bilinear_h2(A, B, C, D)
        assert np.array_equal(np.isinf(ref), inf) and np.array_equal(np.isinf(mine), inf), n
        assert np.allclose(mine[~inf], ref[~inf], rtol=1e-9, atol=0), (n, np.max(np.abs(mine[~inf] / ref[~inf] - 1)))
    # n == 0: the feedthrough alone
    assert np.array_equal(h2_norms(np.zeros((3, 0, 0)), np.zeros((3, 0)), np.zeros((3, 0)), [2.0, -3.0, np.nan]),
                          [2.0, 3.0, math.inf])


def _committed_loops(stem, plants, monkeypatch):
    """The closed loops (A, B, C, D) from the noise to u of a committed design on the given plants (num, den)."""
    cert = json.loads((ROOT / "controllers" / f"{stem}.json").read_text())
    design = design_from_certificate(cert)
    b = ControllerBatch.of(design.controller, design.anti_windup)
    rows, real = [], noise.h2_norms
    monkeypatch.setattr(noise, "h2_norms", lambda *a: rows.append(a) or real(*a))
    for num, den in plants(cert):
        noise.loop_noise_h2(tf_to_ss(num, den), b.A, b.By, b.C, np.asarray(b.Dy, float))
    monkeypatch.undo()
    n = rows[0][0].shape[1]
    return tuple(np.concatenate([np.reshape(r[k], shape) for r in rows])
                 for k, shape in ((0, (-1, n, n)), (1, (-1, n)), (2, (-1, n)), (3, -1)))


def test_h2_norms_on_a_committed_designs_loops(monkeypatch):
    """ipmc3-position-robust's LQR on its nominal plant, design members and the 150 members of its three sets."""
    every = lambda cert: [(p["num"], p["den"]) for p in cert["plants"]] + [
        (m["num"], m["den"]) for u in cert["verification"]["uncertainty"] for m in u["members"]]
    A, B, C, D = _committed_loops("ipmc3-position-robust", every, monkeypatch)
    assert A.shape == (155, 10, 10)
    mine = h2_norms(A, B, C, D)
    assert np.all(np.isfinite(mine))
    assert np.allclose(mine, _bilinear_h2(A, B, C, D), rtol=1e-9, atol=0)
    # a row's value does not depend on the rest of the stack (the verifier asks for one loop, the engine for many)
    alone = np.array([h2_norms(A[i:i + 1], B[i:i + 1], C[i:i + 1], D[i:i + 1])[0] for i in range(0, 155, 7)])
    assert np.allclose(alone, mine[::7], rtol=1e-14, atol=0)


def test_h2_norms_where_float64_solves_lose_digits(monkeypatch):
    """Exact arithmetic as the reference where scipy's bilinear solve and plain doubling are off by 1e-10-1e-7:
    ipmc1-position-robust's LQR on its five design plants (companion-form loops, powers growing ~1e3 before they
    decay; plain doubling is off by 6e-11-2e-10 on each, bilinear by up to 9e-10), and two strongly non-normal
    systems (transient growth ~1e4; bilinear off by ~1e-9 and ~1e-7)."""
    A, B, C, D = _committed_loops("ipmc1-position-robust", lambda cert: [(p["num"], p["den"]) for p in cert["plants"]],
                                  monkeypatch)
    assert A.shape == (5, 12, 12)
    mine = h2_norms(A, B, C, D)
    for i in range(5):
        assert math.isclose(mine[i], _exact_h2(A[i], B[i], C[i], D[i]), rel_tol=1e-11), i
    rng = np.random.default_rng(7)
    for n in (9, 16):
        A = _non_normal(n, 2.0, rng)
        b, c = rng.normal(size=n), rng.normal(size=n)
        assert math.isclose(h2_norms(A[None], b[None], c[None], [0.0])[0], _exact_h2(A, b, c, 0.0), rel_tol=1e-12), n
