"""The six -robust finger specs compiled from scratch in one process: time per spec, against a baseline tree.

    python benchmarks/bench_robust_compile.py [REPS]

Per spec, :func:`synth.pipeline.compile_spec` with ``resolve`` (the spec designed afresh, every design-pool round
included, then compared with its lock), on a copy of the locks, its report and figures written to a temporary
directory: the median of REPS compiles in one
warm process (numba's JIT caches loaded by a first compile of another spec), for this tree and, once per spec,
for the tree of :data:`BASELINE` (the engine before the bounded compass steps, the fused grid responses and the
tables' cached index arrays), each in a process of its own. Each row also gives the design's
worst settling time, its verdict, its solve rounds and the yields of its sets, so a faster compile that designs
worse shows.

Target (issue 26): each -robust spec compiles in <= 15 s in process on this 2-core machine.
"""
from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_robust_mpc import baseline_tree  # noqa: E402  (the benchmarks are scripts: their folder is not a package)

ROOT = Path(__file__).resolve().parents[1]
BASELINE = "709d4bb"  # the commit before the bounded compass steps, the fused grid responses, the cached indices
SPECS = tuple(f"ipmc{n}-{loop}-robust" for loop in ("position", "force") for n in (1, 2, 3))
# finger 3's position MPC on the same requirements and sets: measured beside the six (it has no baseline, the
# baseline tree lacks the spec), to show what its QPs cost; the target is the six's
EXTRA = ("ipmc3-position-mpc-robust",)
TARGET_S = 15.0

# Run inside the measured tree (its own synth on sys.path, its own specs and plants): compiles each spec REPS
# times after one warm-up compile, and prints one JSON line.
_WORKER = r"""
import json, shutil, statistics, sys, tempfile, time
from pathlib import Path
sys.path.insert(0, ".")
from synth.pipeline import load_limit_cache, load_problem, read_lock, solve_problem, write_compiled

def compile_fresh(spec, out_dir, locks):  # synth.pipeline.compile_spec(..., resolve=True), keeping the fresh design
    path = f"specs/{spec}.yaml"
    problem = load_problem(path)
    lock = read_lock(Path(locks) / f"{spec}.json")
    outcome = solve_problem(problem, lambda s: None, True, None, load_limit_cache(locks), True, lock, False, True)
    write_compiled(path, problem, outcome, out_dir, locks, True)
    return outcome.fresh

specs, reps = sys.argv[1].split(","), int(sys.argv[2])
out = {}
with tempfile.TemporaryDirectory() as tmp:
    locks = shutil.copytree("controllers", tmp + "/controllers")  # the nominal designs the price is stated against
    compile_fresh("ipmc3-force-pid", tmp, locks)  # warm-up: numba's caches, the imports
    for spec in specs:
        times = []
        for _ in range(reps):
            t0 = time.perf_counter()
            c = compile_fresh(spec, tmp, locks)
            times.append(time.perf_counter() - t0)
        unc = c["verification"].get("uncertainty", [])
        out[spec] = {"times_s": times, "median_s": statistics.median(times), "verdict": c["verdict"],
                     "family": c["controller"]["type"],
                     "worst_settling_s": c["verification"]["summary"]["settling_time_s_worst"],
                     "rounds": [r["round"] for r in c["solver"].get("rounds", [])],
                     "solve_rounds_s": c["timing"].get("solve_rounds_s"),
                     "warm_start": (c["solver"].get("warm_start") or {}).get("state"),
                     "yields": [f"{u['passed_members']}/{u['samples']}" for u in unc]}
print(json.dumps(out))
"""


def _compile_times(tree: Path, specs, reps: int) -> dict:
    p = subprocess.run([sys.executable, "-c", _WORKER, ",".join(specs), str(reps)], cwd=tree, capture_output=True,
                       text=True, env=dict(os.environ, PYTHONPATH=str(tree)))
    if p.returncode != 0:
        raise RuntimeError(f"compiling the -robust specs in {tree} exited {p.returncode}: {p.stderr[-2000:]}")
    return json.loads(p.stdout.strip().splitlines()[-1])


def run(reps: int = 3, baseline: bool = True, specs=SPECS, extra=EXTRA) -> dict:
    """Per spec: this tree's compile times (s, ``reps`` of them, and their median) and design, and the baseline's
    (one compile); the ``extra`` specs in this tree only."""
    out = {"reps": reps, "load_before": os.getloadavg()[0], "cores": os.cpu_count(), "baseline": BASELINE,
           "specs": {}, "extra": list(extra)}
    now = _compile_times(ROOT, tuple(specs) + tuple(extra), reps)
    base = {}
    if baseline:
        with tempfile.TemporaryDirectory() as tmp:
            base = _compile_times(baseline_tree(Path(tmp), BASELINE), specs, 1)
    for spec in tuple(specs) + tuple(extra):
        out["specs"][spec] = {"now": now[spec], "baseline": base.get(spec)}
    out["load_after"] = os.getloadavg()[0]
    return out


def section(res: dict) -> list:
    """The RESULTS.md section of :func:`run`'s result."""
    lines = ["## The -robust finger specs compiled from scratch", "",
             f"`compile_spec(..., resolve=True)` on a copy of the locks (a fresh design, every design-pool round, the report and its figures) in "
             f"one warm process, {res['cores']} cores (load average {res['load_before']:.1f} before, "
             f"{res['load_after']:.1f} after); median of {res['reps']} compiles; baseline: commit {res['baseline']} "
             f"(before the bounded compass steps, the fused grid responses and the cached table indices), one compile. "
             f"Target <= {TARGET_S:g} s.", "",
             "| spec | family | compile (s) | baseline (s) | ratio | worst settling (s) | baseline's (s) | rounds | "
             "yields | meets the target |", "|---|---|---|---|---|---|---|---|---|---|"]
    for spec, r in res["specs"].items():
        n, b = r["now"], r["baseline"]
        if spec in res.get("extra", ()):
            lines.append(f"| {spec} (beside the six) | {n['family']} | {n['median_s']:.1f} | - | - | "
                         f"{n['worst_settling_s']:.4g} | - | {len(n['rounds'])} | {', '.join(n['yields'])} | "
                         f"{'yes' if n['median_s'] <= TARGET_S else 'no'} (not one of the six) |")
            continue
        ratio = f"{n['median_s'] / b['median_s']:.2f}" if b else "-"
        lines.append(f"| {spec} | {n['family']} | {n['median_s']:.1f} | {b['median_s']:.1f} | {ratio} | "
                     f"{n['worst_settling_s']:.4g} | {b['worst_settling_s']:.4g} | {len(n['rounds'])} | "
                     f"{', '.join(n['yields'])} | {'yes' if n['median_s'] <= TARGET_S else 'NO'} |"
                     if b else
                     f"| {spec} | {n['family']} | {n['median_s']:.1f} | - | - | {n['worst_settling_s']:.4g} | - | "
                     f"{len(n['rounds'])} | {', '.join(n['yields'])} | {'yes' if n['median_s'] <= TARGET_S else 'NO'} |")
    return lines + [""]


if __name__ == "__main__":
    res = run(int(sys.argv[1]) if len(sys.argv) > 1 else 3)
    print(json.dumps(res, indent=1))
    print("\n".join(section(res)))
