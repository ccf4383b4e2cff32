"""Synthesis speed and quality: the engine per spec, in one process and as a whole `synth compile` process.

In process (imports and the JIT's first compile excluded, as the speed targets say): the
median of ``reps`` runs of `solve_problem` (design, exact verification, physical limit from
the committed locks' bounds, Monte-Carlo sets, certificate; no plots). As a process: the
median of ``reps`` runs of ``synth compile SPEC --out TMP --controllers TMP`` (plots
included), the lock's physical-limit bounds copied in so that the LP cache is warm as in
`make compile`. Today's baseline is one run of the CasADi NLP path (``method: nlp``, the
dissertation's fixed filter T = 10 ms and Ka = 50 mm/V) on ipmc1-position-pid.
"""
from __future__ import annotations

import json
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

PER_FINGER_PID = ["ipmc1-position-pid", "ipmc2-position-pid", "ipmc3-position-pid", "ipmc1-force-pid",
                  "ipmc2-force-pid", "ipmc3-force-pid"]
LQR = ["ipmc1-position-lqr", "ipmc2-position-lqr", "ipmc3-position-lqr", "ipmc-position-ct-lqr"]
MPC = ["ipmc1-position-mpc", "ipmc2-position-mpc", "ipmc3-position-mpc"]


def in_process(stem: str, reps: int) -> dict:
    from synth.diagnosis import load_limit_cache
    from synth.pipeline import solve_problem
    from synth.spec.load import load_problem
    problem = load_problem(ROOT / "specs" / f"{stem}.yaml")
    cache = load_limit_cache(ROOT / "controllers")
    solve_problem(problem, limit_cache=dict(cache))  # JIT warm-up (cached kernels load) and first-call costs
    walls, out = [], None
    for _ in range(reps):
        t0 = time.perf_counter()
        out = solve_problem(problem, limit_cache=dict(cache))
        walls.append(time.perf_counter() - t0)
    s = out.certificate["verification"]["summary"]
    return {"spec": stem, "median_s": statistics.median(walls), "min_s": min(walls), "max_s": max(walls),
            "verdict": out.certificate["verdict"], "settling_s": s["settling_time_s_worst"],
            "evaluations": out.certificate["solver"].get("evaluations")}


def whole_process(stem: str, reps: int) -> dict:
    walls = []
    for _ in range(reps + 1):  # the first run is a warm-up (file caches, numba's cache)
        with tempfile.TemporaryDirectory() as tmp:
            ctl = Path(tmp) / "controllers"
            ctl.mkdir()
            shutil.copy(ROOT / "controllers" / f"{stem}.json", ctl / f"{stem}.json")
            t0 = time.perf_counter()
            subprocess.run([str(Path(sys.executable).parent / "synth"), "compile", f"specs/{stem}.yaml", "--out",
                            str(Path(tmp) / "build"), "--controllers", str(ctl)], cwd=ROOT, check=False,
                           capture_output=True)
            walls.append(time.perf_counter() - t0)
    walls = walls[1:]
    return {"spec": stem, "median_s": statistics.median(walls), "min_s": min(walls), "max_s": max(walls)}


def old_nlp_once(stem: str = "ipmc1-position-pid") -> dict:
    """One run of the NLP path on the spec with the dissertation's fixed T and Ka (today's baseline)."""
    from synth.diagnosis import load_limit_cache
    from synth.families.pid import PIDConfig
    from synth.pipeline import solve_problem
    from synth.spec.load import load_problem
    problem = load_problem(ROOT / "specs" / f"{stem}.yaml")
    cfg = PIDConfig(family="pid", form="zoh", derivative_filter=0.01, anti_windup=50.0, method="nlp")
    problem = replace(problem, controller=cfg, uncertainty=())
    t0 = time.perf_counter()
    out = solve_problem(problem, limit_cache=load_limit_cache(ROOT / "controllers"))
    wall = time.perf_counter() - t0
    s = out.certificate["verification"]["summary"]
    return {"spec": stem, "wall_s": wall, "verdict": out.certificate["verdict"],
            "settling_s": s["settling_time_s_worst"], "status": out.certificate["solver"].get("status")}


def make_compile_shares() -> dict:
    """`make compile`'s work on a copy of the repository (specs and sequences, plots included): seconds in all, for
    the sequences, and each spec's share as compile's summary lists it (its solve, or an up-to-date lock's
    re-verification, two specs at a time on ``--jobs 2``), with what compile did with its lock."""
    with tempfile.TemporaryDirectory() as tmp:
        for d in ("specs", "sequences", "controllers"):  # the plants are the installed library's
            shutil.copytree(ROOT / d, Path(tmp) / d)
        synth = str(Path(sys.executable).parent / "synth")
        specs = sorted(str(p.relative_to(tmp)) for p in (Path(tmp) / "specs").glob("*.yaml"))
        t0 = time.perf_counter()
        p = subprocess.run([synth, "compile", *specs, "--out", "build", "--jobs", "2", "--json"], cwd=tmp,
                           check=False, capture_output=True, text=True)
        t1 = time.perf_counter()
        subprocess.run([synth, "sequence", *sorted(str(p.relative_to(tmp)) for p in (Path(tmp) / "sequences").glob(
            "*.yaml")), "--out", "build"], cwd=tmp, check=False, capture_output=True)
        t2 = time.perf_counter()
    out = p.stdout
    rows = json.loads(out[out.index("\n[") + 1:]) if "\n[" in out else []
    return {"total_s": t2 - t0, "compile_s": t1 - t0, "sequences_s": t2 - t1, "exit": p.returncode,
            "specs": [{"spec": Path(r["spec"]).stem, "share_s": r.get("compile_s"), "lock": r.get("lock"),
                       "passed": r.get("passed")} for r in rows]}


def make_compile_once() -> float:
    """`make compile`'s work on a copy of the repository (specs and sequences, plots included), seconds."""
    return make_compile_shares()["total_s"]


def make_compile_section(res: dict) -> list:
    """The RESULTS.md section of :func:`make_compile_shares`."""
    lines = ["## `make compile` of every spec", "",
             f"`synth compile specs/*.yaml --jobs 2` and `synth sequence sequences/*.yaml` on a copy of the tree "
             f"(plots included, every committed lock in place): {res['total_s']:.1f} s ({res['compile_s']:.1f} s "
             f"for {len(res['specs'])} specs, {res['sequences_s']:.1f} s for the sequences; exit {res['exit']}). "
             "Target <= 90 s. Each spec's share (its solve, or an up-to-date lock's re-verification), largest first:",
             "", "| spec | share (s) | lock |", "|---|---|---|"]
    for r in sorted(res["specs"], key=lambda r: -(r["share_s"] or 0)):
        lines.append(f"| {r['spec']} | {r['share_s']:.1f} | {r['lock']} |")
    return lines + [""]


def run(reps: int = 5) -> dict:
    return {"pid_in_process": [in_process(s, reps) for s in PER_FINGER_PID],
            "pid_process": [whole_process(s, reps) for s in PER_FINGER_PID[:3]],
            "lqr_in_process": [in_process(s, reps) for s in LQR],
            "mpc_in_process": [in_process(s, reps) for s in MPC],
            "old_nlp": old_nlp_once(),
            "make_compile_s": make_compile_once()}


if __name__ == "__main__":
    print(json.dumps(run(int(sys.argv[1]) if len(sys.argv) > 1 else 1), indent=2))
