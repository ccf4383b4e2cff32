"""`make bench`: run every benchmark and rewrite benchmarks/RESULTS.md.

    python benchmarks/run.py [REPS] [--quick] [--only robust_compile,robust_reference,make_compile]

Sections: design quality against the independent reference search (PID, LQR) and the dense MPC
grid; the robust designs against a longer, differently seeded engine search of the same design
problem (``robust_reference.py``); synthesis speed (in-process and whole-process medians of REPS
runs, one run of the old NLP path, one `make compile` of the suite on a copy of the tree); simulator throughput with the
kernel of the pre-restructuring commit measured in the same session; MPC per-sample times;
`synth robust` of the MPCs over 100 members (against the commit before the compiled loop, and where
the time goes); settling against the physical limit. Every timing is a median of REPS runs (default 5) unless
the table says otherwise; the JSON of every section goes to build/bench/results.json.
``--only NAMES`` runs the named sections alone (:data:`ALONE`) and puts each in RESULTS.md in place of
its last measurement, marked with the command and the date; the other sections stay as the last full
run wrote them.
``--quick`` (for trying the script) runs the reference with 3 000 evaluations and one spec per
family, the robust reference with a tiny budget on one spec, and the public PID benchmark batch
(``bench_batch.py``) on one plant per family instead of all of them.
"""
from __future__ import annotations

import json
import math
import os
import platform
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
sys.path.insert(0, str(ROOT))
os.chdir(ROOT)

KERNEL_BASELINE = "5703518"  # the commit before the loop-semantics restructuring
QUALITY_TARGET = 1.02
PHYSICAL_TARGET = 3.0


def _versions() -> dict:
    from importlib.metadata import version
    return {p: version(p) for p in ("numpy", "scipy", "control", "casadi", "cvxpy", "osqp", "numba")}


def _f(x, nd=4):
    if x is None or isinstance(x, str):
        return "-"
    if not math.isfinite(x):
        return str(x)
    return f"{x:.{nd}g}"


def _largest_step_multiples() -> list:
    """Per committed certificate and plant: the largest reachable step, its settling time, bound and multiple."""
    rows = []
    for f in sorted((ROOT / "controllers").glob("*.json")):
        c = json.loads(f.read_text())
        best = {}
        for s in c.get("verification", {}).get("scenarios", []):
            for st in s["metrics"]["steps"]:
                size = abs(st["to"] - st["from"])
                lb = st.get("settling_lower_bound_s")
                if not isinstance(lb, (int, float)) or not math.isfinite(lb) or lb <= 0:
                    continue
                key = s.get("plant")
                if key not in best or size > best[key][0]:
                    best[key] = (size, s["name"], st.get("settling_time_s"), lb, st.get("settling_multiple"))
        for plant, (size, sc, ts, lb, mult) in sorted(best.items()):
            rows.append((f.stem, plant, sc, size, ts, lb, mult))
    return rows


def quality_section(ref: dict, mpc: dict) -> list:
    lines = ["## Design quality: engine / reference", "",
             "The engine's design is the committed certificate (a fresh compile reproduces it: "
             "`tests/test_spec_compliance.py`). The reference is `benchmarks/reference_search.py`: it does not import "
             "synth (own numba closed loop, own STEPSPECS metrics and margins, the independent checker's spec and plant "
             f"readers), searches the same box with {ref['settings']['evaluations']} exact evaluations over "
             f"{ref['settings']['seeds']} seeds per spec (differential evolution, then a compass polish), and its best "
             "design is re-verified by the checker's plain path. Ratio = engine worst settling / reference worst settling "
             f"(target <= {QUALITY_TARGET}); spread = (slowest - fastest seed) / fastest.", "",
             "| spec | family | engine (s) | reference (s) | seeds (s) | spread | engine / reference | meets target |",
             "|---|---|---|---|---|---|---|---|"]
    worst = 0.0
    for stem, r in ref["specs"].items():
        if "error" in r:
            lines.append(f"| {stem} | - | - | error: {r['error']} | | | | |")
            continue
        cm = r.get("committed") or {}
        ratio = cm.get("ratio_committed_over_reference")
        seeds = ", ".join(_f(s["settling_time_s"]) if s["feasible"] else "none" for s in r["seeds"])
        sp = "-" if r["spread"] is None else f"{100 * r['spread']:.2f} %" + ("" if r["spread_ok"] else " (over 2 %)")
        ok = "yes" if ratio is not None and ratio <= QUALITY_TARGET else "NO"
        worst = max(worst, ratio or math.inf)
        lines.append(f"| {stem} | {r['family']} | {_f(cm.get('settling_time_s_worst'))} | "
                     f"{_f(r['best']['settling_time_s'])} | {seeds} | {sp} | {_f(ratio)} | {ok} |")
    lines += ["", f"Worst ratio: {_f(worst)}. Reference wall time {ref['wall_s']:.0f} s for "
              f"{ref['evaluations_total']} evaluations; its self-test (kernel, metrics and margins against the "
              f"checker) {'passed' if ref['self_test']['passed'] else 'FAILED'}.", ""]
    if ref.get("skipped"):
        lines += ["Not in the reference: " + "; ".join(f"{k} ({v})" for k, v in ref["skipped"].items()) + ".", ""]
    st = mpc["settings"]
    lines += ["### MPC: dense grid", "",
              f"Every horizon of the spec times {st['points_per_weight']} log-spaced values per searched weight, each "
              f"scored by its unconstrained law in the batch evaluator; the {st['finalists']} best verified with OSQP "
              "in the loop (`benchmarks/mpc_reference.py`).", "",
              "| spec | grid points | QP-in-the-loop verifications | engine (s) | grid best (s) | at | engine / grid |",
              "|---|---|---|---|---|---|---|"]
    for stem, r in mpc["specs"].items():
        b = r["best"]
        at = f"N={b['horizon']}, rho={b['rho']:.3g}, sigma={b['sigma']:.3g}" if b else "-"
        lines.append(f"| {stem} | {r['screened']} | {r['qp_verifications']} | {_f(r['committed_s'])} | "
                     f"{_f(r['reference_s'])} | {at} | {_f(r['ratio'])} |")
    return lines + [""]


def speed_section(syn: dict, reps: int) -> list:
    lines = ["## Synthesis speed", "",
             f"In process: design + exact verification + certificate (`solve_problem`), imports and JIT warm-up "
             f"excluded, median of {reps}. Targets: per-finger PID <= 2 s, LQR <= 3 s, MPC <= 5 s.", "",
             "| spec | family | median (s) | min (s) | max (s) | target (s) | verdict | worst settling (s) |",
             "|---|---|---|---|---|---|---|---|"]
    for key, fam, target in (("pid_in_process", "pid", 2.0), ("lqr_in_process", "lqr", 3.0),
                             ("mpc_in_process", "mpc", 5.0)):
        for r in syn[key]:
            lines.append(f"| {r['spec']} | {fam} | {r['median_s']:.2f} | {r['min_s']:.2f} | {r['max_s']:.2f} | "
                         f"{target:g} | {r['verdict']} | {_f(r['settling_s'])} |")
    lines += ["", f"Whole `synth compile SPEC` process (plots included, LP bounds cached), median of {reps} after a "
              "warm-up run. Target <= 4 s.", "", "| spec | median (s) | min (s) | max (s) |", "|---|---|---|---|"]
    for r in syn["pid_process"]:
        lines.append(f"| {r['spec']} | {r['median_s']:.2f} | {r['min_s']:.2f} | {r['max_s']:.2f} |")
    o = syn["old_nlp"]
    lines += ["", "Before the engine (one run): the CasADi NLP path (`method: nlp`, the dissertation's fixed "
              f"T = 10 ms and Ka = 50 mm/V) on {o['spec']}: {o['wall_s']:.1f} s, verdict {o['verdict']}, worst "
              f"settling {_f(o['settling_s'])} s, IPOPT status {o['status']}.", "",
              f"`make compile` (every spec and the sequence, plots included, on a copy of the tree): "
              f"{syn['make_compile_s']:.1f} s (target <= 90 s; one run).", ""]
    return lines


def simulator_section(sim: dict, ab: dict) -> list:
    return ["## Simulator throughput (4th-order ipmc1-position, saturation at +/-3 V, 10 000 samples)", "",
            "| run | wall time (s) | samples/s |", "|---|---|---|",
            f"| numba kernel, one run | {sim['one_run_s']:.2e} | {sim['one_run_samples_per_s']:.3g} |",
            f"| numba kernel, batch of 1000 plants | {sim['batch_1000_s']:.3g} | {sim['batch_samples_per_s']:.3g} |",
            f"| plain per-sample Python loop | {sim['plain_python_s']:.3g} | {sim['samples_per_run'] / sim['plain_python_s']:.3g} |",
            f"| python-control forced_response (linear, no saturation) | {sim['forced_response_linear_s']:.2e} | "
            f"{sim['samples_per_run'] / sim['forced_response_linear_s']:.3g} |", "",
            f"One run is {sim['speedup_vs_plain_python']:.0f}x the plain loop and "
            f"{sim['speedup_vs_forced_response']:.1f}x forced_response; the linear case agrees with forced_response "
            f"to {sim['max_abs_diff_vs_forced_response']:.1e} mm.", "",
            f"Kernel against commit {ab['commit']} (before the one-loop restructuring), each in a fresh process in this "
            f"session: one run {ab['head']['one_run_s']:.2e} s vs {ab['base']['one_run_s']:.2e} s "
            f"(ratio {ab['one_run_ratio']:.2f}), batch of 1000 {ab['head']['batch_1000_s']:.3g} s vs "
            f"{ab['base']['batch_1000_s']:.3g} s (ratio {ab['batch_ratio']:.2f}); trajectories differ by at most "
            f"{ab['max_abs_diff_mm']:.1e} mm.", ""]


def mpc_step_section(mpc: dict) -> list:
    lines = ["## MPC per-sample time (ipmc1-position, q = 1, rho = 1e-4, sigma = 1)", "",
             "| horizon | scenario | step median (ms) | step p99 (ms) | step max (ms) | QP solves | OSQP solve p99 (ms) |",
             "|---|---|---|---|---|---|---|"]
    for N, row in mpc.items():
        for label, r in row.items():
            lines.append(f"| {N} | {label} | {r['step_ms_median']:.3f} | {r['step_ms_p99']:.3f} | "
                         f"{r['step_ms_max']:.3f} | {r['qp_solves']} | {_f(r['osqp_solve_ms_p99'], 3)} |")
    return lines + ["", "Target: p99 under 1 ms at horizon 50.", ""]


def limits_section() -> list:
    lines = ["## Settling against the physical limit (committed certificates, largest step per plant)", "",
             "Shortest settling time any voltage sequence within the limits achieves on the model (LP with dual-bound "
             f"proofs, bisection), and the design's multiple of it (target for position designs: <= {PHYSICAL_TARGET:g}).",
             "", "| certificate | plant | scenario | step | settling (s) | shortest possible (s) | multiple |",
             "|---|---|---|---|---|---|---|"]
    for stem, plant, sc, size, ts, lb, mult in _largest_step_multiples():
        lines.append(f"| {stem} | {plant} | {sc} | {size:.3g} | {_f(ts)} | {_f(lb)} | {_f(mult, 3)} |")
    return lines + [""]


def batch_section(rows: list) -> list:
    import bench_batch
    n_fam = len({r["family"] for r in rows})
    return ["## Public PID benchmark batch: engine against classical tuning", "",
            f"{len(rows)} plants of {n_fam} families in the style of Astrom and Hagglund's PID test batch "
            "(`benchmarks/batch/`, written by `make_batch.py`: continuous models, zoh at about a tenth of the fastest "
            "relevant time constant or dead time, one generic spec per family at the plant's time scale). The judge is "
            "external to the engine: make_batch.py tunes every plant by SIMC, AMIGO or MIGO (whichever applies, "
            "without synth), the spec names that design as `compare_with`, and synth's verifier runs both on the same "
            "scenario; the spec's Ms limit is the classical Ms rounded up at the third decimal. At or ahead: verdict "
            "pass, worst settling no slower than the classical design's, Ms no higher (to that rounding). The classical "
            "designs are error-driven (b = c = 1) and are not required to meet the overshoot limit; the engine may "
            "weight the setpoint (b in [0, 1]). GM: the smallest |gain margin| in dB (negative: the margin of a gain "
            "decrease). Compile: design, exact verification and certificate, the whole batch in one `synth compile "
            "--jobs 2` (physical-limit LP skipped), so two specs share the machine at a time.", "",
            bench_batch.table(rows), "",
            f"Batch compile wall time {rows[0]['batch_wall_s']:.0f} s." if rows else "", ""]


def main(reps: int = 5, quick: bool = False) -> None:
    import bench_batch
    import bench_mpc
    import bench_robust_mpc
    import bench_simulator
    import bench_synthesis
    import mpc_reference
    import reference_search
    import robust_reference
    t0 = time.time()
    results = {}
    # the benchmark batch's committed files are what its generator writes (numbers to their last printed digit)
    if bench_batch._make_batch().main(["--check"]) != 0:
        raise SystemExit("benchmarks/batch/ is not what make_batch.py writes: run it and commit the files")
    if quick:
        results["reference"] = reference_search.run(["ipmc3-position-pid", "ipmc3-position-lqr"], evaluations=3000,
                                                    seeds=3, json_out=False, verbose=False)
        results["mpc_reference"] = mpc_reference.run(["ipmc3-position-mpc"], points=16, finalists=3)
        # a budget that only proves the path runs: its ratio says nothing about the engine
        results["robust_reference"] = robust_reference.run(["ipmc3-force-robust"], population=8, generations=3,
                                                           local_evaluations=20, local_starts=1, seeds=(1,),
                                                           verbose=False)
    else:
        results["reference"] = reference_search.run(json_out=False, verbose=False)
        results["mpc_reference"] = mpc_reference.run()
        results["robust_reference"] = robust_reference.run(verbose=False)
    results["synthesis"] = bench_synthesis.run(reps)
    results["simulator"] = bench_simulator.run(reps)
    results["kernel_ab"] = bench_simulator.kernel_against(KERNEL_BASELINE, max(reps, 5))
    results["mpc_steps"] = bench_mpc.run(reps)
    # whole processes of up to a minute each (the baseline's: two): at most 3 of each
    results["robust_mpc"] = bench_robust_mpc.run(min(reps, 3))
    results["batch"] = bench_batch.run(ROOT / "build" / "bench" / "batch", jobs=2,
                                       stems=bench_batch.REPRESENTATIVES if quick else None)
    lines = ["# Benchmarks", "",
             f"Measured by `make bench` on {platform.machine()}, {os.cpu_count()} cores, Python "
             f"{platform.python_version()}; " + ", ".join(f"{k} {v}" for k, v in _versions().items()) + ".",
             f"Each timing is the median of {reps} runs unless stated; baselines ran in the same session.", ""]
    lines += quality_section(results["reference"], results["mpc_reference"])
    lines += robust_reference.section(results["robust_reference"])
    lines += speed_section(results["synthesis"], reps)
    lines += simulator_section(results["simulator"], results["kernel_ab"])
    lines += mpc_step_section(results["mpc_steps"])
    lines += bench_robust_mpc.section(results["robust_mpc"])
    import bench_robust_compile
    results["robust_compile"] = bench_robust_compile.run(min(reps, 3))
    lines += bench_robust_compile.section(results["robust_compile"])
    import bench_export
    lines += ["## C export: step times (C vs Python, us per sample)", "", bench_export.run(), ""]
    lines += limits_section()
    lines += batch_section(results["batch"])
    import bench_scaling
    results["scaling"] = {}
    lines += bench_scaling.run(rows_out=results["scaling"]).splitlines() + [""]
    lines += [f"Benchmark run took {time.time() - t0:.0f} s."]
    out = ROOT / "build" / "bench"
    out.mkdir(parents=True, exist_ok=True)
    (out / "results.json").write_text(json.dumps(results, indent=1, default=str))
    (out / "RESULTS-quick.md" if quick else ROOT / "benchmarks" / "RESULTS.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


def _alone_sections() -> dict:
    import bench_robust_compile
    import bench_synthesis
    import robust_reference
    return {"robust_compile": (lambda reps: bench_robust_compile.run(min(reps, 3)), bench_robust_compile.section),
            "robust_reference": (lambda reps: robust_reference.run(verbose=False), robust_reference.section),
            "make_compile": (lambda reps: bench_synthesis.make_compile_shares(), bench_synthesis.make_compile_section)}


ALONE = ("robust_compile", "robust_reference", "make_compile")  # the sections ``--only`` can run


def _splice(text: str, section: list) -> str:
    """``text`` (RESULTS.md) with the section headed ``section[0]`` replaced by ``section`` (or added before the
    closing line when it has none yet)."""
    lines = text.rstrip("\n").split("\n")
    head = section[0]
    if head in lines:
        i = lines.index(head)
        j = next((k for k in range(i + 1, len(lines)) if lines[k].startswith("## ") or
                  lines[k].startswith("Benchmark run took")), len(lines))
    else:
        i = j = next((k for k, line in enumerate(lines) if line.startswith("Benchmark run took")), len(lines))
    return "\n".join(lines[:i] + section + lines[j:]) + "\n"


def only(names, reps: int = 5) -> None:
    """Run the sections ``names`` (of :data:`ALONE`) and put them into benchmarks/RESULTS.md in place of their last
    measurement; their JSON goes to build/bench/results-<name>.json."""
    fns = _alone_sections()
    out = ROOT / "build" / "bench"
    out.mkdir(parents=True, exist_ok=True)
    path = ROOT / "benchmarks" / "RESULTS.md"
    for name in names:
        if name not in fns:
            raise SystemExit(f"--only: no section named {name!r} (one of {', '.join(ALONE)})")
        run_fn, section_fn = fns[name]
        res = run_fn(reps)
        (out / f"results-{name}.json").write_text(json.dumps(res, indent=1, default=str))
        sec = section_fn(res)
        sec[1:1] = ["", f"Measured alone by `python benchmarks/run.py --only {name}` on "
                        f"{time.strftime('%Y-%m-%d', time.gmtime())}, {platform.machine()}, {os.cpu_count()} cores "
                        "(the other sections: the last full `make bench`)."]
        path.write_text(_splice(path.read_text(), sec))
        print("\n".join(sec))


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    sel = next((a.split("=", 1)[1] for a in sys.argv[1:] if a.startswith("--only=")), None)
    if "--only" in sys.argv:
        sel = sys.argv[sys.argv.index("--only") + 1]
        args = [a for a in args if a != sel]
    if sel:
        only(sel.split(","), int(args[0]) if args else 5)
    else:
        main(int(args[0]) if args else 5, quick="--quick" in sys.argv)
