"""Synthesis speed: the CasADi NLP against a derivative-free baseline on ipmc1-position-pid.

The baseline solves the same problem the way the dissertation's tool does: simulate the
loop (the same exact simulator) and search the gains with Nelder-Mead, the requirements as
penalties. Both are judged by the exact verifier: wall time, and the achieved objective
(worst 5 % settling time, s) of a design that meets every requirement.
"""
from __future__ import annotations

import math
import time

import numpy as np
from scipy.optimize import minimize

from synth.families.pid import _design
from synth.pipeline import design_and_verify
from synth.spec.load import load_problem
from synth.verify.verifier import verify

SPEC = "specs/ipmc1-position-pid.yaml"


def _penalised(problem, x):
    Kp, Ki, Kd = x
    cfg = problem.controller
    d = _design(problem, 1.0, Kp, Ki, Kd, float(cfg.anti_windup), cfg.form, cfg.derivative_filter, {}, "baseline")
    v = verify(problem, d)
    pen = 0.0
    for _, r in v.failures():
        pen += (abs(r.slack) / abs(r.limit) if (r.limit and math.isfinite(r.value)) else 10.0)
    ts = v.worst("settling_time")
    ts = ts if (ts is not None and math.isfinite(ts)) else 100.0
    return ts + 100.0 * pen, v


def baseline(problem, x0, maxfev=400):
    best = {"f": math.inf}

    def f(x):
        val, v = _penalised(problem, x)
        if v.passed and val < best["f"]:
            best.update(f=val, x=x.copy())
        return val
    t0 = time.perf_counter()
    res = minimize(f, x0, method="Nelder-Mead", options={"maxfev": maxfev, "xatol": 1e-4, "fatol": 1e-4})
    wall = time.perf_counter() - t0
    return wall, best.get("f", math.inf), res.nfev


def nlp(problem):
    t0 = time.perf_counter()
    d, v, _ = design_and_verify(problem)
    wall = time.perf_counter() - t0
    return wall, (v.worst("settling_time") if v.passed else math.inf), d


def run(reps: int = 5) -> dict:
    problem = load_problem(SPEC)
    walls, objs = [], []
    for _ in range(reps):
        w, o, d = nlp(problem)
        walls.append(w)
        objs.append(o)
    x0 = np.array([0.59, 1.05, 0.0])  # the SIMC start scaled to the phase margin, as the NLP's first start
    bw, bo = [], []
    for _ in range(reps):
        w, o, nfev = baseline(problem, x0)
        bw.append(w)
        bo.append(o)
    return {"nlp_wall_s": float(np.median(walls)), "nlp_settling_s": float(np.median(objs)),
            "baseline_wall_s": float(np.median(bw)), "baseline_settling_s": float(np.median(bo)),
            "baseline_evaluations": nfev, "speedup": float(np.median(bw) / np.median(walls))}


if __name__ == "__main__":
    import json
    print(json.dumps(run(1), indent=2))
