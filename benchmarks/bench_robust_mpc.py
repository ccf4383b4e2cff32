"""`synth robust` of a committed MPC over 100 perturbed plants: whole-process time and where it goes.

    python benchmarks/bench_robust_mpc.py [REPS]

For ipmc1-position-mpc and ipmc2-force-mpc (``--perturb gain:20 --samples 100 --seed 0``):

* whole ``synth robust`` processes, median of REPS: as it runs by default (for an MPC one worker
  per 10 members, up to one per core) and in one process (``--jobs 1``); and once, in one process, the tree of
  :data:`BASELINE` (the commit before the compiled loop), whose reports must be the same member for
  member (numbers to :data:`synth.lock.VERIFY_REL_TOL`);
* where the time of one in-process, one-worker run goes: rebuilding the law, the members' loop
  analysis (margins, peaks), the amplitude rungs' linear runs, the scenario runs split into OSQP's
  compiled solve, the rest of the QP samples (Python) and the rest of the run (the compiled closed
  form, the plant), and everything else (metrics, summaries); with the QP count per scenario.

Target (issue 26): <= 30 s for 100 members on a 2-core machine, by default.
"""
from __future__ import annotations

import json
import math
import os
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from collections import Counter
from io import BytesIO
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BASELINE = "9cdf152"  # the commit before the MPC's compiled loop and the members on every core
SPECS = ("ipmc1-position-mpc", "ipmc2-force-mpc")
ARGS = ("--perturb", "gain:20", "--samples", "100", "--seed", "0", "--json")
TARGET_S = 30.0


def _robust(tree: Path, spec: str, extra=()) -> tuple[float, dict]:
    """One whole ``synth robust`` process of ``tree`` (its code, its specs and locks): wall seconds and report."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, "-m", "synth.cli", "robust", f"specs/{spec}.yaml", *ARGS, *extra], cwd=tree,
                       env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if p.returncode not in (0, 1):
        raise RuntimeError(f"synth robust {spec} in {tree} exited {p.returncode}: {p.stderr[-2000:]}")
    return wall, json.loads(p.stdout)


def _differences(a, b, path="") -> list:
    """Where two reports differ: keys, lengths, strings and flags exactly; numbers beyond the verify tolerance."""
    from synth.lock import VERIFY_ABS_TOL, VERIFY_REL_TOL
    if isinstance(a, dict) and isinstance(b, dict):
        if set(a) != set(b):
            return [f"{path}: keys {sorted(set(a) ^ set(b))}"]
        return [d for k in a if k != "spec" for d in _differences(a[k], b[k], f"{path}.{k}")]
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return [f"{path}: {len(a)} vs {len(b)} entries"]
        return [d for i, (x, y) in enumerate(zip(a, b)) for d in _differences(x, y, f"{path}[{i}]")]
    num = (int, float)
    if isinstance(a, num) and isinstance(b, num) and not isinstance(a, bool) and not isinstance(b, bool):
        if a == b or (math.isfinite(a) and math.isfinite(b)
                      and abs(a - b) <= max(VERIFY_REL_TOL * max(abs(a), abs(b)), VERIFY_ABS_TOL)):
            return []
        return [f"{path}: {a!r} vs {b!r}"]
    return [] if a == b else [f"{path}: {a!r} vs {b!r}"]


def breakdown(spec: str, n: int = 100) -> dict:
    """Where one in-process, one-worker ``robust`` run of ``spec`` spends its time (s), and its QP counts."""
    import osqp

    from synth import robust
    from synth.families import mpc
    from synth.verify import montecarlo, verifier
    acc = Counter()
    qps = Counter()

    def timed(key, fn):
        def wrapper(*a, **k):
            t0 = time.perf_counter()
            try:
                return fn(*a, **k)
            finally:
                acc[key] += time.perf_counter() - t0
        return wrapper
    raw_type = None
    patches = []

    def patch(obj, name, new):
        patches.append((obj, name, getattr(obj, name)))
        setattr(obj, name, new)
    s = osqp.OSQP()  # OSQP's compiled solver type, to time its solve alone
    import numpy as np
    import scipy.sparse as sp
    s.setup(sp.identity(1, format="csc"), np.zeros(1), sp.identity(1, format="csc"), -np.ones(1), np.ones(1),
            verbose=False)
    raw_type = type(s._solver)
    patch(raw_type, "solve", timed("osqp_solve", raw_type.solve))
    patch(mpc.MPCController, "_qp_plan", timed("qp_samples", mpc.MPCController._qp_plan))
    patch(montecarlo, "design_from_entry", timed("rebuild_law", montecarlo.design_from_entry))
    patch(verifier, "analyze_loop", timed("loop_analysis", verifier.analyze_loop))
    patch(verifier, "amplitude_scenarios", timed("amplitude_rungs_linear_runs", verifier.amplitude_scenarios))
    sim = verifier.simulate_scenario

    def simulate(problem, design, sc, timed_=True):
        t0 = time.perf_counter()
        try:
            return sim(problem, design, sc, timed_)
        finally:
            acc["scenario_runs"] += time.perf_counter() - t0
            kind = "amplitude rung" if sc.amplitude is not None else "spec scenario"
            calls = design.runner.stats.osqp_calls
            qps[kind] += calls
            qps["scenario runs"] += 1
            qps["saturating runs (>= 1000 QPs)"] += calls >= 1000
            qps["QPs in saturating runs"] += calls if calls >= 1000 else 0
    patch(verifier, "simulate_scenario", simulate)
    t0 = time.perf_counter()
    try:
        rep = robust.robustness_report(f"specs/{spec}.yaml", "controllers", "gain", 0.2, n, 0)
    finally:
        for obj, name, old in reversed(patches):
            setattr(obj, name, old)
    total = time.perf_counter() - t0
    runs = acc["scenario_runs"]
    out = {"total_s": total, "rebuild_law_s": acc["rebuild_law"], "loop_analysis_s": acc["loop_analysis"],
           "amplitude_rungs_linear_runs_s": acc["amplitude_rungs_linear_runs"], "scenario_runs_s": runs,
           "osqp_solve_s": acc["osqp_solve"], "qp_samples_python_s": acc["qp_samples"] - acc["osqp_solve"],
           "closed_form_and_plant_s": runs - acc["qp_samples"],
           "rest_s": total - runs - acc["rebuild_law"] - acc["loop_analysis"] - acc["amplitude_rungs_linear_runs"],
           "qp_solves": qps["spec scenario"] + qps["amplitude rung"], "qp_solves_spec_scenarios": qps["spec scenario"],
           "qp_solves_amplitude_rungs": qps["amplitude rung"], "scenario_runs": qps["scenario runs"],
           "saturating_runs": qps["saturating runs (>= 1000 QPs)"],
           "qp_per_saturating_run": qps["QPs in saturating runs"] / max(1, qps["saturating runs (>= 1000 QPs)"]),
           "passed_members": rep["passed_members"]}
    out["osqp_us_per_solve"] = 1e6 * out["osqp_solve_s"] / max(1, out["qp_solves"])
    return out


def baseline_tree(tmp: Path, commit: str = BASELINE) -> Path:
    """The tree of ``commit`` (code, specs, locks, plants) unpacked under ``tmp``."""
    data = subprocess.run(["git", "archive", commit], cwd=ROOT, check=True, capture_output=True).stdout
    with tarfile.open(fileobj=BytesIO(data)) as tf:
        tf.extractall(tmp / "base", filter="data")
    return tmp / "base"


def run(reps: int = 3, baseline: bool = True) -> dict:
    """Times (s) per spec: ``default`` and ``jobs_1`` (medians of ``reps`` whole processes), ``baseline`` (one),
    the reports' agreement with the baseline's, the pass counts, and :func:`breakdown` of this tree."""
    os.chdir(ROOT)
    out = {"args": " ".join(ARGS[:-1]), "load_before": os.getloadavg()[0], "cores": os.cpu_count(), "specs": {}}
    with tempfile.TemporaryDirectory() as tmp:
        base = baseline_tree(Path(tmp)) if baseline else None
        for spec in SPECS:
            row = {}
            _robust(ROOT, spec, ("--samples", "1"))  # warm-up: the JIT caches of this tree
            d = [_robust(ROOT, spec) for _ in range(reps)]
            j1 = [_robust(ROOT, spec, ("--jobs", "1")) for _ in range(reps)]
            row["default_s"] = [w for w, _ in d]
            row["jobs_1_s"] = [w for w, _ in j1]
            row["default_median_s"] = statistics.median(row["default_s"])
            row["jobs_1_median_s"] = statistics.median(row["jobs_1_s"])
            rep = d[0][1]
            row["passed_members"], row["samples"] = rep["passed_members"], rep["samples"]
            row["runs_agree"] = all(not _differences(rep, r) for _, r in d[1:] + j1)
            if base is not None:
                _robust(base, spec, ("--samples", "1"))  # warm-up: the baseline tree's JIT caches
                wall, brep = _robust(base, spec)
                row["baseline_s"] = wall
                row["baseline_passed_members"] = brep["passed_members"]
                row["differences_from_baseline"] = _differences(brep, rep)[:10]
            row["breakdown"] = breakdown(spec)
            out["specs"][spec] = row
    out["load_after"] = os.getloadavg()[0]
    return out


def section(res: dict) -> list:
    """The RESULTS.md section of :func:`run`'s result."""
    lines = ["## `synth robust` of an MPC over 100 members", "",
             f"`synth robust SPEC {res['args']}` as a whole process, {res['cores']} cores (load average "
             f"{res['load_before']:.1f} before, {res['load_after']:.1f} after: other work shares the cores). Default: "
             f"for an MPC one worker per 10 members, up to one per core (here 2); baseline: commit {BASELINE} (before the compiled loop; one process, its default), one run. "
             f"Target <= {TARGET_S:g} s by default.", "",
             "| spec | default (s) | one process (s) | baseline (s) | members passing | same reports as the baseline |",
             "|---|---|---|---|---|---|"]
    for spec, r in res["specs"].items():
        same = "-" if "baseline_s" not in r else ("yes" if not r["differences_from_baseline"]
                                                  and r["baseline_passed_members"] == r["passed_members"] else "NO")
        lines.append(f"| {spec} | {r['default_median_s']:.1f} | {r['jobs_1_median_s']:.1f} | "
                     f"{r.get('baseline_s', math.nan):.1f} | {r['passed_members']}/{r['samples']} | {same} |")
    lines += ["", "Where the time of one in-process run in one process goes (s; QP samples: those whose closed form "
              "misses a bound, one OSQP solve each):", "",
              "| spec | total | law rebuilt | loop analysis | amplitude rungs' linear runs | OSQP solves | "
              "QP samples' Python | closed form and plant (compiled) | rest | QP solves | per saturating run | "
              "OSQP us/solve |", "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for spec, r in res["specs"].items():
        b = r["breakdown"]
        lines.append(f"| {spec} | {b['total_s']:.1f} | {b['rebuild_law_s']:.2f} | {b['loop_analysis_s']:.2f} | "
                     f"{b['amplitude_rungs_linear_runs_s']:.2f} | {b['osqp_solve_s']:.1f} | "
                     f"{b['qp_samples_python_s']:.1f} | {b['closed_form_and_plant_s']:.1f} | {b['rest_s']:.1f} | "
                     f"{b['qp_solves']} ({b['qp_solves_amplitude_rungs']} in amplitude rungs) | "
                     f"{b['qp_per_saturating_run']:.0f} ({b['saturating_runs']} runs) | {b['osqp_us_per_solve']:.0f} |")
    return lines + [""]


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))
    res = run(int(sys.argv[1]) if len(sys.argv) > 1 else 3)
    print(json.dumps(res, indent=1))
    print("\n".join(section(res)))
