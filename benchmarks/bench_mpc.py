"""MPC per-step solve time at horizons 25, 50 and 100 on ipmc1-position.

The 0.6 mm step and the 1 mm step (which keeps the voltage limit active, so every sample
solves the QP with OSQP). Reported: per-sample controller time (shortcut or QP) and OSQP
solve time alone, median / p99 / max in ms.
"""
from __future__ import annotations

import time

import numpy as np

from synth.families.mpc import MPCConfig, mpc_design
from synth.sim.runner import simulate_runner
from synth.spec.load import load_problem


def run(reps: int = 5) -> dict:
    problem = load_problem("specs/ipmc1-position-mpc.yaml")
    G = problem.plant_ss()
    t = np.arange(2500) * problem.Ts
    out = {}
    for N in (25, 50, 100):
        d = mpc_design(problem, MPCConfig(family="mpc"), N, 1.0, 1e-4, 1.0)
        row = {}
        for label, step in (("step_0.6mm", 0.6), ("step_1mm_saturated", 1.0)):
            p99s, maxs, meds, qps = [], [], [], []
            osqp_times = []
            for _ in range(reps):
                c = d.runner
                orig = c.solver.solve
                solve_times = []

                def timed(*a, **k):
                    t0 = time.perf_counter()
                    r = orig(*a, **k)
                    solve_times.append(time.perf_counter() - t0)
                    return r
                c.solver.solve = timed
                simulate_runner(G, c, t, np.where(t >= 0.2, step, 0.0), u_limits=(-3, 3))
                c.solver.solve = orig
                ms = np.asarray(c.stats.times_s) * 1e3
                p99s.append(np.percentile(ms, 99))
                maxs.append(ms.max())
                meds.append(np.median(ms))
                qps.append(c.stats.osqp_calls)
                if solve_times:
                    osqp_times.append(np.percentile(np.asarray(solve_times) * 1e3, 99))
            row[label] = {"step_ms_median": float(np.median(meds)), "step_ms_p99": float(np.median(p99s)),
                          "step_ms_max": float(np.median(maxs)), "qp_solves": int(np.median(qps)),
                          "osqp_solve_ms_p99": float(np.median(osqp_times)) if osqp_times else None}
        out[f"N={N}"] = row
    return out


if __name__ == "__main__":
    import json
    print(json.dumps(run(1), indent=2))
